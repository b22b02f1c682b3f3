"""A motion of a given duration D along the path, within every limit: the smoothest one by
the criterion below (synchronizing with a conveyor or a second arm).

Decision (the criterion): of the motions of duration D, the one that needs the smallest
uniform fraction f of every limit's range (torque and torque rate about their midpoints,
the symmetric joint and tool limits of their maxima): the least worst ratio, min over
motions of max over samples and kinds. It is found as the f at which the time-optimal
motion within the limits shrunk to f (:meth:`Limits.shrunk`) lasts D: T(f) falls as f grows
(more room, a faster optimum), so a bracketing search on f (a power-law step, else
bisection) to ``rtol`` gives the smallest f with T(f) <= D; the duration is then made
exact by a solve with every step fixed at D / N within the limits at that f, started from
the motion at f (the fixed steps leave a feasibility problem, answered next to its start).
For plain retiming the exact time scaling of :func:`spctom_casadi.retime.slowed_to` is the
criterion instead (velocity, acceleration and jerk scale with different powers there).
Near the fraction where gravity alone fills the torque range, T(f) grows without bound and
each solve needs more iterations (the elbow: D = 4 s, 1.6 x its optimum, 30 s in all).

D below the time-optimal motion within the full limits is refused (PlanningError
INFEASIBLE, the optimum named).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace

from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import Limits
from spctom_casadi.problem.states import REST_END, REST_START, State
from spctom_casadi.solvers.certify import MAX_BACKOFFS, TOLERANCE
from spctom_casadi.solvers.transcription import Transcription, initial_guess
from spctom_casadi.trajectory import Trajectory

FRACTION_RTOL = 1e-3  # the bisection on f: the plan needs at most 0.1 % more than the least f


def solve_duration(
    dynamics: PathDynamics,
    limits: Limits,
    duration: float,
    *,
    intervals: int = 200,
    progress: Callable[[str], None] | None = None,
    tolerance: float = TOLERANCE,
    rtol: float = FRACTION_RTOL,
    guess="quintic",
    max_backoffs: int = MAX_BACKOFFS,
    max_time: float | None = None,
    refine_tol: float | None = None,
    start: State = REST_START,
    end: State = REST_END,
    **options,
) -> Trajectory:
    """The motion of exactly ``duration`` s along the path within ``limits`` that needs the
    least uniform fraction of them (module docstring), certified against ``limits``;
    ``info.fraction`` is that fraction, ``info.optimal_time`` the time-optimal motion's."""
    if not (isinstance(duration, int | float) and math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    if refine_tol is not None or (start, end) != (REST_START, REST_END):
        raise ValueError("a fixed duration plans rest to rest on one grid (no refine, no states)")
    if max_time is not None and duration > max_time:
        raise ValueError(f"duration {duration:g} s is above max_time {max_time:g} s")
    t0, say = time.perf_counter(), progress or (lambda _m: None)
    solve = {"tolerance": tolerance, "max_backoffs": max_backoffs}
    tr = Transcription(dynamics, intervals, limits=limits, **options)
    fastest = tr.solve(limits, initial_guess(dynamics, limits, guess), **solve)
    optimum = fastest.motion_time
    if duration < optimum * (1 - 1e-9):
        raise PlanningError(
            Status.INFEASIBLE,
            f"ipopt: a duration of {duration:.6g} s is below the time-optimal motion, "
            f"{optimum:.6g} s: no motion within the limits is that fast",
            fastest.info,
        )
    lo, hi, best = 0.0, 1.0, fastest
    while hi - lo > rtol * hi and best.motion_time < duration * (1 - rtol / 2):
        mid = _next_fraction(lo, hi, best.motion_time, duration)
        try:
            traj = tr.solve(limits.shrunk(mid), **solve)  # warm from the last
        except PlanningError:  # no motion within that fraction (gravity needs more)
            lo = mid
            continue
        if traj.motion_time <= duration:
            hi, best = mid, traj
        else:
            lo = mid
        say(f"duration {duration:g} s: fraction {mid:.4f}, T = {traj.motion_time:.5g} s")
    exact = tr.solve(limits.shrunk(hi), best, duration=duration, **solve)
    # the steps are equal to Ipopt's tolerance (~1e-9): the last digits by exact time scaling
    plan = replace(exact.time_scaled(duration), limits=limits).certified(tolerance)
    plan.info.fraction, plan.info.optimal_time = hi, optimum
    plan.info.solve_seconds = time.perf_counter() - t0
    return plan


def _next_fraction(lo: float, hi: float, T_hi: float, duration: float) -> float:
    """The next f to try in the bracket (lo, hi], T(hi) <= duration: where T ~ f^(-1/2) (a
    torque-limited motion: T scales with 1 / sqrt of the torque room) puts T = duration,
    kept inside the bracket (else its midpoint). A stop at T within rtol / 2 of the duration
    below it bounds f within ~rtol of the least (dT / T = -df / (2 f))."""
    f = hi * (T_hi / duration) ** 2
    return f if lo < f < hi else 0.5 * (lo + hi)
