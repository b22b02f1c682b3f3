"""SPCTOM by the thesis's method: a phase-plane cubic spline optimized by the FTM.

Chapter 3 and Appendix A, run as in section 4.1:

1. The PCTOM (torque limits only) on the reference grid gives the knot locations (its
   switching points, Table 4.3; plus the midpoints to the ends for a single switching point,
   Table 4.6) and the normalizers of (3.6): its sd at the knots and its end slopes, the
   first-step secants ``sqrt(2 |sdd| / ds)`` with ds the reference grid's step (0.004 on the
   thesis's elbow grid of 250 intervals, 0.01 on its SCORBOT one of 100; docs/method.md#end-slopes).
2. The motion time and the limits of a spline come from :class:`~.phase_spline.SplineProblem`
   (A-8..A-14 on the s grid ``grid``; the end model ``end_model``).
3. Multi-start (section 4.1): four initial guesses (the thesis does not print its guesses:
   ``x = c (1, ..., 1)`` with c = 0.3, 0.5, 0.7, 0.9), each minimized by the FTM
   (:func:`spctom_casadi.solvers.ftm.optimizer.minimize_ftm`); then a restart from three of the
   optima,
   the best one excluded (Tables 4.4-4.6); the best result wins.
4. The returned Trajectory is the winner's A-8..A-10 motion itself, certified by the dense
   check (ratio <= 1.001). If it is broken between grid nodes by more than 0.1 %, the limits
   are backed off by the measured excess and the last start re-run from the winner (at most
   ``max_backoffs`` times), by :func:`spctom_casadi.solvers.certify.certify_with_backoff`
   as every solver.
"""

from __future__ import annotations

import multiprocessing
import pickle
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import Limits
from spctom_casadi.solvers.certify import (
    MAX_BACKOFFS,
    TOLERANCE,
    SolverInfo,
    certify_with_backoff,
    check_motion_time,
)
from spctom_casadi.solvers.ftm.optimizer import FTMResult, minimize_ftm
from spctom_casadi.solvers.ftm.phase_spline import PhaseSpline, SplineProblem
from spctom_casadi.solvers.pctom import end_slopes, solve_pctom
from spctom_casadi.trajectory import Trajectory

METHOD = "ftm"
DEFAULT_STARTS = (0.3, 0.5, 0.7, 0.9)  # x = c (1, ..., 1): the thesis prints no guesses


@dataclass(kw_only=True)
class FtmInfo(SolverInfo):
    """The FTM's diagnostics: the end model and its blends; every start, restart and
    back-off run (x0, time, x, feasible, status, evaluations, iterations); the winner's
    ``knots`` (s, sd), normalized ``x``, ``end_slopes`` and the ``normalizers`` (3.6); the
    grids (``intervals`` of the motion time, ``reference_intervals`` of the PCTOM) and the
    PCTOM's time; the motion's ``sdd_start`` and ``end_jump`` (the jumps of sdd the end
    models make)."""

    end_model: str
    blend: tuple[float, float] | None = None
    start_times: list[float] = field(default_factory=list)
    restart_times: list[float] = field(default_factory=list)
    starts: list[dict] = field(default_factory=list)
    restarts: list[dict] = field(default_factory=list)
    knots: list[tuple[float, float]] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    end_slopes: tuple[float, float] = (0.0, 0.0)
    normalizers: list[float] = field(default_factory=list)
    intervals: int = 0
    reference_intervals: int = 0
    pctom_time: float = 0.0
    evaluations: int = 0
    iterations: int = 0
    backoff_runs: list[dict] = field(default_factory=list)
    ftm_status: str = ""
    sdd_start: float = 0.0
    end_jump: float = 0.0


def reference_pctom(dynamics: PathDynamics, limits: Limits, intervals: int) -> Trajectory:
    """The PCTOM of the normalization (3.6), on ``intervals`` intervals (raises PlanningError
    INFEASIBLE when even the torque limits admit no motion)."""
    return solve_pctom(dynamics, limits.torque_only(), intervals=intervals)


def choose_knots(pctom: Trajectory, knots) -> np.ndarray:
    """Knot locations s: 'pctom' (None) the PCTOM's switching points (section 3.3.2),
    'pctom+midpoints' with the midpoints between each end and its nearest switching point
    added (section 4.1.2), or a list of s."""
    if knots is None or isinstance(knots, str):
        kind = knots or "pctom"
        if kind not in ("pctom", "pctom+midpoints"):
            raise ValueError(f"knots must be 'pctom', 'pctom+midpoints' or a list, got {kind!r}")
        s = np.array([p[0] for p in pctom.info.switching_points], dtype=float)
        s = s[(s > 0) & (s < 1)]
        if s.size == 0:
            raise PlanningError(
                Status.ERROR,
                f"{METHOD}: the PCTOM has no switching point to "
                "put knots at; pass knots=[s_1, ...]",
                pctom.info,
            )
        if kind == "pctom+midpoints":
            s = np.r_[s[0] / 2, s, (1 + s[-1]) / 2]
        return s
    return np.asarray(knots, dtype=float).ravel()


