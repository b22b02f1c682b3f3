"""A prototype measured, not part of the package: the transcription on a grid in s.

    python benchmarks/spatial_grid.py [--m 5,10,20,40] [--expand] [--time-grid]

The path's parameter fixed at the nodes, a free time step per interval (the "grid in s" of
docs/speed.md); plain retiming of the benchmark's random walks (7 joints, v 2 / a 5 /
j 50, as ``bench_new_paths.py``). Prints per m: the grid, Ipopt's iterations (all solves)
and back-offs, the motion time, the certificate's worst ratio and the wall time; with
``--time-grid`` the package's retime (uniform time grid, N = 200) beside it.

The method: the same problem as :mod:`spctom_casadi.solvers.transcription` (states (s, sd,
sdd), the pseudo-jerk as the control, the motion time minimized), the nodes fixed in s,
``s_i = i / N``, a step h_i per interval; on interval i the pseudo-jerk u_i is constant
(the triple integrator, integrated exactly):

    ds = sd_i h_i + sdd_i h_i^2 / 2 + u_i h_i^3 / 6,  sd_i+1 = sd_i + sdd_i h_i + u_i h_i^2 / 2,
    sdd_i+1 = sdd_i + u_i h_i,

and the objective is sum h_i. The rows at the nodes have constant coefficients (the path's
at s_i): the path enters as NLP parameters, one NLP per (N, row counts) serves every path.
Rows: second-order ones at each node and each interval's mid-time, third-order ones at
each interval's start, mid-time and end; the mid-time state's s is a variable inside the
interval, and its coefficients the quadratic through those at s_i, s_i + ds / 2, s_i+1.
Only rest to rest. What it lacks before it could be a solver (docs/speed.md): derivatives
that are not the virtual machine's (a Hessian call 23 ms at N = 180), rows between the
points (its plans break limits by up to 0.15 % there, so a back-off re-solve follows),
and warm back-off re-solves (from the solution alone they took 100+ iterations at m = 40).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem import curves
from spctom_casadi.problem.constraints import Rows, second_order, third_order
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import Limits
from spctom_casadi.problem.states import REST_END, REST_START, State
from spctom_casadi.solvers.certify import (
    MAX_BACKOFFS,
    TOLERANCE,
    SolverInfo,
    certify_with_backoff,
    check_motion_time,
)
from spctom_casadi.trajectory import Trajectory

PER_SEGMENT = 20  # intervals per waypoint segment of a waypoint path
MIN_INTERVALS = 60  # and at least this many (a path without waypoints: 200)
DEFAULT_INTERVALS = 200
MIN_STEP = 1e-9  # a step's lower bound [s]: positive, so that no interval is skipped
GUESS_FRACTION = 0.5  # the guess runs at this fraction of the velocity limit curve

_NLPS: dict[tuple, ca.Function] = {}  # one solver per (N, row counts), every path
_NLPS_LOCK = threading.Lock()


@dataclass(kw_only=True)
class SpatialInfo(SolverInfo):
    """The grid in s's diagnostics: its intervals, Ipopt's status and iterations over every
    back-off solve, and the NLP build time (0 where the NLP was built before)."""

    intervals: int
    grid: str = "s"
    ipopt_status: str = ""
    ipopt_iterations: int = 0
    build_seconds: float = 0.0


def default_intervals(dynamics: PathDynamics) -> int:
    """:data:`PER_SEGMENT` intervals per waypoint segment (at least :data:`MIN_INTERVALS`)
    for a path through waypoints, else :data:`DEFAULT_INTERVALS`."""
    knots = getattr(dynamics.path, "knots", None)
    if knots is None or len(knots) < 2:
        return DEFAULT_INTERVALS
    return max(MIN_INTERVALS, PER_SEGMENT * (len(knots) - 1))


def solve_spatial(
    dynamics: PathDynamics,
    limits: Limits,
    *,
    intervals: int | None = None,
    progress: Callable[[str], None] | None = None,
    tolerance: float = TOLERANCE,
    max_backoffs: int = MAX_BACKOFFS,
    max_time: float | None = None,
    start: State = REST_START,
    end: State = REST_END,
    ipopt_options: dict | None = None,
) -> Trajectory:
    """The time-optimal motion from rest to rest on a grid in s (module docstring), certified
    (:func:`~spctom_casadi.solvers.certify.certify_with_backoff`); ``intervals`` defaults to
    :func:`default_intervals`. PlanningError with Ipopt's status when it finds none."""
    if (start, end) != (REST_START, REST_END):
        raise ValueError(
            "this prototype plans from rest at s = 0 to rest at s = 1: plan between other "
            "states with solvers.solve('ipopt', ...)"
        )
    N = default_intervals(dynamics) if intervals is None else int(intervals)
    problem = _Problem(dynamics, limits, N)
    solver, build = problem.solver(ipopt_options or {})
    w0, iterations = problem.guess(), 0

    def plan(margin: float) -> Trajectory:
        nonlocal w0, iterations
        t0 = time.perf_counter()
        sol = solver(x0=w0, p=problem.parameters, **problem.bounds(margin))
        stats = solver.stats()
        iterations += int(stats["iter_count"])
        info = SpatialInfo(
            intervals=N,
            ipopt_status=stats["return_status"],
            ipopt_iterations=iterations,
            build_seconds=build,
            solve_seconds=time.perf_counter() - t0,
        )
        if not stats["success"]:
            status = Status.INFEASIBLE if "Infeasible" in stats["return_status"] else None
            raise PlanningError(
                status or Status.NOT_CONVERGED, f"Ipopt: {stats['return_status']}", info
            )
        w0 = np.asarray(sol["x"]).ravel()  # a back-off re-solve starts from here
        return problem.trajectory(w0, info)

    traj = certify_with_backoff(
        plan, max_backoffs=max_backoffs, tolerance=tolerance, progress=progress
    )
    if progress:
        progress(f"ipopt, grid in s, N={N}: T = {traj.motion_time:.5f} s")
    return check_motion_time(traj, max_time)


