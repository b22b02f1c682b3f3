"""Batch planning: many problems in one command, on this machine or a Dask cluster.

    spctom batch jobs.toml --out results/batch            # every local core
    spctom batch jobs.csv --out out --scheduler tcp://head:8786

or ``spctom_casadi.batch.run("jobs.toml", "out")``. Each job is solved by the code of
``spctom solve`` (:func:`~spctom_casadi.batch.problem.solve_problem`) and so certified the
same way; failures are results with a status and a message. Modules: :mod:`.jobs` (job
files), :mod:`.problem` (one solve), :mod:`.work` (a job on a worker), :mod:`.engine`
(serial, process pool or Dask), :mod:`.store` (the output folder), :mod:`.execute` (the run).
"""

from spctom_casadi.batch.engine import Engine, Task
from spctom_casadi.batch.execute import Batch, run
from spctom_casadi.batch.jobs import Job, read_jobs
from spctom_casadi.batch.problem import Problem

__all__ = ["Batch", "Engine", "Job", "Problem", "Task", "read_jobs", "run"]
