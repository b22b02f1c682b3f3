"""The solvers, and the one dispatch by method name that the CLI, the studies and the
robustness suite share."""

from __future__ import annotations

import numbers

METHODS = ("ipopt", "pctom", "ftm", "quintic")


def planned_limits(method: str, limits):
    """The limits ``method`` plans within and certifies against: the PCTOM takes no torque
    or joint rates (its sdd jumps), every other method all of ``limits``."""
    return limits.without_rates() if method == "pctom" else limits


def solve(method: str, dynamics, limits, **options):
    """A certified Trajectory by ``method`` (or PlanningError); ``options`` go to the solver.

    Every solver takes the same keyword-only options: ``intervals`` (the grid), ``progress``
    (a callable taking a line of text), ``tolerance`` (of the dense check, 1e-3),
    ``max_backoffs`` (re-plans with backed-off limits after a failed check) and ``max_time``
    (a bound on the *motion* time in s, not a wall-clock limit: no motion within it is
    PlanningError INFEASIBLE); the quintic has no back-off of its limits (it stretches in
    time instead), so no ``max_backoffs``.

    - ``pctom``: :func:`.pctom.solve_pctom` on the limits without rates (torque, joint
      velocity and acceleration);
    - ``ipopt``: :func:`.transcription.solve_ipopt`; with ``duration``, the motion of exactly
      that time that needs the least fraction of the limits, :func:`.duration.solve_duration`;
    - ``ftm``: :func:`.ftm.method.solve_ftm`;
    - ``quintic``: :func:`.quintic.solve_quintic` when a ``duration`` or ``v_max``/``a_max``
      is given, else the fastest quintic within the limits, :func:`.quintic.stretch_to_limits`.
    Tool-speed and tool-acceleration limits need a tool point
    (:attr:`PathDynamics.has_tool_point`).
    """
    _check_options(method, options)
    options = _with_states(options)
    if method in ("pctom", "ftm") and options.get("duration") is not None:
        raise ValueError(
            f"the {method} plans the fastest motion only: a fixed duration with method "
            "'ipopt' (or 'quintic')"
        )
    if method in ("ftm", "quintic") and {"start", "end"} & set(options):
        raise ValueError(
            f"the {method} plans from rest at s = 0 to rest at s = 1: plan between other "
            "states with method 'ipopt' or 'pctom'"
        )
    if limits.has_tool_limits and not dynamics.has_tool_point:
        raise ValueError(
            f"tool limits on path {dynamics.path.name!r}: the path has no tool point "
            "(a joint path on a robot without forward kinematics)"
        )
    if method == "pctom":
        from spctom_casadi.solvers.pctom import solve_pctom

        return solve_pctom(dynamics, planned_limits(method, limits), **options)
    if method == "ipopt" and options.get("duration") is not None:
        from spctom_casadi.solvers.duration import solve_duration

        return solve_duration(dynamics, limits, **options)
    if method == "ipopt":
        from spctom_casadi.solvers.transcription import solve_ipopt

        return solve_ipopt(dynamics, limits, **options)
    if method == "ftm":
        from spctom_casadi.solvers.ftm.method import solve_ftm

        return solve_ftm(dynamics, limits, **options)
    if method == "quintic":
        from spctom_casadi.solvers.quintic import solve_quintic, stretch_to_limits

        if options.get("allow_violation"):
            raise ValueError(
                "solve() returns certified plans only; call solvers.quintic.solve_quintic("
                "..., allow_violation=True) for a quintic that may break its limits"
            )

        if {"duration", "v_max", "a_max"} & set(options):
            return solve_quintic(dynamics, limits, **options)
        return stretch_to_limits(dynamics, limits, **options)
    raise ValueError(f"unknown method {method!r}; choose one of {METHODS}")


# The grid sizes a solver takes: its work and memory grow with them (an NLP of 1e9 intervals
# asks for terabytes). The CLI's --grid (pctom) and --intervals take the same bounds.
INTERVAL_BOUNDS = {"pctom": (10, 20_000), "ipopt": (4, 5_000), "ftm": (4, 5_000)}


