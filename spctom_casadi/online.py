"""On-line use along the path: re-plan a motion being executed, stop on the path, join the
pieces into one certified motion, and chain motions along two paths that meet.

A plan being executed is cut at the join time t_j = t + ``latency`` (the state the robot will
be in when the new plan takes over: :meth:`Trajectory.before` and :meth:`Trajectory.after`
cut exactly, on the interval's own polynomial). The new plan starts from that
:class:`~spctom_casadi.problem.states.State` (s, sd, sdd), so q, qd and qdd are continuous
across the join (2.23-2.24) and the torque (2.42) with them; the pseudo-jerk, and with it the
torque rate, may jump there, within its limits on both sides.

Decisions:

- The spliced motion is a :class:`SplicedTrajectory`: one Trajectory whose nodes are the old
  plan's up to t_j and the new plan's after; its certificate is each part's dense check
  against the part's own limits (a re-plan may change them: a payload picked up, a speed
  override) plus the motion check of the whole, which asks s, sd and sdd to join at every
  node, the join included.
- An Ipopt re-plan joins by default at the first node of the plan (its last part) at or
  after t + latency, at most one step later (the elbow's 200 intervals: 12 ms), and plans
  on the plan's own remaining intervals, starting from its solution and multipliers there
  (:meth:`~spctom_casadi.solvers.transcription.Transcription.warm_from`): with the same
  limits Ipopt confirms the rest of the plan (the principle of optimality on the same grid;
  1-3 iterations on the UR5 weld line, 2-19 on the elbow, whose pseudo-jerk, free to jump
  at the join, moves the optimum by ~5e-7), with others it starts next to the answer. A
  stop starts cold on that grid (the warm start measured slower), or first on a grid of
  its own (:data:`STOP_INTERVALS`) where the state rides no rate limit and that grid's step
  is no coarser than the plan's (the UR5 weld line's stops: 96-181 ms instead of
  295-2437 ms, the same stops within 0.2 %). Where fewer than
  :data:`MIN_INTERVALS` intervals are left, the join is that node and the grid
  :data:`LATE_DENSITY` times the plan's intervals left (at least :data:`LATE_MIN`), cold,
  then the plan's N over what is left where that fails (the UR5's and the elbow's
  re-plans at 0.9-0.96 T: 12-79 ms on the denser grid, T within 0.3 % of the N-interval
  grid's, which took 268-4449 ms, 20-148 iterations); with ``intervals`` given, the join
  is t + latency itself (from a state inside an interval, the plan's own step measured up
  to 20 % slower on the elbow: 2.917 against 2.452 s from t = 0.5 s, N = 100; N over the
  rest: 2.4504 s), and such a state can be refused (:func:`_on_the_grid`).
- A time-optimal plan rides its limits, so from its state a tighter limit is often out of
  reach (the elbow's plan with torque-rate limits cut by 10 %: infeasible at every t
  tried): refused with the state, the limits and the solver's status.
- The old plan's rest (from t_j) is the new plan's initial guess for Ipopt. A stop from it
  that ends short of s_max but saves less than :data:`LATE_STOP` of the plan's remaining
  time, or none found, is planned again from the PCTOM's fastest stop between the states
  (the solver's own start; at most :data:`TRY_ITERATIONS` iterations), and the faster
  kept: from the rest Ipopt can stay near the plan's own braking for the end of the path
  (the elbow's default plan at 0.3 T: 1.682 s, ending at s = 0.94, against 1.039 s from the
  PCTOM's stop), while the PCTOM's start is no better where the first stop brakes at once
  (the elbow's N = 100 plan at 0.6 T: 1.122 s against 0.591 s) or runs to the end of the
  path (0.7 T: 0.742 s against 0.710 s), and takes 2-6x the iterations on the UR5 weld
  line's 50 ms stops.
- Lowered speed limits (an override): tried directly; where that fails (or the state itself
  is too fast for them), a slow-down within the limits in force first, then the plan
  within the new ones; where no slow-down is found either, the fastest stop on the path
  within the limits in force, then the plan from rest within the new ones. A stop is
  always a motion there (the old plan's rest is one, to rest at s = 1), and from rest every
  plan exists that exists at all, so an override is then planned, certified, instead of
  refused: on the elbow's parabola riding its torque-rate and tool-speed limits, Ipopt
  found no direct plan and no slow-down from most states even for a 1 % lower tool speed
  (``benchmarks/override_sweep.py``).
- A start state that breaks the new limits, or that no motion within them can bring to the
  end state, is refused by the solver with its status (INFEASIBLE for the PCTOM's bound,
  Ipopt's infeasibility otherwise): never planned over a limit.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from spctom_casadi import solvers
from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem import curves
from spctom_casadi.problem.constraints import Rows, second_order
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import Limits, limit_ratio
from spctom_casadi.problem.states import State, stop_at
from spctom_casadi.trajectory import TOLERANCE, Check, Trajectory, limited_values

MIN_INTERVALS = 20
LATE_DENSITY = 2  # the grid of a re-plan within the last MIN_INTERVALS: twice the plan's
LATE_MIN = 8  # intervals left, at least this many
SLOW_DOWN_MARGIN = 0.1  # the slow-down ends 10 % below the new velocity room, so that the
# next plan has room to follow a path whose speed room shrinks ahead
SLOW_DOWN_ROUNDS = 3  # re-aims of its end speed at the s where it ends
SLOW_DOWN_INTERVALS = 40  # a slow-down is short (the UR5's 0.5 -> 0.2 m/s: 42 ms): a grid
# of the plan's size made its steps 0.2 ms and Ipopt's solve 5 s
# Ipopt's iterations for a try with a route to fall back on (the direct re-plan and the
# slow-down of a lowered speed limit): the elbow's tries that succeed take 20-60, those
# that fail ran up to 1000+ (12.7 s) before Ipopt called them infeasible
TRY_ITERATIONS = 150
# A stop from the plan's rest that ends short of s_max (by more than END_OF_PATH in s) but
# saves less than LATE_STOP of the plan's remaining time is tried again from the PCTOM's
# fastest stop, the faster kept: from the rest, Ipopt can stay near the plan's own braking
# for the end of the path (the elbow's default plan at 0.3 / 0.5 / 0.6 T: 1.682 / 1.170 /
# 0.954 s, ending at s = 0.94 / 0.970 / 0.972, 0.4-4 % below its rest; from the PCTOM's stop
# 1.039 / 0.609 / 0.617 s). The stops that brake at once (the UR5 weld line: 50 ms of
# 0.1-0.9 s) and those that run to the end of the path (the elbow's from 0.7 T on, s_end
# 1 - 1e-6; the PCTOM's start 0.742 s against 0.710 s at 0.7 T) pay for no second solve.
LATE_STOP = 0.1
END_OF_PATH = 1e-3
# A stop from a state off every rate limit is tried first on a grid of its own, this many
# intervals: a stop is short (the UR5 weld line's 50 ms are 10 of its plan's steps, which
# the plan's remaining 16-176 intervals cut into 0.3-3 ms steps), and kept where its step is
# no coarser than the plan's. From a state that rides a rate limit (within RATE_ARC of it)
# the stop stays on the plan's grid: there the rate row pins the pseudo-jerk to the state,
# an arc another grid's linear pieces cannot follow (the elbow's joins ride one at every
# instant tried, 0.994-1.0, and its stops' tries on 20 intervals failed at 9 of 10, in
# 76-128 ms each; the UR5's ride the tool speed, rates 0.0005-0.034 of their limits)
STOP_INTERVALS = 20
STOP_TRY_ITERATIONS = 60  # the UR5 weld line's stops there take 20-42
RATE_ARC = 0.9


def replan(
    plan: Trajectory,
    t: float,
    limits: Limits | None = None,
    *,
    latency: float = 0.0,
    end: State | None = None,
    method: str = "ipopt",
    **options,
) -> SplicedTrajectory:
    """``plan`` up to t + ``latency``, then a new plan from its state there to ``end``
    (default: the plan's own end) within ``limits`` (default: the plan's), certified as one
    motion. ``options`` go to :func:`spctom_casadi.solvers.solve`."""
    t_join = _join_time(plan, t, latency)
    limits = plan.limits if limits is None else limits
    goal = end or plan.end
    fine = max(MIN_INTERVALS, _parts(plan)[-1].t.size - 1)  # the plan's N over the rest
    own_grid = method == "ipopt" and "intervals" not in options
    grid = _on_the_grid(plan, t_join, goal) if own_grid else None
    warm = None
    if grid is not None:
        t_join, options["intervals"], warm = grid
    options.setdefault("intervals", fine)
    head, rest = plan.before(t_join), plan.after(t_join)
    old = _parts(plan)[-1].limits
    step = float(np.max(np.diff(_parts(plan)[-1].t)))  # the plan's (uniform for Ipopt)
    given = method == "ipopt" and not own_grid and not goal.free_s
    hint = _coarse_grid(rest, options["intervals"], step) if given else ""

    def solve_from(head: Trajectory, options: dict, **guess) -> SplicedTrajectory:
        try:
            new = solvers.solve(
                method, plan.dynamics, limits, start=head.end, end=goal, **guess, **options
            )
        except PlanningError as err:
            raise PlanningError(
                err.status,
                f"no plan from the state at t = {head.t[-1]:.6g} s {head.end} to {goal} "
                f"within limits {limits.name!r}: {err}{hint}",
                err.info,
            ) from err
        return splice(head, new)

    slows = method == "ipopt" and _lowers_speed(limits, old)
    too_fast = head.end.sd > velocity_room(plan.dynamics, limits, head.end.s)
    # else no plan can start there within the new limits
    tries = [] if slows and too_fast else _straight_on(method, rest, warm, options, fine, goal)
    own_stop = own_grid and goal.free_s and options["intervals"] > STOP_INTERVALS
    if tries and own_stop and not _on_a_rate_arc(plan, t_join, limits):
        tries.insert(0, _own_stop_grid(rest, options))

    def again(spliced: SplicedTrajectory) -> bool:
        stop = spliced.parts[-1]
        coarse = stop.motion_time / (stop.t.size - 1) > step
        return goal.free_s and (coarse or _brakes_late(stop, rest, goal.s))

    planned = _planned(
        tries,
        lambda guess, opts: solve_from(head, _tries(opts) if slows else opts, **guess),
        again=again,
        raise_last=not slows,
    )
    if planned is not None:
        return planned
    transition = _transition(plan.dynamics, head, rest, old, limits, goal, options)
    guess = _slowed_rest(plan, transition.s[-1], old, limits)
    return solve_from(splice(head, transition), options, **guess)


def stop(plan: Trajectory, t: float, *, latency: float = 0.0, s_max: float = 1.0, **options):
    """The fastest stop on the path from ``plan``'s state at t + ``latency`` (at rest by
    ``s_max``, within the plan's limits unless ``limits`` is given), spliced to the plan."""
    return replan(plan, t, latency=latency, end=stop_at(s_max), **options)


