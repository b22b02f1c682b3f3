"""PCTOM: torque-limited path-constrained time-optimal motion (thesis 2.1, after [45], [54]).

Method: reachability in x = sd^2 (as TOPP-RA) on a uniform grid of ``intervals`` intervals,
ds = 1 / intervals, with sdd = u_i constant on interval i, so x is exactly linear in s there:

    x_{i+1} = x_i + 2 ds u_i.

Each interval carries 4n linear rows in (x_i, u_i): the torque (2.42) at both of its ends,

    T_min <= A_i u + B_i x_i + Cg_i <= T_max                                   (start, s_i)
    T_min <= (A_{i+1} + 2 ds B_{i+1}) u + B_{i+1} x_i + Cg_{i+1} <= T_max       (end, s_{i+1})

(a row that bounds x alone, such as a joint velocity, once per node: :func:`_interval_rows`),
so both one-sided torques at every node obey the limits exactly; between the nodes the torque
A(s) u + B(s) x(s) + Cg(s) is smooth and bulges past the chord by O(ds^2) only. The dense check
of :meth:`Trajectory.certified` measures it (well inside its 0.1 % tolerance on the thesis's
grids; ``benchmarks/robustness_results.md`` records the worst ratios); on coarse grids
:func:`solve_pctom` backs off the limits by the measured excess and re-plans.
The price of the two-ended rows is a first-order (O(ds)) conservative error in the motion time.

1. Backward pass: the controllable sets K_i = [0, c_i], K_N = {0} (rest at s = 1). The upper
   end c_i = max{x : some u meets the rows, x + 2 ds u in [0, c_{i+1}]} is found exactly by
   Fourier-Motzkin elimination of u: c_i = min(X_i, min_k(alpha_ik c_{i+1} + beta_ik)), where
   X_i and the lines (alpha, beta) depend on the coefficients only and are computed for all i
   at once (:func:`_backward_lines`). K_i contains 0 once every node holds still (static
   feasibility, checked first), so its lower end is 0.
2. Forward pass: x_0 = 0 and, greedily, the largest u_i that meets the rows and keeps
   x_{i+1} in K_{i+1}. This is the time-optimal bang-bang profile [5]: it follows maximum
   acceleration until the controllable-set boundary (the deceleration curves and the VLC,
   including its tangent and discontinuity points) stops it, with no explicit search for
   switching points.

Boundary states (``start``, ``end``: s and sd, as toppra's ``sd_start`` and ``sd_end``): the
grid spans [start.s, end.s], K_N = {end.sd^2} (c_N = end.sd^2) and x_0 = start.sd^2. A start
above c_0 is too fast to reach the end state within the limits, a forward pass that ends
below end.sd^2 cannot reach its speed: both are INFEASIBLE, with the bound in the message.
The pass is still the time-optimal one: the greedy forward pass is the upper boundary of the
reachable sets, so it reaches end.sd^2 whenever any admissible motion does.

The result (a :class:`Trajectory`, sdd = u_i per step, sddd = 0, t from
dt_i = 2 ds / (sd_i + sd_{i+1}), the exact step time for constant sdd) carries its
diagnostics in ``info``, a :class:`PctomInfo`. The independent check against toppra's
TOPPRA with the same two-ended discretization, on the same coefficients, gives the same
motion times (benchmarks/bench_pctom.py prints the difference).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem import curves
from spctom_casadi.problem.constraints import Rows, linear_in_x, second_order
from spctom_casadi.problem.dynamics import Coefficients, PathDynamics
from spctom_casadi.problem.limits import Limits
from spctom_casadi.problem.states import REST_END, REST_START, State, check_states
from spctom_casadi.solvers.certify import (
    MAX_BACKOFFS,
    TOLERANCE,
    SolverInfo,
    certify_with_backoff,
    check_motion_time,
)
from spctom_casadi.trajectory import DENSE_PER_INTERVAL, Trajectory

METHOD = "pctom"


@dataclass(kw_only=True)
class PctomInfo(SolverInfo):
    """The PCTOM's diagnostics (module docstring): ``intervals``; ``vlc`` (the VLC (2.47) at
    the nodes); ``controllable_sd`` (sqrt(c_i)); ``switching_points`` (s, sd) of
    :func:`switching_points`; ``end_slopes_at_grid`` (:func:`end_slopes` of this grid);
    ``forward_gap`` (round-off diagnostic)."""

    intervals: int
    forward_gap: float = 0.0
    vlc: np.ndarray = field(default_factory=lambda: np.zeros(0))
    controllable_sd: np.ndarray = field(default_factory=lambda: np.zeros(0))
    switching_points: list[tuple[float, float]] = field(default_factory=list)
    end_slopes_at_grid: tuple[float, float] = (0.0, 0.0)


def _interval_rows(rows: Rows, ds: float):
    """Rows (P, Q, R) of shape (N, r') in (x_i, u_i) and their bounds (lo, hi): every
    second-order row (torque, joint velocity and acceleration) at the start and the end of
    each step.

    A row with P = 0 at every node (joint velocity, tool speed) bounds x alone: at the end of
    step i it is the same row at the start of step i + 1, on x_{i+1} <= c_{i+1}, which K_{i+1}
    already meets (and at the last node x_N = 0, the static check's case). Its end copy is
    left out: exact, and the pairs of :func:`curves.rows_z` are the cost (O(r'^2) a step).
    """
    A, B, C = linear_in_x(rows)
    ends = ~np.all(A == 0, axis=0)  # rows whose end copy is not a start row of the next step
    P = np.hstack([A[:-1], (A[1:] + 2 * ds * B[1:])[:, ends]])
    Q = np.hstack([B[:-1], B[1:, ends]])
    R = np.hstack([C[:-1], C[1:, ends]])
    return P, Q, R, np.r_[rows.lo, rows.lo[ends]], np.r_[rows.hi, rows.hi[ends]]


def _u_lines(P, Q, R, lo, hi):
    """u in [l0 - k x, h0 - k x] per row (rows with P ~ 0 do not bound u: l0 = -inf, h0 = inf)."""
    zero = np.abs(P) <= curves.P_TOL * np.max(np.abs(P), axis=1, keepdims=True)
    Ps = np.where(zero, 1.0, P)
    k = np.where(zero, 0.0, Q / Ps)
    l0 = np.where(zero, -np.inf, np.where(Ps > 0, lo - R, hi - R) / Ps)
    h0 = np.where(zero, np.inf, np.where(Ps > 0, hi - R, lo - R) / Ps)
    return k, l0, h0


def _bounding_u(k, l0, h0) -> np.ndarray:
    """The row columns that bound u somewhere on the grid (a joint velocity row at the step's
    start, P = 0, never does: it bounds x alone, through X_i): the only ones the sequential
    passes need."""
    return ~np.all(np.isneginf(l0) & np.isposinf(h0), axis=0)


def _backward_lines(P, Q, R, lo, hi, ds: float, lines):
    """X_i (no bound from K_{i+1} above) and the lines c_i <= alpha c_{i+1} + beta (N, r).

    X_i: the x-interval of the rows plus 0 <= x + 2 ds u (curves.rows_z with the step row
    appended, upper end +inf). The lines pair the step row's upper end, u <= (c - x) / (2 ds),
    with every lower bound on u (``lines``, :func:`_u_lines`): l0 - k x <= (c - x) / (2 ds).
    """
    N = P.shape[0]
    one = np.ones((N, 1))
    Pz, Qz, Rz = np.hstack([P, 2 * ds * one]), np.hstack([Q, one]), np.hstack([R, 0 * one])
    loz = np.hstack([np.broadcast_to(lo, P.shape), 0 * one])
    hiz = np.hstack([np.broadcast_to(hi, P.shape), np.inf * one])
    x_lo, X = curves.rows_z(Pz, Qz, Rz, loz, hiz)
    k, l0, _ = lines
    g = 1.0 / (2 * ds) - k
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.where(g > 0, 1.0 / (2 * ds * g), 0.0)
        beta = np.where((g > 0) & np.isfinite(l0), -l0 / g, np.inf)
    return x_lo, X, alpha, beta


def _backward(X, alpha, beta, x_end: float = 0.0) -> np.ndarray:
    """c_N = x_end and c_i = min(X_i, min_k(alpha_ik c_{i+1} + beta_ik)), clipped at 0.

    A plain Python loop over lists: the recursion is sequential and each step has only 2n
    lines, where numpy's per-call overhead would dominate.
    """
    N = X.size
    c = [0.0] * N + [float(x_end)]
    Xl, al, bl = X.tolist(), alpha.tolist(), beta.tolist()
    for i in range(N - 1, -1, -1):
        ci = c[i + 1]
        c[i] = max(0.0, min(Xl[i], min([a * ci + b for a, b in zip(al[i], bl[i], strict=True)])))
    return np.array(c)


def _forward(k, l0, h0, c, ds: float, x_start: float = 0.0):
    """x_0 = x_start, u_i = the largest admissible u keeping x_{i+1} <= c_{i+1}; returns
    (x, u, gap).

    gap: the worst excess of the lower bound on u over the chosen u (> 0 only by round-off,
    as x_i lies in K_i), computed for all steps at once after the sequential pass, which
    needs the upper bounds only. Lists for speed, as in :func:`_backward`.
    """
    N = k.shape[0]
    x = [float(x_start)] + [0.0] * N
    kl, hl, cl = k.tolist(), h0.tolist(), c.tolist()
    w = 2 * ds
    for i in range(N):
        xi = x[i]
        up = min(
            min([h - kk * xi for h, kk in zip(hl[i], kl[i], strict=True)]), (cl[i + 1] - xi) / w
        )
        x[i + 1] = min(max(xi + w * up, 0.0), cl[i + 1])
    x = np.array(x)
    xs = x[:-1, None]
    up = np.minimum(np.min(h0 - k * xs, axis=1), (c[1:] - x[:-1]) / w)
    down = np.maximum(np.max(l0 - k * xs, axis=1), -x[:-1] / w)
    gap = float(max(0.0, np.max(down - up)))
    return x, np.diff(x) / w, gap  # u from x keeps x exactly linear in s on each step


def _check_static(s: np.ndarray, rows: Rows) -> None:
    """Raise INFEASIBLE where a row is broken at rest (gravity alone breaks a torque limit)."""
    R = rows.coeffs[2]
    bad = (rows.lo > R) | (rows.hi < R)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise PlanningError(
            Status.INFEASIBLE,
            f"{METHOD}: gravity alone breaks the {rows.names[j]} limit of joint "
            f"{j % rows.names.count('torque') + 1} at s = "
            f"{s[i]:.4f} (G = {R[i, j]:.4g} N m, limits [{rows.lo[j]:g}, {rows.hi[j]:g}])",
            {"s": float(s[i]), "row": int(j + 1)},
        )


def _check_vlc(s: np.ndarray, vlc: np.ndarray, sd: np.ndarray | None = None) -> None:
    """Raise INFEASIBLE where the VLC (or the planned sd) reaches zero inside the path."""
    for what, v in (("the velocity limit curve", vlc), ("the reachable pseudo-velocity", sd)):
        if v is None:
            continue
        dead = np.flatnonzero(~(v[1:-1] > 0)) + 1
        if dead.size:
            i = int(dead[0])
            raise PlanningError(
                Status.INFEASIBLE,
                f"{METHOD}: {what} reaches zero inside the "
                f"path at s = {s[i]:.4f}: the robot cannot pass",
                {"s": s[i]},
            )


def solve_pctom(
    dynamics: PathDynamics,
    limits: Limits,
    *,
    intervals: int = 1000,
    progress: Callable[[str], None] | None = None,
    tolerance: float = TOLERANCE,
    max_backoffs: int = MAX_BACKOFFS,
    max_time: float | None = None,
    start: State = REST_START,
    end: State = REST_END,
) -> Trajectory:
    """Time-optimal motion under the torque limits only (jerk limits ignored), from rest at
    s = 0 to rest at s = 1, or from ``start`` to ``end`` (their s and sd: the bang-bang sdd
    jumps at the nodes, so a state's sdd is not followed; as toppra's ``sd_start``,
    ``sd_end``). The grid then spans [start.s, end.s].

    ``intervals`` of a uniform s grid. If the dense check finds a ratio above 1 + ``tolerance``
    between the nodes (coarse grids: r - 1 is O(ds^2)), the plan is redone with the ranges
    shrunk (:func:`~spctom_casadi.solvers.certify.certify_with_backoff`), at most
    ``max_backoffs`` times; ``info.margin`` is the margin used. ``max_time``: a bound on the
    motion time (PlanningError INFEASIBLE above it). Returns a certified :class:`Trajectory`
    (method "pctom"); raises PlanningError (Status.INFEASIBLE) when gravity alone breaks a
    limit or the VLC vanishes inside the path, or no motion within the limits joins the two
    states (a start too fast to stop in time, an end speed out of reach),
    (Status.LIMITS_VIOLATED) when the back-offs do not suffice.
    """
    t0 = time.perf_counter()
    limits = limits.without_rates()
    limits.check_robot(dynamics.n)
    if int(intervals) != intervals or intervals < 2:
        raise ValueError(f"intervals must be an integer of at least 2, got {intervals}")
    check_states(start, end)
    if end.free_s:
        raise ValueError("the PCTOM plans to a given end s: plan a stop with method 'ipopt'")
    co = dynamics.evaluate(np.linspace(start.s, end.s, int(intervals) + 1), rates=False)

    def plan(margin: float) -> Trajectory:
        traj = plan_pctom(dynamics, co, limits, margin, start, end)
        traj.info.solve_seconds = time.perf_counter() - t0
        return traj

    traj = certify_with_backoff(
        plan, max_backoffs=max_backoffs, tolerance=tolerance, progress=progress
    )
    return check_motion_time(traj, max_time)


def plan_pctom(
    dynamics: PathDynamics,
    co: Coefficients,
    limits: Limits,
    margin: float = 0.0,
    start: State = REST_START,
    end: State = REST_END,
) -> Trajectory:
    """One backward/forward pass on the grid co.s (uniform, from start.s to end.s) with every
    range shrunk about its midpoint to ``1 - margin`` of itself, from x = start.sd^2 to
    x = end.sd^2; not certified (:func:`solve_pctom` certifies it)."""
    s, n_grid = co.s, co.s.size - 1
    ds = (s[-1] - s[0]) / n_grid
    rows = second_order(co, limits)
    mid, half = (rows.hi + rows.lo) / 2, (1 - margin) * (rows.hi - rows.lo) / 2
    rows.lo, rows.hi = mid - half, mid + half
    _check_static(s, rows)
    vlc = curves.vlc_rows(rows)
    _check_vlc(s, vlc)
    P, Q, R, lo2, hi2 = _interval_rows(rows, ds)  # both step ends
    lines = _u_lines(P, Q, R, lo2, hi2)
    _, X, alpha, beta = _backward_lines(P, Q, R, lo2, hi2, ds, lines)
    bounding = _bounding_u(*lines)
    lines = tuple(v[:, bounding] for v in lines)
    c = _backward(X, alpha[:, bounding], beta[:, bounding], end.sd**2)
    _check_start(start, c[0])
    x, u, gap = _forward(*lines, c, ds, start.sd**2)
    _check_end(end, x[-1])
    sd = np.sqrt(x)
    _check_vlc(s, vlc, sd)
    t = np.concatenate([[0.0], np.cumsum(2 * ds / (sd[:-1] + sd[1:]))])
    info = PctomInfo(
        intervals=n_grid,
        margin=margin,
        forward_gap=gap,
        vlc=vlc,
        controllable_sd=np.sqrt(c),
        switching_points=switching_points(s, sd, _labels(*lines, x, u)),
        end_slopes_at_grid=_secants(u[0], u[-1], ds),
    )
    return PctomTrajectory(
        dynamics, limits, t, s, sd, u, np.zeros(n_grid), METHOD, info=info, sdd_jumps="nodes",
        start=start, end=end,
    )  # fmt: skip


# x = sd^2 of a boundary state against the pass's own: equal up to the round-off of the
# recursions (the clipping at c keeps the forward pass's x at c_N exactly when it reaches it)
STATE_RTOL = 1e-9


def _check_start(start: State, c0: float) -> None:
    """INFEASIBLE when the start moves faster than any motion that can still reach the end
    state within the limits (the controllable set's upper end c_0)."""
    if start.sd**2 > c0 * (1 + STATE_RTOL) + 1e-300:
        raise PlanningError(
            Status.INFEASIBLE,
            f"{METHOD}: the start state {start} is too fast: no motion within the limits "
            f"from it reaches the end state (sd at s = {start.s:.6g} must be at most "
            f"{np.sqrt(c0):.6g}, the fastest from which the end is still reached)",
            {"sd_max": float(np.sqrt(c0))},
        )


def _check_end(end: State, x_end: float) -> None:
    """INFEASIBLE when the fastest motion arrives slower than the end state's sd."""
    if abs(x_end - end.sd**2) > STATE_RTOL * max(end.sd**2, 1e-300):
        raise PlanningError(
            Status.INFEASIBLE,
            f"{METHOD}: the end state {end} is out of reach: the fastest motion within the "
            f"limits arrives at sd = {np.sqrt(x_end):.6g}",
            {"sd_reached": float(np.sqrt(x_end))},
        )


STOP_RTOL = 1e-4  # the stopping distance's bisection: relative to the distance itself
# The bisection's grid: each of its ~20 passes is a PCTOM over the candidate stop, a quarter
# of the cost on 100 intervals (the UR5 weld line's stops: 290 -> ~90 ms); the stop is then
# planned on ``intervals``, its end moved on where that finer grid needs a little more room
BISECTION_INTERVALS = 100
ROOM_STEPS = 20  # such moves, each STOP_RTOL x 10 of the distance, before s_max is taken


def pctom_stop(
    dynamics: PathDynamics,
    limits: Limits,
    start: State,
    s_max: float = 1.0,
    *,
    intervals: int = 400,
    **options,
) -> Trajectory:
    """The fastest stop from ``start`` under the torque (velocity, acceleration) limits: the
    PCTOM from ``start`` to rest at the nearest s_stop <= ``s_max`` where rest can be reached,
    found by bisection on s_stop (the time-optimal stop is the deepest deceleration, so it
    ends at the nearest such s) on :data:`BISECTION_INTERVALS`, then planned on
    ``intervals`` (s_stop moved on by up to 2 % of the distance where that grid needs it).
    Certified as :func:`solve_pctom`; INFEASIBLE when no stop fits before ``s_max`` (the
    message gives the start's speed limit there)."""
    check_states(start, State(s_max))
    if start.sd == 0.0:
        raise ValueError(f"the start state {start} is at rest already: nothing to stop")

    def stops(s_stop: float, n: int = intervals) -> bool:
        co = dynamics.evaluate(np.linspace(start.s, s_stop, n + 1), rates=False)
        try:
            plan_pctom(dynamics, co, limits.without_rates(), 0.0, start, State(s_stop))
        except PlanningError as err:
            if err.status != Status.INFEASIBLE:
                raise
            return False
        return True

    if not stops(s_max):
        return solve_pctom(  # raises INFEASIBLE with the start's bound, as any PCTOM does
            dynamics, limits, intervals=intervals, start=start, end=State(s_max), **options
        )
    lo, hi, coarse = start.s, s_max, min(intervals, BISECTION_INTERVALS)
    while hi - lo > STOP_RTOL * (hi - start.s):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if stops(mid, coarse) else (mid, hi)
    step = 10 * STOP_RTOL * (hi - start.s)
    for _ in range(ROOM_STEPS):
        if hi >= s_max or stops(hi):
            break
        hi = min(s_max, hi + step)
    else:
        hi = s_max
    end = State(hi)
    return solve_pctom(dynamics, limits, intervals=intervals, start=start, end=end, **options)


class PctomTrajectory(Trajectory):
    """A PCTOM plan, whose dense resampling is uniform in s rather than in t.

    On step i the pseudo-acceleration is constant, sdd = u_i, so x = sd^2 is exactly linear in
    s there: at any s of the step, sd = sqrt(x_i + 2 u_i (s - s_i)) and the elapsed time is
    tau = 2 (s - s_i) / (sd_i + sd). The certificate's points (``per_interval`` - 1 interior
    points of every step and both one-sided values at the nodes, as
    :meth:`Trajectory.dense`) are then the same s values for any limits and any plan on this
    grid: :meth:`PathDynamics.evaluate` remembers their exact coefficients, so re-planning
    the same path (other limits, a back-off) evaluates no coefficient again.
    """

    def dense(self, per_interval: int = DENSE_PER_INTERVAL, rates: bool = True):
        N = self.t.size - 1
        frac = np.linspace(0.0, 1.0, per_interval + 1)
        i = np.repeat(np.arange(N), frac.size)
        ds = np.tile(frac, N) * np.diff(self.s)[i]
        s = np.minimum(self.s[i] + ds, 1.0)
        sd = np.sqrt(np.maximum(self.sd[i] ** 2 + 2 * self.sdd[i] * ds, 0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            tau = np.where(ds > 0, 2 * ds / (self.sd[i] + sd), 0.0)
        return self._samples(self.t[i] + tau, s, sd, self.sdd[i], np.zeros_like(s), rates)


def _labels(k, l0, h0, x, u, rtol: float = 1e-6) -> np.ndarray:
    """Per interval: +1 sdd on its upper bound, -1 on its lower, 0 neither (a transition step),
    2 both (the admissible range collapsed: the trajectory is on the discrete VLC)."""
    up = np.min(h0 - k * x[:-1, None], axis=1)
    down = np.max(l0 - k * x[:-1, None], axis=1)
    tol = rtol * (1.0 + np.abs(u))
    at_up, at_down = np.abs(u - up) <= tol, np.abs(u - down) <= tol
    return np.where(at_up & at_down, 2, np.where(at_up, 1, np.where(at_down, -1, 0)))


def switching_points(s: np.ndarray, sd: np.ndarray, labels: np.ndarray) -> list[tuple]:
    """The (s, sd) nodes where the PCTOM switches or touches the VLC (Table 4.3's points).

    Definition: intervals are labelled by :func:`_labels`. A switching point is the first node
    of each change between a stretch on the upper bound of sdd (+1) and one on the lower
    bound (-1), transition (0) and collapsed (2) steps in between skipped; a VLC touch is the
    first node of each stretch of collapsed steps (2). A touch and a switch at the same node
    count once.
    """
    nodes, last = [], 0
    for i, lab in enumerate(labels):
        if lab == 2 and (i == 0 or labels[i - 1] != 2):
            nodes.append(i)
        if lab in (1, -1):
            if last == -lab:
                j = i
                while j > 0 and labels[j - 1] in (0, 2):
                    j -= 1  # the switch starts where the old bound stopped holding
                nodes.append(j)
            last = lab
    return [(float(s[i]), float(sd[i])) for i in sorted(set(nodes))]


def end_slopes(traj: Trajectory, ds: float) -> tuple[float, float]:
    """The thesis's normalizing end slopes: the first-step secants (docs/method.md#end-slopes).

    ``sqrt(2 |sdd_0| / ds)`` at s = 0 and ``-sqrt(2 |sdd_1| / ds)`` at s = 1, where sdd_0 and
    sdd_1 are the PCTOM's pseudo-accelerations at rest at the two ends: the largest and the
    smallest sdd the torque limits allow at sd = 0 (2.45-2.46), from the exact coefficients at
    the ends of the path. So the result depends on ds only, not on the trajectory's own grid
    (a rest-to-rest PCTOM leaves and reaches rest on its torque bound at the ends). The thesis
    used ds = 0.004 (elbow) and ds = 0.01 (SCORBOT).
    """
    co = traj.dynamics.evaluate([traj.s[0], traj.s[-1]])
    lo, hi = curves.sdd_bounds(co, 0.0, traj.limits.without_rates())
    return _secants(hi[0], lo[1], ds)


def _secants(sdd_start: float, sdd_end: float, ds: float) -> tuple[float, float]:
    return float(np.sqrt(2 * abs(sdd_start) / ds)), -float(np.sqrt(2 * abs(sdd_end) / ds))