# The other sizes an option sets: the work grows with each (an FTM of 1e9 evaluations runs
# for days), and a batch job's options come from a file.
SIZE_BOUNDS = {
    "max_intervals": (4, INTERVAL_BOUNDS["ipopt"][1]),  # the refined grid's ceiling
    "reference_intervals": INTERVAL_BOUNDS["pctom"],  # the FTM's PCTOM
    "max_backoffs": (0, 20),
    "max_evaluations": (1, 1_000_000),
    "restarts": (0, 100),
    "workers": (1, 256),
    "seed": (0, 2**32 - 1),
}
COUNT_BOUNDS = {"starts": 64, "knots": 500}  # the FTM's guesses and spline knots
# Options that are real numbers (each solver checks its own ranges), so that a string from a
# job file is refused by name rather than deep in the arithmetic
NUMBER_OPTIONS = (
    "tolerance", "max_time", "duration", "v_max", "a_max", "refine_tol", "step", "tol", "blend",
)  # fmt: skip


def _check_options(method: str, options: dict) -> None:
    """Every size among ``options`` within its bound: ``intervals`` within the method's
    :data:`INTERVAL_BOUNDS`, the others within :data:`SIZE_BOUNDS` and
    :data:`COUNT_BOUNDS`; the :data:`NUMBER_OPTIONS` numbers (ValueError naming the option
    and what it needs)."""
    sizes = {k: v for k, v in SIZE_BOUNDS.items() if k in options}
    if "intervals" in options and method in INTERVAL_BOUNDS:
        sizes["intervals"] = INTERVAL_BOUNDS[method]
    for key, (lo, hi) in sizes.items():
        value = options[key]
        whole = isinstance(value, numbers.Integral) and not isinstance(value, bool)
        if value is not None and not (whole and lo <= value <= hi):
            what = f"the {method} grid" if key == "intervals" else key
            raise ValueError(f"{key} = {value!r}: {what} is an integer from {lo} to {hi}")
    for key, most in COUNT_BOUNDS.items():
        value = options.get(key)
        if value is None or (key == "knots" and isinstance(value, str)):
            continue
        if not isinstance(value, list | tuple) or not 1 <= len(value) <= most:
            raise ValueError(f"{key} = {value!r}: a list of 1 to {most} entries")
        flat = [x for v in value for x in (v if isinstance(v, list | tuple) else [v])]
        if not all(_is_real(x) for x in flat):
            raise ValueError(f"{key} = {value!r}: the entries must be numbers")
    for key in NUMBER_OPTIONS:
        if options.get(key) is not None and not _is_real(options[key]):
            raise ValueError(f"{key} = {options[key]!r}: a number")


def _with_states(options: dict) -> dict:
    """``start`` and ``end`` given as [s, sd, sdd] (a job file, the CLI) made States, and
    ``stop_by`` = S made the end state of a stop by S (ValueError naming the option)."""
    from spctom_casadi.problem.states import State, stop_at

    out = dict(options)
    for key in ("start", "end"):
        value = out.get(key)
        if value is None or isinstance(value, State):
            continue
        values = list(value) if isinstance(value, list | tuple) else None
        if not values or len(values) > 3 or not all(_is_real(v) for v in values):
            raise ValueError(f"{key} = {value!r}: a state is [s, sd, sdd] (sd, sdd optional)")
        try:
            out[key] = State(*values)
        except ValueError as err:
            raise ValueError(f"{key} = {value!r}: {err}") from None
    if out.get("stop_by") is not None:
        if "end" in out:
            raise ValueError("give an end state or stop_by, not both")
        by = out.pop("stop_by")
        if not _is_real(by):
            raise ValueError(f"stop_by = {by!r}: an s in [0, 1]")
        try:
            out["end"] = stop_at(by)
        except ValueError as err:
            raise ValueError(f"stop_by = {by!r}: {err}") from None
    out.pop("stop_by", None)
    return out


def _is_real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)