def splice(head: Trajectory, tail: Trajectory) -> SplicedTrajectory:
    """One motion: ``head``, then ``tail`` moved in time to start where ``head`` ends.
    Certified (:meth:`Trajectory.certified` raises PlanningError when a part breaks its
    limits or the two do not join in s, sd and sdd)."""
    if tail.dynamics is not head.dynamics:
        raise ValueError("splice joins two motions along one path (the same PathDynamics)")
    return SplicedTrajectory.of([*_parts(head), _moved(tail, head.t[-1])]).certified()


def _parts(traj: Trajectory) -> list[Trajectory]:
    return list(traj.parts) if isinstance(traj, SplicedTrajectory) else [traj]


def _moved(traj: Trajectory, t0: float) -> Trajectory:
    """The same motion starting at time t0 (unchecked: its check is redone where it goes),
    with its solver's warm start (times are not in it)."""
    moved = replace(traj, t=traj.t - traj.t[0] + t0, check_result=None)
    if getattr(traj, "warm_start", None) is not None:
        moved.warm_start = traj.warm_start
    return moved


class SplicedTrajectory(Trajectory):
    """Motions along one path joined end to start (:func:`splice`); ``parts`` keep their own
    limits and methods, the nodes are theirs in turn."""

    parts: tuple[Trajectory, ...] = ()

    @classmethod
    def of(cls, parts: list[Trajectory]) -> SplicedTrajectory:
        first, last = parts[0], parts[-1]
        snaps = [p.snap for p in parts] if any(p.sdddd is not None for p in parts) else None
        traj = cls(
            last.dynamics,
            last.limits,
            np.concatenate([parts[0].t[:1], *(p.t[1:] for p in parts)]),
            np.concatenate([parts[0].s[:1], *(p.s[1:] for p in parts)]),
            np.concatenate([parts[0].sd[:1], *(p.sd[1:] for p in parts)]),
            np.concatenate([p.sdd for p in parts]),
            np.concatenate([p.sddd for p in parts]),
            "+".join(dict.fromkeys(p.method for p in parts)),
            last.status,
            last.info,
            sdd_jumps="none" if all(p.sdd_jumps == "none" for p in parts) else "nodes",
            sdddd=None if snaps is None else np.concatenate(snaps),
            jerk_jumps=True,  # the pseudo-jerk may jump at a join (the torque rate, bounded)
            start=first.start,
            end=last.end,
        )
        traj.parts = tuple(parts)
        traj.joins = np.array([p.t[0] for p in parts[1:]])
        return traj

    def before(self, t: float) -> Trajectory:
        """Up to t, each part keeping its own limits."""
        whole = [p for p in self.parts if p.t[-1] <= t]
        inside = [p.before(t) for p in self.parts if p.t[0] < t < p.t[-1]]
        return _joined(whole + inside)

    def after(self, t: float) -> Trajectory:
        """From t on, each part keeping its own limits."""
        inside = [p.after(t) for p in self.parts if p.t[0] <= t < p.t[-1]]
        return _joined(inside[:1] + [p for p in self.parts if p.t[0] > t])

    def check(self, per_interval: int | None = None, tolerance: float = TOLERANCE) -> Check:
        """Each part's dense check against its own limits, and the motion check of the
        whole (the joins): the worst ratio of each kind over the parts."""
        extra = {} if per_interval is None else {"per_interval": per_interval}
        checks = [p.check(tolerance=tolerance, **extra) for p in self.parts]
        ratios, t_worst = {}, {}
        for c in checks:
            for kind, r in c.ratios.items():
                if not r <= ratios.get(kind, -np.inf):
                    ratios[kind], t_worst[kind] = r, c.t_worst[kind]
        defects = self.motion_defects(tolerance) + [d for c in checks for d in c.defects]
        samples = sum(c.samples for c in checks)
        self.check_result = Check(ratios, t_worst, samples, tolerance, defects)
        return self.check_result


