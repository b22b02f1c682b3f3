"""SPCTOM by the thesis's method: a phase-plane cubic spline optimized by the FTM.

Chapter 3 and Appendix A, run as in section 4.1:

1. The PCTOM (torque limits only) on the reference grid gives the knot locations (its
   switching points, Table 4.3; plus the midpoints to the ends for a single switching point,
   Table 4.6) and the normalizers of (3.6): its sd at the knots and its end slopes, the
   first-step secants ``sqrt(2 |sdd| / ds)`` with ds the reference grid's step (0.004 on the
   thesis's elbow grid of 250 intervals, 0.01 on its SCORBOT one of 100; docs/method.md#end-slopes).
2. The motion time and the limits of a spline come from :class:`~.spline.SplineProblem`
   (A-8..A-14 on the s grid ``grid``; the end model ``end_model``).
3. Multi-start (section 4.1): four initial guesses (the thesis does not print its guesses:
   ``x = c (1, ..., 1)`` with c = 0.3, 0.5, 0.7, 0.9), each minimized by the FTM
   (:func:`spctom_casadi.solvers.ftm.optimizer.minimize_ftm`); then a restart from three of the
   optima,
   the best one excluded (Tables 4.4-4.6); the best result wins.
4. The returned Trajectory is the winner's A-8..A-10 motion itself, certified by the dense
   check (ratio <= 1.001). If it is broken between grid nodes by more than 0.1 %, the limits
   are backed off by the measured excess and the last start re-run from the winner (at most
   ``max_backoffs`` times), as the other solvers do.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import Limits
from spctom_casadi.solvers.ftm.optimizer import FTMResult, minimize_ftm
from spctom_casadi.solvers.ftm.phase_spline import PhaseSpline, SplineProblem
from spctom_casadi.solvers.pctom import end_slopes, solve_pctom
from spctom_casadi.trajectory import Trajectory

METHOD = "ftm"
DEFAULT_STARTS = (0.3, 0.5, 0.7, 0.9)  # x = c (1, ..., 1): the thesis prints no guesses
CHECK_TOLERANCE = 1e-3  # the dense check's 0.1 %


def reference_pctom(dynamics: PathDynamics, limits: Limits, n_grid: int) -> Trajectory:
    """The PCTOM of the normalization (3.6), on ``n_grid`` intervals (raises PlanningError
    INFEASIBLE when even the torque limits admit no motion)."""
    return solve_pctom(dynamics, limits.torque_only(), n_grid=n_grid)


def choose_knots(pctom: Trajectory, knots) -> np.ndarray:
    """Knot locations s: 'pctom' (None) the PCTOM's switching points (section 3.3.2),
    'pctom+midpoints' with the midpoints between each end and its nearest switching point
    added (section 4.1.2), or a list of s."""
    if knots is None or isinstance(knots, str):
        kind = knots or "pctom"
        if kind not in ("pctom", "pctom+midpoints"):
            raise ValueError(f"knots must be 'pctom', 'pctom+midpoints' or a list, got {kind!r}")
        s = np.array([p[0] for p in pctom.info["switching_points"]], dtype=float)
        s = s[(s > 0) & (s < 1)]
        if s.size == 0:
            raise PlanningError(
                Status.ERROR,
                f"{METHOD}: the PCTOM has no switching point to "
                "put knots at; pass knots=[s_1, ...]",
                dict(pctom.info),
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
    return minimize_ftm(
        problem.time, x0, inequality=problem.constraints, rng=seed, safe_point=safe, **options
    )


def multistart(
    problem: SplineProblem,
    starts: Sequence[np.ndarray],
    safe: np.ndarray,
    *,
    restarts: int = 3,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    **options,
) -> tuple[FTMResult, list[dict], list[dict]]:
    """Section 4.1: the FTM from every start, then from ``restarts`` of the optima (the best
    excluded); returns the best result and the records of the starts and of the restarts."""
    say = progress or (lambda _msg: None)
    results, first = [], []
    for k, x0 in enumerate(starts):
        r = _minimize(problem, x0, seed + k, safe, options)
        results.append(r)
        first.append(_record(x0, r))
        say(
            f"ftm start {k + 1}/{len(starts)}: T = {first[-1]['time']:.4f} s "
            f"({r.evaluations} evaluations, {r.status})"
        )
    order = sorted(range(len(results)), key=lambda i: first[i]["time"])
    again = []
    for k, i in enumerate(order[1 : restarts + 1]):
        r = _minimize(problem, results[i].x, seed + len(starts) + k, safe, options)
        results.append(r)
        again.append(_record(results[i].x, r))
        say(
            f"ftm restart {k + 1}/{min(restarts, len(order) - 1)} from the optimum of start "
            f"{i + 1}: T = {again[-1]['time']:.4f} s ({r.evaluations} evaluations)"
        )
    feasible = [r for r in results if r.feasible]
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


def _certify(
    problem: SplineProblem, best: FTMResult, seed: int, options: dict, max_backoffs: int, say
) -> tuple[Trajectory, FTMResult, list[dict]]:
    """The winner's motion, densely checked; on a violation beyond 0.1 % the limits are backed
    off by the measured excess and the FTM re-run from the winner. Returns the (unraised)
    trajectory, the result it comes from and the records of the back-off runs."""
    runs = []
    for attempt in range(max_backoffs + 1):
        traj = problem.trajectory(best.x, METHOD)
        check = traj.check(per_interval=8, tolerance=CHECK_TOLERANCE)
        if check.ok or attempt == max_backoffs:
            return traj, best, runs
        worst = check.worst
        problem.margin = 1 - (1 - problem.margin) / worst * (1 - CHECK_TOLERANCE / 4)
        say(
            f"ftm: dense check ratio {worst:.5f} > {1 + CHECK_TOLERANCE}: limits backed off "
            f"by {problem.margin:.2e}, re-running from the winner"
        )
        safe = safe_point(problem, best.x.size)
        x0, best = best.x, _minimize(problem, best.x, seed + 1000 + attempt, safe, options)
        runs.append(_record(x0, best) | {"margin": problem.margin})
        if not best.feasible:
            raise PlanningError(
                Status.INFEASIBLE,
                f"{METHOD}: no feasible spline after "
                f"backing off the limits by {problem.margin:.2e}",
            )
    raise AssertionError("unreachable")  # pragma: no cover


def solve_ftm(
    dynamics: PathDynamics,
    limits: Limits,
    *,
    knots=None,
    grid=250,
    starts=None,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    end_model: str = "jerk",
    reference_grid: int | None = None,
    restarts: int = 3,
    step: float = 0.2,
    tol: float = 1e-4,
    max_evaluations: int = 20000,
    max_backoffs: int = 3,
    blend: float | None = None,
) -> Trajectory:
    """SPCTOM by the thesis's spline + FTM method (module docstring); a certified Trajectory.

    ``knots``: None or 'pctom' (the PCTOM's switching points), 'pctom+midpoints', or a list
    of s. ``grid``: intervals of the uniform s grid of the motion time (A-8..A-10), or the grid
    itself; the thesis's grids are 250 (elbow) and 100 (SCORBOT) intervals. ``reference_grid``:
    intervals of the PCTOM giving the knots and normalizers (default: ``grid``). ``starts``:
    initial guesses (scalars c for c (1, ..., 1), or vectors of p + 2 entries); default
    0.3, 0.5, 0.7, 0.9. ``end_model``: 'jerk' (ends sd ~ s^(2/3) and a start free of the
    steps' parasitic mode; the default, as it converges with the grid) or 'linear' (the
    thesis's spline and steps literally). ``step``, ``tol``, ``max_evaluations``: FTM settings
    per run (first simplex side, stopping tolerance, evaluation budget). ``blend``: the width
    in s of the 'jerk' model's end blends (default: half the way to the nearest knot).
    ``progress``: called with a line of text per start.

    Raises ValueError for limits without jerk limits or bad knots; PlanningError INFEASIBLE
    when the PCTOM or every spline is infeasible, ERROR when the default knots are wanted
    but the PCTOM has no switching point, LIMITS_VIOLATED if the back-offs do not suffice.
    """
    t0 = time.perf_counter()
    say = progress or (lambda _msg: None)
    n_ref = reference_grid or (int(grid) if np.isscalar(grid) else 250)
    pctom = reference_pctom(dynamics, limits, n_ref)
    knots_s = choose_knots(pctom, knots)
    scale = normalizers(pctom, knots_s, 1.0 / n_ref)
    spline = PhaseSpline(knots_s, end_model, None if blend is None else (blend, blend))
    problem = SplineProblem(dynamics, limits, spline, scale, grid, cancel_mode=end_model == "jerk")
    options = {"step": step, "tol": tol, "max_evaluations": max_evaluations}
    safe = safe_point(problem, scale.size)
    best, first, again = multistart(
        problem,
        _starts(starts, scale.size),
        safe,
        restarts=restarts,
        seed=seed,
        progress=say,
        **options,
    )
    traj, best, backoffs = _certify(problem, best, seed, options, max_backoffs, say)
    traj.info = _info(problem, pctom, best, first, again, backoffs, n_ref, time.perf_counter() - t0)
    return traj.certified(per_interval=8, tolerance=CHECK_TOLERANCE)


def _info(
    problem: SplineProblem,
    pctom: Trajectory,
    best: FTMResult,
    first: list,
    again: list,
    backoffs: list[dict],
    n_ref: int,
    seconds: float,
) -> dict:
    """The solver's diagnostics (``Trajectory.info``)."""
    p = problem.scale * best.x
    m = problem.motion(best.x)
    runs = first + again + backoffs
    return {
        "solver": "ftm",
        "end_model": problem.spline.end_model,
        "blend": problem.spline.blend if problem.spline.end_model == "jerk" else None,
        "start_times": [r["time"] for r in first],
        "restart_times": [r["time"] for r in again],
        "starts": first,
        "restarts": again,
        "knots": [
            (float(s), float(v)) for s, v in zip(problem.spline.knots_s, p[1:-1], strict=True)
        ],
        "x": best.x.tolist(),
        "end_slopes": (float(p[0]), float(p[-1])),
        "normalizers": problem.scale.tolist(),
        "grid": int(problem.s.size - 1),
        "reference_grid": n_ref,
        "pctom_time": pctom.motion_time,
        "evaluations": problem.evaluations,  # motions computed, every run and search
        "iterations": sum(r["iterations"] for r in runs),
        "margin": problem.margin,
        "backoffs": len(backoffs),
        "backoff_runs": backoffs,
        "ftm_status": best.status,
        "sdd_start": float(m.sdd[0]),
        "end_jump": float(m.end_jump),
        "solve_seconds": seconds,
    }