def normalizers(pctom: Trajectory, knots_s: np.ndarray, ds: float) -> np.ndarray:
    """(3.6): the PCTOM's end slope at s = 0, its sd at each knot, its end slope at s = 1."""
    k0, kf = end_slopes(pctom, ds)
    return np.r_[k0, np.interp(knots_s, pctom.s, pctom.sd), kf]


def _feasible(problem: SplineProblem, x: np.ndarray) -> bool:
    return bool(np.isfinite(problem.time(x)) and np.all(problem.constraints(x) >= 0))


def safe_point(problem: SplineProblem, n: int) -> np.ndarray:
    """A feasible ``c (1, ..., 1)``, c = 2^-k: slow motions are feasible (section A.3, Figure
    A.1(d)); raises PlanningError INFEASIBLE when none is, down to c = 2^-20."""
    for k in range(2, 21):
        x = np.full(n, 2.0**-k)
        if _feasible(problem, x):
            return x
    raise PlanningError(
        Status.INFEASIBLE,
        f"{METHOD}: no feasible spline, even the slowest "
        "tried (x = 2^-20): the limits admit no motion of this form",
    )


def _record(x0: np.ndarray, r: FTMResult) -> dict:
    return {
        "x0": x0.tolist(),
        "time": float(r.f) if r.feasible else float("inf"),
        "x": r.x.tolist(),
        "feasible": bool(r.feasible),
        "status": r.status,
        "evaluations": int(r.evaluations),
        "iterations": int(r.iterations),
    }


def _minimize(
    problem: SplineProblem, x0: np.ndarray, seed: int, safe: np.ndarray, options: dict
) -> FTMResult:
    """One FTM run from x0, independent of the runs before it (:meth:`SplineProblem.forget`)."""
    problem.forget()
    return minimize_ftm(
        problem.time, x0, inequality=problem.constraints, rng=seed, safe_point=safe, **options
    )


def _counted_run(problem: SplineProblem, x0, seed: int, safe, options: dict):
    """:func:`_minimize` and the motions it computed (a worker's copy counts its own)."""
    before = problem.evaluations
    r = _minimize(problem, x0, seed, safe, options)
    return r, problem.evaluations - before


def _picklable(problem: SplineProblem) -> bool:
    """Whether the problem can be sent to a worker (a subclass defined in a function cannot:
    its runs stay in this process)."""
    try:
        pickle.dumps(problem)
    except (pickle.PicklingError, AttributeError, TypeError):
        return False
    return True


def _runs(problem: SplineProblem, jobs: list[tuple], safe, options: dict, workers: int):
    """(index, FTMResult) of the runs ``jobs`` = [(x0, seed), ...] as they finish: in this
    process, or on ``workers`` local processes of the batch engine (the runs are independent,
    so the results are the same; Ctrl-C stops the workers)."""
    if workers <= 1 or len(jobs) == 1 or not _picklable(problem):
        for k, (x0, seed) in enumerate(jobs):
            yield k, _minimize(problem, x0, seed, safe, options)
        return
    from spctom_casadi.batch.engine import Engine, Task

    tasks = [
        Task(str(k), _counted_run, (problem, x0, seed, safe, options))
        for k, (x0, seed) in enumerate(jobs)
    ]
    with Engine(min(workers, len(jobs))) as engine:
        for task, value, error in engine.run(tasks):
            if error is not None:
                raise error
            problem.evaluations += value[1]
            yield int(task.key), value[0]


def default_ftm_workers() -> int:
    """Every core this process may use for the runs, or 1 inside a worker process (a child
    of another Python process: a batch, study or Dask worker), where nesting a pool would
    put more processes than cores on the machine."""
    from spctom_casadi.batch.engine import default_workers

    return 1 if multiprocessing.parent_process() is not None else default_workers()


def _stage(problem, jobs: list[tuple], safe, options: dict, workers: int, say, name: str):
    """The runs ``jobs`` = [(x0, seed), ...] of one stage (the starts or the restarts), a
    progress line for each as it finishes; their results and records, in the jobs' order."""
    results: list = [None] * len(jobs)
    for k, r in _runs(problem, jobs, safe, options, workers):
        results[k] = r
        t = _record(jobs[k][0], r)["time"]
        say(f"ftm {name(k)}: T = {t:.4f} s ({r.evaluations} evaluations, {r.status})")
    return results, [_record(x0, r) for (x0, _), r in zip(jobs, results, strict=True)]