def _joined(parts: list[Trajectory]) -> Trajectory:
    return parts[0] if len(parts) == 1 else SplicedTrajectory.of(parts)


def _join_time(plan: Trajectory, t: float, latency: float) -> float:
    if not (np.isfinite(latency) and latency >= 0):
        raise ValueError(f"latency must be >= 0 s, got {latency!r}")
    t_join = float(t) + latency
    if not plan.t[0] < t_join < plan.t[-1]:
        raise ValueError(
            f"t + latency = {t_join:g} s is not inside the plan ({plan.t[0]:g} to "
            f"{plan.t[-1]:g} s): nothing left to re-plan"
        )
    return t_join


# The two paths' tangents and accelerations at the join agree to this, relative to their
# size: a path file's waypoints or a Cartesian path through the IK carry ~1e-12 of round-off
JOIN_RTOL = 1e-7


def join_state(first: Trajectory, second: PathDynamics) -> State:
    """The start state on path ``second`` that continues ``first``'s end motion: qd and qdd
    equal on both sides (q1' sd1 = q2' sd2, q1' sdd1 + q1'' sd1^2 = q2' sdd2 + q2'' sd2^2,
    2.23-2.24), solved for sd2, sdd2 by least squares. ValueError when the paths do not meet
    in position, or their tangents (at a moving join) or accelerations do not allow it: then
    join them at rest, or make them meet with the same direction and curvature."""
    end = first.dynamics.evaluate([first.s[-1]])
    start = second.evaluate([0.0])
    q1, d1, dd1 = end.q[0], end.dq[0], end.ddq[0]
    q2, d2, dd2 = start.q[0], start.dq[0], start.ddq[0]
    scale = max(1.0, float(np.abs(q1).max()))
    if np.abs(q1 - q2).max() > JOIN_RTOL * scale:
        raise ValueError(
            f"the paths do not meet: q at the end of {first.dynamics.path.name!r} is "
            f"{np.round(q1, 6).tolist()}, at the start of {second.path.name!r} "
            f"{np.round(q2, 6).tolist()}"
        )
    qd = d1 * first.sd[-1]
    qdd = d1 * first.end.sdd + dd1 * first.sd[-1] ** 2
    sd2 = float(d2 @ qd / (d2 @ d2))
    sdd2 = float(d2 @ (qdd - dd2 * sd2**2) / (d2 @ d2))
    for what, want, got in (
        ("joint velocity (the tangents' directions differ)", qd, d2 * sd2),
        ("joint acceleration (the paths' curvatures differ)", qdd, d2 * sdd2 + dd2 * sd2**2),
    ):
        if np.abs(want - got).max() > JOIN_RTOL * max(1e-12, float(np.abs(want).max())):
            raise ValueError(
                f"the paths cannot join in motion: the {what} at the join cannot be "
                f"continued on {second.path.name!r}; join them at rest"
            )
    return State(0.0, max(sd2, 0.0), sdd2)


