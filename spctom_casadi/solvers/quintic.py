"""The quintic baseline (thesis 4.3, eqs. 4.7-4.11): a rest-to-rest fifth-order s(t).

With ``u = t / t_q`` the boundary conditions (4.11) give the unique quintic (4.10)

    s = 10 u^3 - 15 u^4 + 6 u^5,        s' = 30 u^2 (1 - u)^2,
    s'' = 60 u (1 - u) (1 - 2 u),       s''' = 60 (1 - 6 u + 6 u^2)     (primes: d/du)

whose peaks ``max s' = 15/8`` (u = 1/2) and ``max |s''| = 10 / sqrt(3) = 5.7735`` (u = 1/2 -+
sqrt(3)/6) give the motion time (4.7-4.9) ``t_q = max(15 d / (8 v_max), sqrt(5.77 d / a_max))``
for a Cartesian path of length d and end-effector limits v_max, a_max.

Representation: a :class:`Trajectory` is piecewise cubic in t with a constant pseudo-jerk per
interval. The nodes carry the exact s, sd and sdd of the quintic; each interval's sddd is the
*mean* jerk ``(sdd(t_{i+1}) - sdd(t_i)) / h``, so the cubic matches sdd exactly at both ends
(sdd, hence the planned torque, is continuous across nodes) and s, sd at the interval end
within ``|s''''| h^4 / 24`` and ``|s''''| h^3 / 12`` (Taylor expansion; ``|s''''| <= 360 /
t_q^4``). The jerk itself is a staircase: within ``|s''''| h / 2`` of the true jerk.

The quintic is not time-optimal and nothing keeps it within the actuator limits: it is returned
certified (:meth:`Trajectory.certified`, as every solver's plan) when within them; otherwise
PlanningError (LIMITS_VIOLATED), unless ``allow_violation`` (the tracking study runs the
thesis's 2.0 s quintic whatever it does): then it comes back with status LIMITS_VIOLATED, a
motion to simulate, not a plan. :func:`stretch_to_limits` finds the fastest quintic within
the torque and jerk limits (a feasible initial guess for the transcription solvers).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem import constraints
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import Limits
from spctom_casadi.solvers.certify import TOLERANCE, SolverInfo, check_motion_time
from spctom_casadi.trajectory import Trajectory

PEAK_VELOCITY = 15.0 / 8.0  # max s'(u) (4.8)
PEAK_ACCELERATION = 5.77  # max |s''(u)| = 10/sqrt(3) = 5.7735, rounded as in (4.9)
STRETCHES = 20  # stretch_to_limits: at most this many 0.2 % stretches to pass the dense check


@dataclass(kw_only=True)
class QuinticInfo(SolverInfo):
    """The quintic's diagnostics: its ``duration`` t_q and where it came from
    (``duration_source``: given, v_max/a_max (4.7-4.9) or the bisection of
    :func:`stretch_to_limits`, with its ``bracket``), the path length and end-effector limits
    when they set it, and ``stretches`` (the 0.2 % stretches the dense check asked for)."""

    duration: float = 0.0
    duration_source: str = "given"
    path_length: float | None = None
    v_max: float | None = None
    a_max: float | None = None
    bracket: tuple[float, float] | None = None
    stretches: int = 0


def quintic_profile(u) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """s(u) and its first three u-derivatives for u in [0, 1] (4.10, 4.11)."""
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    ds = 30 * u**2 * (1 - u) ** 2
    dds = 60 * u * (1 - u) * (1 - 2 * u)
    ddds = 60 * (1 - 6 * u + 6 * u**2)
    return s, ds, dds, ddds


def quintic_duration(
    length: float, v_max: float | None = None, a_max: float | None = None
) -> float:
    """t_q = max(t_v, t_a) (4.7-4.9), over whichever of v_max, a_max is given."""
    if v_max is None and a_max is None:
        raise ValueError("give duration, or v_max and/or a_max")
    times = []
    for name, value in (("v_max", v_max), ("a_max", a_max)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be positive and finite, got {value}")
    if v_max is not None:
        times.append(15.0 * length / (8.0 * v_max))  # (4.8)
    if a_max is not None:
        times.append(math.sqrt(PEAK_ACCELERATION * length / a_max))  # (4.9)
    return max(times)


def quintic_trajectory(
    dynamics: PathDynamics,
    limits: Limits,
    duration: float,
    intervals: int = 400,
    info: QuinticInfo | None = None,
) -> Trajectory:
    """The quintic of duration t_q on ``intervals`` uniform intervals (mean-jerk cubics)."""
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"the quintic duration must be positive and finite, got {duration}")
    if int(intervals) != intervals or intervals < 1:
        raise ValueError(f"intervals must be a positive integer, got {intervals}")
    u = np.linspace(0.0, 1.0, int(intervals) + 1)
    s, ds, dds, _ = quintic_profile(u)
    t, sd, sdd = u * duration, ds / duration, dds / duration**2
    sddd = np.diff(sdd) / np.diff(t)  # the interval's mean jerk: sdd exact at both ends
    info = info or QuinticInfo()
    info.duration = float(duration)
    return Trajectory(dynamics, limits, t, s, sd, sdd[:-1], sddd, "quintic", info=info)


def solve_quintic(
    dynamics: PathDynamics,
    limits: Limits,
    *,
    duration: float | None = None,
    v_max: float | None = None,
    a_max: float | None = None,
    intervals: int = 400,
    progress: Callable[[str], None] | None = None,
    tolerance: float = TOLERANCE,
    max_time: float | None = None,
    allow_violation: bool = False,
) -> Trajectory:
    """The rest-to-rest quintic along the path (4.7-4.11), certified against ``limits``.

    Give ``duration`` (t_q in s) or the end-effector limits ``v_max`` [m/s] and/or ``a_max``
    [m/s^2] with d = ``dynamics.path.length()``. Raises PlanningError(LIMITS_VIOLATED) when the
    quintic breaks a limit. With ``allow_violation`` (the tracking study's thesis quintic) it
    is returned instead, with status LIMITS_VIOLATED and its check: not a plan, and never
    returned by :func:`spctom_casadi.solvers.solve`, which refuses the option.
    """
    start = time.perf_counter()
    limits.check_robot(dynamics.n)
    info = QuinticInfo()
    if duration is None:
        d = dynamics.path.length()
        duration = quintic_duration(d, v_max, a_max)
        info = QuinticInfo(
            duration_source="v_max/a_max (4.7-4.9)", path_length=d, v_max=v_max, a_max=a_max
        )
    elif v_max is not None or a_max is not None:
        raise ValueError("give either duration or v_max/a_max, not both")
    traj = quintic_trajectory(dynamics, limits, float(duration), intervals, info)
    traj.info.solve_seconds = time.perf_counter() - start
    if progress:
        progress(f"quintic: t_q = {duration:.4g} s ({info.duration_source})")
    try:
        return check_motion_time(traj.certified(tolerance=tolerance), max_time)
    except PlanningError as err:
        if not (allow_violation and err.status == Status.LIMITS_VIOLATED):
            raise
    return traj  # status LIMITS_VIOLATED, set by certified()


def _ratio_polynomials(r2, r3, ds, dds, ddds) -> list[np.ndarray]:
    """Every row's normalized value ``(2 v - (hi + lo)) / (hi - lo)`` on the samples as a
    polynomial in y = 1 / t_q (sd = ds y, sdd = dds y^2, sddd = ddds y^3), highest power
    first, samples and rows flattened: the bisection evaluates it with a Horner step per
    power (a fifth of the cost of forming the rows at every t_q)."""
    polys = []
    ds2, ds3 = (ds**2)[:, None], (ds**3)[:, None]
    ds1, dd1, ddd1 = ds[:, None], dds[:, None], ddds[:, None]
    if r2.names:
        P, Q, R, S = r2.coeffs
        polys.append(_normalized(r2, [P * dd1 + Q * ds2, S * ds1, R]))
    if r3.names:
        a, b, c, d, e, f = r3.coeffs
        polys.append(
            _normalized(
                r3, [a * ddd1 + b * ds1 * dd1 + c * ds3, e * dd1 + f * ds2, d * ds1, 0.0 * d]
            )
        )
    return polys


def _normalized(rows, coeffs: list) -> np.ndarray:
    """(powers, samples x rows) of ``(2 v - (hi + lo)) / (hi - lo)``, v = sum coeffs y^k."""
    width = rows.hi - rows.lo
    out = np.stack([np.broadcast_to(2 * c / width, coeffs[0].shape) for c in coeffs])
    out[-1] -= (rows.hi + rows.lo) / width
    return out.reshape(len(coeffs), -1)


def _worst_ratio(polys: list[np.ndarray], duration: float) -> float:
    """Worst ratio over every limit row of the exact quintic of duration t_q."""
    y, worst = 1.0 / duration, 0.0
    for poly in polys:
        value = poly[0]
        for c in poly[1:]:
            value = value * y + c
        worst = max(worst, float(np.max(np.abs(value))))
    return worst


def stretch_to_limits(
    dynamics: PathDynamics,
    limits: Limits,
    *,
    intervals: int = 400,
    progress: Callable[[str], None] | None = None,
    tolerance: float = TOLERANCE,
    max_time: float | None = None,
    rtol: float = 1e-4,
    samples: int = 4001,
    certify: bool = True,
) -> Trajectory:
    """The fastest quintic within the torque (and jerk) limits, by bisection on t_q.

    The path coefficients do not depend on t_q (s(u) is fixed), so one evaluation on a fine u
    grid serves every t_q. The bracket is grown by factors of 2 from 1 s; the bisection stops
    at a relative width ``rtol``; the result is the upper (feasible) end, densely certified
    (a few 0.1 % stretches absorb the grid-to-dense difference). Raises PlanningError
    (INFEASIBLE) when even a very slow quintic breaks a limit (gravity alone too heavy).
    ``certify=False``: the upper end as it is, not densely checked (a starting point for
    another solver, which certifies its own plan).
    """
    start = time.perf_counter()
    limits.check_robot(dynamics.n)
    u = np.linspace(0.0, 1.0, samples)
    s, ds, dds, ddds = quintic_profile(u)
    co = dynamics.evaluate(s)
    # the rows do not depend on t_q: their polynomials in 1 / t_q are built once
    r2, r3 = constraints.second_order(co, limits), constraints.third_order(co, limits)
    polys = _ratio_polynomials(r2, r3, ds, dds, ddds)

    def feasible(tq: float) -> bool:
        return _worst_ratio(polys, tq) <= 1.0

    lo, hi = _bracket(feasible)
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if feasible(mid) else (mid, hi)
    bracket = (lo, hi)
    if progress:
        progress(f"quintic: the fastest within the limits, t_q in [{lo:.5g}, {hi:.5g}] s")
    if not certify:
        info = QuinticInfo(duration_source="stretch_to_limits (bisection)", bracket=bracket)
        return quintic_trajectory(dynamics, limits, hi, intervals, info)
    for k in range(STRETCHES):
        info = QuinticInfo(duration_source="stretch_to_limits (bisection)", bracket=bracket)
        traj = quintic_trajectory(dynamics, limits, hi, intervals, info)
        traj.info.stretches, traj.info.solve_seconds = k, time.perf_counter() - start
        try:
            return check_motion_time(traj.certified(tolerance=tolerance), max_time)
        except PlanningError as err:
            if err.status != Status.LIMITS_VIOLATED:
                raise
        hi *= 1.002  # not a back-off of the limits: a slower quintic of the same shape
    raise PlanningError(Status.ERROR, "stretched quintic fails its dense check", traj.info)


def _bracket(feasible, t0: float = 1.0, grow: int = 40) -> tuple[float, float]:
    """(infeasible, feasible) durations, found by doubling/halving from t0."""
    hi = t0
    for _ in range(grow):
        if feasible(hi):
            break
        hi *= 2.0
    else:
        raise PlanningError(
            Status.INFEASIBLE, f"no quintic up to {hi:.3g} s stays within the limits"
        )
    lo = hi / 2.0
    for _ in range(grow):
        if not feasible(lo):
            return lo, hi
        lo, hi = lo / 2.0, lo
    raise PlanningError(Status.ERROR, "every quintic duration is feasible: limits unbounded?")