class _Problem:
    """One path's NLP data on the grid: the rows' coefficients at the nodes and midpoints as
    the parameters, the bounds, the guess, and the Trajectory of a solution."""

    def __init__(self, dynamics: PathDynamics, limits: Limits, N: int) -> None:
        self.dynamics, self.limits, self.N = dynamics, limits, N
        self.s = np.linspace(0.0, 1.0, N + 1)
        points = np.linspace(0.0, 1.0, 2 * N + 1)  # nodes and midpoints in s, in order
        co = dynamics.evaluate(points, rates=limits.has_rates)
        self.second, self.third = second_order(co, limits), third_order(co, limits)
        for rows in (self.second, self.third):
            if not np.all(np.isfinite(rows.lo) & np.isfinite(rows.hi)):
                raise ValueError("the grid in s needs finite bounds on every row")
        self.parameters = _parameters(self.second, self.third)

    @property
    def counts(self) -> tuple[int, int]:
        return self.second.lo.size, self.third.lo.size

    def solver(self, options: dict) -> tuple[ca.Function, float]:
        """The NLP of this shape (built once per process), and the seconds its build took."""
        key = (self.N, *self.counts, tuple(sorted(options.items())))
        with _NLPS_LOCK:
            if key in _NLPS:
                return _NLPS[key], 0.0
            t0 = time.perf_counter()
            _NLPS[key] = _build(self.N, *self.counts, options)
            return _NLPS[key], time.perf_counter() - t0

    def bounds(self, margin: float) -> dict:
        """Variable and row bounds: rest at both ends, sd >= 0, h >= MIN_STEP; every limit
        row, normalized to [-1, 1], shrunk to 1 - margin."""
        N, (r2, r3) = self.N, self.counts
        inf = np.inf
        lbx = np.r_[np.zeros(N + 1), np.full(N + 1, -inf), np.full(N, MIN_STEP), np.full(N, -inf)]
        ubx = np.full(lbx.size, inf)
        for i in (0, N, N + 1, 2 * N + 1):  # sd and sdd at both ends
            lbx[i] = ubx[i] = 0.0
        rows = (N + 1) * r2 + N * (r2 + 3 * r3)
        lbg = np.r_[np.zeros(3 * N), np.full(rows, -(1.0 - margin))]
        ubg = np.r_[np.zeros(3 * N), np.full(rows, 1.0 - margin)]
        return {"lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}

    def guess(self) -> np.ndarray:
        """GUESS_FRACTION of the velocity limit curve at the nodes, with the ends of a start
        from rest at a constant pseudo-jerk (sd ~ s^(2/3)); sdd and the steps consistent
        with it."""
        N, s = self.N, self.s
        try:
            cap = curves.vlc_rows(_slice(self.second, slice(0, None, 2)))
        except ValueError:  # rows not linear in sd^2 (viscous friction): no VLC
            cap = np.full(N + 1, np.nan)
        cap = np.where(np.isfinite(cap), cap, np.nanmin(cap) if np.any(np.isfinite(cap)) else 1.0)
        jerk = _rest_jerk(self.third)
        ends = (jerk / 2) ** (1 / 3) * (3 * np.minimum(s, 1 - s)) ** (2 / 3)
        sd = GUESS_FRACTION * np.minimum(cap, ends)
        sd[0] = sd[-1] = 0.0
        sdd = np.gradient(sd**2 / 2, s)
        sdd[0] = sdd[-1] = 0.0
        h = 2.0 / N / np.maximum(sd[:-1] + sd[1:], 1e-12)
        return np.r_[sd, sdd, h, np.diff(sdd) / h]

    def trajectory(self, w: np.ndarray, info: SpatialInfo) -> Trajectory:
        N = self.N
        sd, sdd, h, u = w[: N + 1], w[N + 1 : 2 * N + 2], w[2 * N + 2 : 3 * N + 2], w[3 * N + 2 :]
        t = np.r_[0.0, np.cumsum(h)]
        return Trajectory(
            self.dynamics, self.limits, t, self.s, sd, sdd[:-1], u, "ipopt", info=info
        )


def _slice(rows: Rows, index) -> Rows:
    return Rows(tuple(c[index] for c in rows.coeffs), rows.lo, rows.hi, rows.names)


def _rest_jerk(third: Rows) -> float:
    """The largest pseudo-jerk every third-order row allows at rest at both ends of the path
    (only a sddd there: b ... f multiply sd or sdd); 1 without such rows."""
    if third.lo.size == 0:
        return 1.0
    a = third.coeffs[0][[0, -1]]
    room = (third.hi - third.lo) / 2 / np.maximum(np.abs(a), 1e-12)
    return float(np.min(room))


def _normalized(rows: Rows) -> tuple[np.ndarray, np.ndarray]:
    """Per row: the scale and offset that map its value to [-1, 1] on its bounds."""
    return 2.0 / (rows.hi - rows.lo), -(rows.hi + rows.lo) / (rows.hi - rows.lo)


def _parameters(second: Rows, third: Rows) -> np.ndarray:
    """The NLP's parameters, interval by interval: each row coefficient at s_i, s_i + ds / 2
    and s_i+1 (the columns of the points 2i, 2i + 1, 2i + 2), normalized; then the last
    node's second-order coefficients."""
    k2, o2 = _normalized(second)
    k3, o3 = _normalized(third)
    c2 = np.stack([c * k2 for c in second.coeffs], axis=-1)  # (2N+1, r2, 4)
    c2[..., 2] += o2  # the offset joins the constant term R
    c3 = np.stack([c * k3 for c in third.coeffs], axis=-1)  # (2N+1, r3, 6); no constant term
    N = (c2.shape[0] - 1) // 2
    per = [
        np.concatenate([c2[2 * i : 2 * i + 3].ravel(), c3[2 * i : 2 * i + 3].ravel()])
        for i in range(N)
    ]
    return np.concatenate([np.concatenate(per), c2[-1].ravel(), o3])


def _second(c: ca.SX, sd, sdd) -> ca.SX:
    """Normalized second-order rows, coefficients c (4, r2): P sdd + Q sd^2 + R + S sd."""
    return (c[0, :] * sdd + c[1, :] * sd**2 + c[2, :] + c[3, :] * sd).T


def _third(c: ca.SX, offset: ca.SX, sd, sdd, u) -> ca.SX:
    """Normalized third-order rows, coefficients c (6, r3) and the offsets (r3)."""
    value = c[0, :] * u + c[1, :] * sd * sdd + c[2, :] * sd**3 + c[3, :] * sd
    return (value + c[4, :] * sdd + c[5, :] * sd**2).T + offset


def _interval(N: int, r2: int, r3: int) -> ca.Function:
    """One interval's defects and rows (module docstring) from (sd, sdd, h, u) at its start,
    (sd, sdd) at its end, its coefficients at s_i, s_i + ds / 2, s_i+1, the rate offsets."""
    ds = 1.0 / N
    xi, xn = ca.SX.sym("xi", 4), ca.SX.sym("xn", 2)
    c2, c3, o3 = ca.SX.sym("c2", 12 * r2), ca.SX.sym("c3", 18 * r3), ca.SX.sym("o3", r3)
    sd, sdd, h, u = (xi[k] for k in range(4))
    sd1, sdd1 = xn[0], xn[1]
    defects = ca.vertcat(
        (sd * h + sdd * h**2 / 2 + u * h**3 / 6) / ds - 1,
        sd + sdd * h + u * h**2 / 2 - sd1,
        sdd + u * h - sdd1,
    )
    tm = h / 2  # the mid-time state, and where it is in the interval (sigma in [0, 1])
    sdm, sddm = sd + sdd * tm + u * tm**2 / 2, sdd + u * tm
    sigma = (sd * tm + sdd * tm**2 / 2 + u * tm**3 / 6) / ds
    weights = (2 * (sigma - 0.5) * (sigma - 1), -4 * sigma * (sigma - 1), 2 * sigma * (sigma - 0.5))
    C2 = [ca.reshape(c2[4 * r2 * p : 4 * r2 * (p + 1)], 4, r2) for p in range(3)]
    C3 = [ca.reshape(c3[6 * r3 * p : 6 * r3 * (p + 1)], 6, r3) for p in range(3)]
    mid2 = sum(w * c for w, c in zip(weights, C2, strict=True))
    mid3 = sum(w * c for w, c in zip(weights, C3, strict=True))
    rows = ca.vertcat(
        _second(C2[0], sd, sdd),
        _second(mid2, sdm, sddm),
        _third(C3[0], o3, sd, sdd, u),
        _third(mid3, o3, sdm, sddm, u),
        _third(C3[2], o3, sd1, sdd1, u),
    )
    return ca.Function("interval", [xi, xn, c2, c3, o3], [defects, rows])


def _build(N: int, r2: int, r3: int, options: dict) -> ca.Function:
    """The NLP of N intervals with r2 second- and r3 third-order rows: variables (sd, sdd)
    at the nodes, then (h, u) per interval; parameters :func:`_parameters`' layout."""
    from spctom_casadi.solvers.transcription import IPOPT_OPTIONS

    SD, SDD = ca.MX.sym("sd", N + 1), ca.MX.sym("sdd", N + 1)
    H, U = ca.MX.sym("h", N), ca.MX.sym("u", N)
    K = 12 * r2 + 18 * r3
    p = ca.MX.sym("p", N * K + 4 * r2 + r3)
    per = ca.reshape(p[: N * K], K, N)
    last, o3 = p[N * K : N * K + 4 * r2], p[N * K + 4 * r2 :]
    xi = ca.horzcat(SD[:-1], SDD[:-1], H, U).T
    xn = ca.horzcat(SD[1:], SDD[1:]).T
    defects, rows = _interval(N, r2, r3).map(N)(xi, xn, per[: 12 * r2, :], per[12 * r2 :, :], o3)
    end = _second(ca.reshape(last, 4, r2), SD[-1], SDD[-1])
    g = ca.vertcat(ca.vec(defects), ca.vec(rows), end)
    nlp = {"x": ca.vertcat(SD, SDD, H, U), "p": p, "f": ca.sum1(H), "g": g}
    return ca.nlpsol("spatial", "ipopt", nlp, IPOPT_OPTIONS | options)


def main() -> None:
    import argparse
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_new_paths import random_walk

    import spctom_casadi as sc
    from spctom_casadi.model.joint_path import waypoint_path
    from spctom_casadi.retime import kinematic_limits, kinematic_robot

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--m", default="5,10,20,40", help="waypoint counts")
    ap.add_argument("--expand", action="store_true", help="the NLP expanded to SX")
    ap.add_argument("--time-grid", action="store_true", help="the package's retime beside")
    args = ap.parse_args()
    limits = {"velocity": 2.0, "acceleration": 5.0, "jerk": 50.0}
    kinematic = kinematic_limits(7, *limits.values())
    options = {"expand": True} if args.expand else {}
    print("| m | N | iterations | back-offs | T [s] | worst | wall [s] | time grid |")
    print("|---|---|---|---|---|---|---|---|")
    for m in (int(v) for v in args.m.split(",")):
        waypoints = random_walk(m, m)
        dyn = PathDynamics(kinematic_robot(7), waypoint_path("walk", waypoints))
        t0 = time.perf_counter()
        traj = solve_spatial(dyn, kinematic, ipopt_options=options)
        wall, info = time.perf_counter() - t0, traj.info
        other = ""
        if args.time_grid:
            t0 = time.perf_counter()
            ref = sc.retime(waypoints, **limits)
            it = ref.info.solver.ipopt_iterations
            other = f"T {ref.motion_time:.5f}, {it} it., {time.perf_counter() - t0:.2f} s"
        print(
            f"| {m} | {info.intervals} | {info.ipopt_iterations} | {info.backoffs} | "
            f"{traj.motion_time:.5f} | {traj.check_result.worst:.5f} | {wall:.2f} | {other} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