def chain(
    first: Trajectory,
    second: PathDynamics,
    limits: Limits | None = None,
    *,
    end: State | None = None,
    method: str = "ipopt",
    **options,
) -> Chain:
    """``first``, then a plan along ``second`` from the state that continues it
    (:func:`join_state`) to ``end`` (rest at its s = 1 by default), within ``limits``
    (default: ``first``'s); certified as one motion across the join."""
    limits = first.limits if limits is None else limits
    start = join_state(first, second)
    kw = {"end": end} if end is not None else {}
    nxt = solvers.solve(method, second, limits, start=start, **kw, **options)
    return Chain((first, _moved(nxt, first.t[-1]))).certified()


class Chain:
    """Motions along different paths, each starting where the last ends (:func:`chain`)."""

    def __init__(self, parts: tuple[Trajectory, ...]) -> None:
        self.parts = tuple(parts)

    @property
    def motion_time(self) -> float:
        return float(self.parts[-1].t[-1] - self.parts[0].t[0])

    def join_gaps(self) -> list[float]:
        """Per join, the largest jump of q, qd or qdd, relative to the largest of them."""
        gaps = []
        for a, b in zip(self.parts, self.parts[1:], strict=False):
            left, right = a.sample([a.t[-1]]), b.sample([b.t[0]])
            pair = [np.concatenate([x.q, x.qd, x.qdd], axis=None) for x in (left, right)]
            gaps.append(float(np.abs(pair[0] - pair[1]).max() / max(1.0, np.abs(pair[0]).max())))
        return gaps

    def certified(self, tolerance: float = TOLERANCE) -> Chain:
        """Every part certified (its own dense check and states), every join continuous in
        q, qd and qdd (to :data:`JOIN_RTOL`); PlanningError otherwise."""
        for part in self.parts:
            part.certified(tolerance)
        bad = [(k, g) for k, g in enumerate(self.join_gaps()) if g > JOIN_RTOL]
        if bad:
            k, g = bad[0]
            raise PlanningError(
                Status.ERROR, f"the motions do not join at join {k + 1}: q, qd, qdd jump by {g:.3g}"
            )
        return self


