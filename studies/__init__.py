"""Studies that reproduce the thesis's tables and figures and go past them.

Installed as ``spctom_casadi.studies``; each module has ``TITLE`` and ``run(ctx) -> str``
(a Markdown section) and runs alone as ``python -m spctom_casadi.studies.NAME [OUT]``;
``spctom study NAME|all`` runs them through :mod:`spctom_casadi.studies.runner`.
"""