def multistart(
    problem: SplineProblem,
    starts: Sequence[np.ndarray],
    safe: np.ndarray,
    *,
    restarts: int = 3,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    workers: int = 1,
    **options,
) -> tuple[FTMResult, list[dict], list[dict]]:
    """Section 4.1: the FTM from every start, then from ``restarts`` of the optima (the best
    excluded); returns the best result and the records of the starts and of the restarts.
    ``workers`` > 1 runs the starts (then the restarts) side by side in local processes."""
    say = progress or (lambda _msg: None)
    jobs = [(x0, seed + k) for k, x0 in enumerate(starts)]
    results, first = _stage(
        problem, jobs, safe, options, workers, say, lambda k: f"start {k + 1}/{len(jobs)}"
    )
    picked = sorted(range(len(results)), key=lambda i: first[i]["time"])[1 : restarts + 1]
    jobs = [(results[i].x, seed + len(starts) + k) for k, i in enumerate(picked)]
    more, again = _stage(
        problem,
        jobs,
        safe,
        options,
        workers,
        say,
        lambda k: f"restart {k + 1}/{len(jobs)} from the optimum of start {picked[k] + 1}",
    )
    feasible = [r for r in results + more if r.feasible]
    if not feasible:
        raise PlanningError(
            Status.INFEASIBLE,
            f"{METHOD}: no start reached a feasible spline",
            {"starts": first, "restarts": again},
        )
    return min(feasible, key=lambda r: r.f), first, again


def _starts(starts, n: int) -> list[np.ndarray]:
    """Initial guesses: scalars c mean c (1, ..., 1); vectors are taken as they are."""
    out = []
    for c in DEFAULT_STARTS if starts is None else starts:
        v = np.full(n, float(c)) if np.isscalar(c) else np.asarray(c, dtype=float).ravel()
        if v.size != n:
            raise ValueError(f"a start needs {n} entries (end slopes and knots), got {v.size}")
        out.append(v)
    if not out:
        raise ValueError("give at least one start")
    return out


def _backoff_plan(problem: SplineProblem, best: FTMResult, seed: int, options: dict):
    """``plan(margin)`` for :func:`certify_with_backoff`: the winner's motion at margin 0;
    at a larger margin the FTM re-run from the last winner with the limits backed off.
    Returns the plan, the records of the back-off runs (filled as it runs) and its state
    (``state["best"]``: the result the last plan comes from)."""
    runs: list[dict] = []
    state = {"best": best}

    def plan(margin: float) -> Trajectory:
        if margin > problem.margin:
            problem.margin = margin
            safe = safe_point(problem, best.x.size)
            x0 = state["best"].x
            state["best"] = _minimize(problem, x0, seed + 1000 + len(runs), safe, options)
            runs.append(_record(x0, state["best"]) | {"margin": margin})
            if not state["best"].feasible:
                raise PlanningError(
                    Status.INFEASIBLE,
                    f"{METHOD}: no feasible spline after backing off the limits by {margin:.2e}",
                )
        problem.forget()  # the motion of x from no hint, wherever the run was made
        traj = problem.trajectory(state["best"].x, METHOD)
        traj.sdd_jumps = "ends"  # the end models jump in sdd at rest and at node N-1
        return traj

    return plan, runs, state