SPEED_KINDS = ("joint_velocity", "tool_speed")  # the rows without sdd: bounds on sd alone


def velocity_room(dynamics: PathDynamics, limits: Limits, s: float) -> float:
    """The largest sd at s that keeps the first-order limits (joint velocity, tool speed):
    the VLC of their second-order rows alone (:func:`~spctom_casadi.problem.curves.vlc_rows`);
    inf without them."""
    rows = second_order(dynamics.evaluate([s]), limits)
    keep = [i for i, name in enumerate(rows.names) if name in SPEED_KINDS]
    if not keep:
        return np.inf
    speed = Rows(tuple(c[:, keep] for c in rows.coeffs), rows.lo[keep], rows.hi[keep], ())
    return float(curves.vlc_rows(speed)[0])


def _straight_on(
    method: str, rest, warm, options: dict, fine: int, goal: State
) -> list[tuple[dict, dict]]:
    """The tries (guess, options) of a plan straight on from the join: for Ipopt from the
    plan's rest, warm on its remaining intervals where there is a warm start. A stop: from
    the plan's rest, then (where that fails or brakes late, :func:`_brakes_late`) from the
    PCTOM's fastest stop, the solver's own start between these states, with Ipopt's
    iterations capped. Then, where these grids are not the plan's N over the rest
    (``fine``), cold on that, which resolves some transitions to new limits that the
    coarser grid misses."""
    if method != "ipopt":
        return [({}, options)]
    if goal.free_s:
        tries = [({"guess": rest}, options), ({}, _tries(options))]
    else:
        tries = [({"guess": rest, "warm": warm}, options)]
    if warm is not None or options["intervals"] < fine:
        tries.append(({"guess": rest}, options | {"intervals": fine}))
    return tries