def solve_ftm(
    dynamics: PathDynamics,
    limits: Limits,
    *,
    intervals=250,
    progress: Callable[[str], None] | None = None,
    tolerance: float = TOLERANCE,
    max_backoffs: int = MAX_BACKOFFS,
    max_time: float | None = None,
    knots=None,
    starts=None,
    seed: int = 0,
    end_model: str = "jerk",
    reference_intervals: int | None = None,
    restarts: int = 3,
    step: float = 0.2,
    tol: float = 1e-4,
    max_evaluations: int = 20000,
    blend: float | None = None,
    workers: int | None = None,
) -> Trajectory:
    """SPCTOM by the thesis's spline + FTM method (module docstring); a certified Trajectory.

    ``knots``: None or 'pctom' (the PCTOM's switching points), 'pctom+midpoints', or a list
    of s. ``intervals``: intervals of the uniform s grid of the motion time (A-8..A-10), or
    the grid itself; the thesis's grids are 250 (elbow) and 100 (SCORBOT) intervals.
    ``reference_intervals``: intervals of the PCTOM giving the knots and normalizers
    (default: ``intervals``). ``starts``: initial guesses (scalars c for c (1, ..., 1), or
    vectors of p + 2 entries); default 0.3, 0.5, 0.7, 0.9. ``end_model``: 'jerk' (ends
    sd ~ s^(2/3) and a start free of the steps' parasitic mode; the default, as it converges
    with the grid) or 'linear' (the thesis's spline and steps literally). ``step``, ``tol``,
    ``max_evaluations``: FTM settings per run (first simplex side, stopping tolerance,
    evaluation budget). ``blend``: the width in s of the 'jerk' model's end blends (default:
    half the way to the nearest knot). ``progress``: called with a line of text per start.
    ``workers``: local processes for the starts and the restarts, which are independent runs
    (each from no secant hint, its own seed), so any number gives the same plan; None (the
    default): every core this process may use, unless it is itself a worker process (a batch
    or study task, whose siblings use the cores already: then 1, the runs in this process).
    ``tolerance``, ``max_backoffs``: the dense check's (module docstring, step 4);
    ``max_time``: a bound on the motion time (PlanningError INFEASIBLE above it).

    Raises ValueError for limits without jerk limits or bad knots; PlanningError INFEASIBLE
    when the PCTOM or every spline is infeasible, ERROR when the default knots are wanted
    but the PCTOM has no switching point, LIMITS_VIOLATED if the back-offs do not suffice.
    """
    t0 = time.perf_counter()
    say = progress or (lambda _msg: None)
    grid = intervals
    n_ref = reference_intervals or (int(grid) if np.isscalar(grid) else 250)
    pctom = reference_pctom(dynamics, limits, n_ref)
    knots_s = choose_knots(pctom, knots)
    scale = normalizers(pctom, knots_s, 1.0 / n_ref)
    spline = PhaseSpline(knots_s, end_model, None if blend is None else (blend, blend))
    problem = SplineProblem(dynamics, limits, spline, scale, grid, cancel_mode=end_model == "jerk")
    # line searches and walks no finer than tol, the polyhedron size that ends an FTM pass:
    # 23-40 % fewer motions on the thesis cases, the best times within -4e-4 .. +1e-4 of the
    # full search's (the starts of one case spread by 1e-3; docs/speed.md, "The thesis method")
    options = {"step": step, "tol": tol, "max_evaluations": max_evaluations, "resolution": tol}
    safe = safe_point(problem, scale.size)
    best, first, again = multistart(
        problem,
        _starts(starts, scale.size),
        safe,
        restarts=restarts,
        seed=seed,
        progress=say,
        workers=default_ftm_workers() if workers is None else workers,
        **options,
    )
    plan, backoffs, state = _backoff_plan(problem, best, seed, options)

    def described(margin: float) -> Trajectory:
        traj = plan(margin)
        seconds = time.perf_counter() - t0
        traj.info = _info(problem, pctom, state["best"], first, again, backoffs, n_ref, seconds)
        return traj

    traj = certify_with_backoff(
        described, max_backoffs=max_backoffs, tolerance=tolerance, progress=say
    )
    return check_motion_time(traj, max_time)


def _info(
    problem: SplineProblem,
    pctom: Trajectory,
    best: FTMResult,
    first: list,
    again: list,
    backoffs: list[dict],
    n_ref: int,
    seconds: float,
) -> FtmInfo:
    """The solver's diagnostics (``Trajectory.info``)."""
    p = problem.scale * best.x
    m = problem.motion(best.x)
    runs = first + again + backoffs
    return FtmInfo(
        end_model=problem.spline.end_model,
        blend=problem.spline.blend if problem.spline.end_model == "jerk" else None,
        start_times=[r["time"] for r in first],
        restart_times=[r["time"] for r in again],
        starts=first,
        restarts=again,
        knots=[(float(s), float(v)) for s, v in zip(problem.spline.knots_s, p[1:-1], strict=True)],
        x=best.x.tolist(),
        end_slopes=(float(p[0]), float(p[-1])),
        normalizers=problem.scale.tolist(),
        intervals=int(problem.s.size - 1),
        reference_intervals=n_ref,
        pctom_time=pctom.motion_time,
        evaluations=problem.evaluations,  # motions computed, every run and search
        iterations=sum(r["iterations"] for r in runs),
        margin=problem.margin,
        backoffs=len(backoffs),
        backoff_runs=list(backoffs),
        ftm_status=best.status,
        sdd_start=float(m.sdd[0]),
        end_jump=float(m.end_jump),
        solve_seconds=seconds,
    )