def _coarse_grid(rest: Trajectory, intervals: int, step: float) -> str:
    """A hint for a refused re-plan on a grid the caller gave: where ``intervals`` over the
    plan's remaining time make steps coarser than the plan's ``step`` (from a state that
    rides a limit, such a grid may not follow the arc: the elbow's N = 200 plan re-planned
    on 100 intervals from t + 20 ms was refused at 7 of 17 instants, on 200 at 1)."""
    ahead = rest.motion_time / intervals
    if ahead <= step * (1 + 1e-9):
        return ""
    return (
        f" (intervals={intervals} over the plan's remaining {rest.motion_time:.4g} s step "
        f"about {1e3 * ahead:.3g} ms, coarser than the plan's {1e3 * step:.3g} ms: from a "
        "state that rides a limit a coarser grid may find no plan; the default grid is the "
        "plan's own)"
    )


def _own_stop_grid(rest: Trajectory, options: dict) -> tuple[dict, dict]:
    """The first try of a stop on the default grid: on a grid of its own,
    :data:`STOP_INTERVALS` intervals, from the plan's rest, Ipopt's iterations capped at
    :data:`STOP_TRY_ITERATIONS`; the caller goes on to the plan's grid where its step is
    coarser than the plan's."""
    capped = _tries(options, STOP_TRY_ITERATIONS)
    return {"guess": rest}, capped | {"intervals": STOP_INTERVALS}


def _on_a_rate_arc(plan: Trajectory, t: float, limits: Limits) -> bool:
    """Whether ``plan`` at t rides a rate limit of ``limits`` (torque rate, joint jerk)
    within :data:`RATE_ARC` of it, with its own pseudo-jerk there (sampled as the
    certificate samples it)."""
    if not limits.has_rates:
        return False
    sampled = limited_values(plan.sample([t]), limits)
    ratios = [limit_ratio(v, *k.bounds(limits))[0] for k, v in sampled if k.order == 3]
    return max(ratios) >= RATE_ARC


def _planned(tries: list, solve, again, raise_last: bool):
    """The first of ``tries`` that plans, unless ``again(plan)``: then the next ones too, and
    the fastest of those that plan; None when none does, or, with ``raise_last``, the last
    one's PlanningError."""
    plans = []
    for k, (guess, opts) in enumerate(tries):
        try:
            plans.append(solve(guess, opts))
        except PlanningError:
            if k == len(tries) - 1 and raise_last and not plans:
                raise
            continue
        if not again(plans[-1]):
            break
    return min(plans, key=lambda p: p.motion_time) if plans else None


def _brakes_late(stop: Trajectory, rest: Trajectory, s_max: float) -> bool:
    """Whether a stop ends short of ``s_max`` yet saves less than :data:`LATE_STOP` of the
    plan's own remaining time: then it is about the plan's braking for the end of the path,
    where its start (the plan's rest) may have held it, and the PCTOM's fastest stop is
    tried as a start too. A stop that runs to s_max (within :data:`END_OF_PATH`) is the
    plan's own braking, not held near it."""
    short = stop.s[-1] < s_max - END_OF_PATH
    return short and stop.motion_time >= (1 - LATE_STOP) * rest.motion_time


def _on_the_grid(plan: Trajectory, t_join: float, goal: State):
    """The default join and grid of an Ipopt re-plan, (t, intervals, warm): the first node of
    the plan's last part at or after ``t_join`` and its intervals from there (at least
    MIN_INTERVALS left), with that part's solution and multipliers as the warm start (a
    stop: none; its optimum is far from the rest of the plan, and the warm start measured
    slower there); with fewer left, that node and LATE_DENSITY times the intervals left
    (at least LATE_MIN), cold; None without a node before the end.

    Why a node also there: a node's state keeps the rows the plan's NLP kept, while a state
    inside an interval may break one by up to the certificate's tolerance, and then the new
    NLP's first rows have no solution (the elbow's plan at t = 1.342 s, where two joints'
    rate rows ask for the pseudo-jerk in [8.5436, 8.5370]; 1 of 15 same-limit re-plans from
    t + latency refused)."""
    last = _parts(plan)[-1]
    N = last.t.size - 1
    k = int(np.searchsorted(last.t, t_join, side="left"))
    if not 0 < k < N:
        return None
    if k > N - MIN_INTERVALS:
        return float(last.t[k]), max(LATE_MIN, LATE_DENSITY * (N - k)), None
    warm_start = getattr(last, "warm_start", None)
    warm = None if warm_start is None or goal.free_s else (warm_start, k)
    return float(last.t[k]), N - k, warm


def _tries(options: dict, iterations: int = TRY_ITERATIONS) -> dict:
    """``options`` for a try with a route to fall back on: Ipopt's iterations capped at
    ``iterations`` unless the caller set them."""
    return options | {
        "ipopt_options": {"ipopt.max_iter": iterations} | options.get("ipopt_options", {})
    }


def _transition(dyn, head, rest, old: Limits, limits: Limits, goal: State, options: dict):
    """The transition to lowered speed limits within the limits in force (``old``): the
    slow-down, else the fastest stop on the path (module docstring)."""
    try:
        return _slow_down(dyn, head, rest, old, limits, _tries(options))
    except PlanningError:
        if goal.free_s:  # the goal is a stop: the new limits' plan would be one too
            raise
        return _halt(dyn, head, old, rest, options)


def _halt(
    dyn: PathDynamics, head: Trajectory, old: Limits, rest: Trajectory, options: dict
) -> Trajectory:
    """The transition when no slow-down is found: the fastest stop on the path from
    ``head``'s end state within the limits in force (``old``; the old plan's ``rest`` as the
    start, itself a stop at s = 1)."""
    try:
        return solvers.solve(
            "ipopt", dyn, old, start=head.end, end=stop_at(1.0), guess=rest, **options
        )
    except PlanningError as err:
        raise PlanningError(
            err.status,
            f"no slow-down and no stop from {head.end} within limits {old.name!r} "
            f"before the new ones: {err}",
            err.info,
        ) from err


def _slowed_rest(plan: Trajectory, s: float, old: Limits, limits: Limits) -> dict:
    """The start of the plan after a transition that ends at ``s``: the old plan from s
    on, slowed in time by the ratio of the new limits' speed room to the old one's there
    (a speed override: the old plan at the override's speed; the UR5 weld line at 40 %:
    34-35 Ipopt iterations against 48-59 from the PCTOM between the states). Empty (the
    solver's own start) where the old plan or a ratio below 1 is missing."""
    room_old = velocity_room(plan.dynamics, old, s)
    if not np.isfinite(room_old) or s >= plan.s[-1]:
        return {}
    ratio = velocity_room(plan.dynamics, limits, s) / room_old
    if not 0 < ratio < 1:
        return {}
    after = plan.after(float(np.interp(s, plan.s, plan.t)))
    return {"guess": after.time_scaled(after.motion_time / ratio)}


def _lowers_speed(new: Limits, old: Limits) -> bool:
    """Whether ``new`` lowers a first-order limit of ``old`` (a speed override)."""
    pairs = ((new.velocity_max, old.velocity_max), (new.tool_speed_max, old.tool_speed_max))
    return any(a is not None and (b is None or np.any(a < b)) for a, b in pairs)


def _slow_down(
    dyn: PathDynamics,
    head: Trajectory,
    rest: Trajectory,
    old: Limits,
    limits: Limits,
    options: dict,
) -> Trajectory:
    """The transition to lower speed limits: the soonest motion from ``head``'s end state,
    within the limits in force (``old``), to rest in acceleration (sdd = 0) at a
    pseudo-velocity SLOW_DOWN_MARGIN below what the new ``limits``' velocity rows allow where
    it ends (re-aimed at that s, at most SLOW_DOWN_ROUNDS times). Ipopt starts from the old
    plan's ``rest`` (the UR5 weld line's slow-downs to 40 %: 21-27 iterations, against
    30-107 from the PCTOM's stop, the same motions)."""
    state, target_s = head.end, head.end.s
    slow_options = options | {"intervals": SLOW_DOWN_INTERVALS}
    for _ in range(SLOW_DOWN_ROUNDS):
        sd = velocity_room(dyn, limits, target_s) * (1 - SLOW_DOWN_MARGIN)
        end = State(1.0, sd, 0.0, free_s=True)
        part = solvers.solve("ipopt", dyn, old, start=state, end=end, guess=rest, **slow_options)
        if part.sd[-1] <= velocity_room(dyn, limits, part.s[-1]) * (1 - SLOW_DOWN_MARGIN / 2):
            return part
        target_s = part.s[-1]
    raise PlanningError(
        Status.INFEASIBLE,
        f"no slow-down from {state} under the new velocity limits found in "
        f"{SLOW_DOWN_ROUNDS} rounds (the path's speed room changes too fast there)",
    )
