"""On-line use along the path: boundary states, re-plan, stop and splice
(spctom_casadi.online, spctom_casadi.problem.states).

Independent references: the principle of optimality (the rest of a time-optimal plan is the
time-optimal plan from its state, on the same grid), the closed-form jerk-limited stop of a
point moving along a line, and the continuity of q, qd, qdd computed from both sides of a
join by the path's own derivatives."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from spctom_casadi import load_limits, load_path, load_robot, online, solvers
from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.model.joint_path import waypoint_path
from spctom_casadi.problem.constraints import third_order, third_order_values
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import limit_ratio
from spctom_casadi.problem.states import State, stop_at
from spctom_casadi.retime import kinematic_limits, kinematic_robot
from spctom_casadi.trajectory import TOLERANCE, Trajectory


@pytest.fixture(scope="module")
def elbow():
    dyn = PathDynamics(load_robot("elbow"), load_path("parabolic"))
    return dyn, load_limits("elbow", "medium")


@pytest.fixture(scope="module")
def ipopt_plan(elbow):
    return solvers.solve("ipopt", *elbow, intervals=100)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"s": 1.5}, "lie in \\[0, 1\\]"),
        ({"s": 0.5, "sd": -0.1}, "sd must be >= 0"),
        ({"s": 0.5, "sdd": float("nan")}, "finite"),
        ({"s": "0.5"}, "must be a number"),
    ],
)
def test_a_state_is_checked(kwargs, message):
    with pytest.raises(ValueError, match=message):
        State(**kwargs)


def test_states_must_run_forward(elbow):
    with pytest.raises(ValueError, match="must lie after the start"):
        solvers.solve("pctom", *elbow, start=State(0.6), end=State(0.4))
    with pytest.raises(ValueError, match="rest at s = 0 to rest at s = 1"):
        solvers.solve("quintic", *elbow, start=State(0.2))


@pytest.mark.parametrize("k", [300, 700])
def test_the_pctom_from_a_state_of_its_plan_is_the_rest_of_it(elbow, k):
    """The principle of optimality on the same grid: from the plan's node k (s_k, sd_k), the
    PCTOM over the remaining N - k intervals is the plan's own rest, to round-off (the
    nodes s_k..1 are the same up to 1e-16; 1e-9 leaves room for the recursions)."""
    plan = solvers.solve("pctom", *elbow, intervals=1000)
    rest = solvers.solve("pctom", *elbow, intervals=1000 - k, start=State(plan.s[k], plan.sd[k]))
    assert rest.motion_time == pytest.approx(plan.t[-1] - plan.t[k], rel=1e-9)
    np.testing.assert_allclose(rest.sd, plan.sd[k:], rtol=1e-8, atol=1e-12)


def test_the_pctom_refuses_a_start_too_fast_to_stop(elbow):
    """The refusal names the fastest sd from which the end is still reached; just below it
    the plan exists (and is certified), just above it is refused."""
    with pytest.raises(PlanningError, match="too fast") as err:
        solvers.solve("pctom", *elbow, start=State(0.5, 5.0))
    assert err.value.status == Status.INFEASIBLE
    bound = err.value.info["sd_max"]
    solvers.solve("pctom", *elbow, start=State(0.5, 0.98 * bound))  # certified, or raises
    with pytest.raises(PlanningError, match="too fast"):
        solvers.solve("pctom", *elbow, start=State(0.5, 1.02 * bound))


def test_the_pctom_reaches_a_moving_end_state(elbow):
    traj = solvers.solve("pctom", *elbow, end=State(0.6, 0.5))
    assert traj.s[-1] == pytest.approx(0.6) and traj.sd[-1] == pytest.approx(0.5, rel=1e-9)
    with pytest.raises(PlanningError, match="out of reach"):
        solvers.solve("pctom", *elbow, end=State(0.05, 3.0))


def test_a_replan_with_unchanged_limits_reproduces_the_rest(elbow, ipopt_plan):
    """At a node, on the same time step (the re-plan's default grid): the issue's 1e-4; the
    principle of optimality gives far less (1e-8 measured: Ipopt's own tolerance)."""
    replanned = online.replan(ipopt_plan, ipopt_plan.t[40], intervals=60)
    assert replanned.motion_time == pytest.approx(ipopt_plan.motion_time, rel=1e-4)
    assert replanned.check_result.within_limits and not replanned.check_result.defects


def _join_values(traj, t):
    """q, qd, qdd at t from the piece that ends there and from the one that starts there."""
    values = []
    for part in (traj.before(t), traj.after(t)):
        at = part.t[-1] if part.t[-1] == t else part.t[0]
        smp = part.sample([at])
        values.append(np.concatenate([smp.q, smp.qd, smp.qdd], axis=None))
    return values


def test_a_splice_is_continuous_and_certified(elbow, ipopt_plan):
    """Re-planned at 0.5 s + 20 ms latency with torque-rate limits 20 % higher: q, qd, qdd
    continuous at the join to 1e-9 (the path's derivatives at one s, times one state);
    every limit within the certificate's tolerance on both sides, each on its own limits."""
    dyn, limits = elbow
    softer = limits.scale_jerk(1.2)
    spliced = online.replan(ipopt_plan, 0.5, softer, latency=0.02)
    t_join = float(spliced.joins[0])
    # the first node of the plan at or after t + latency (the default join: docs/online.md)
    assert t_join == ipopt_plan.t[np.searchsorted(ipopt_plan.t, 0.52)]
    assert 0.52 <= t_join < 0.52 + np.diff(ipopt_plan.t).max()
    left, right = _join_values(spliced, t_join)
    np.testing.assert_allclose(left, right, rtol=0, atol=1e-9 * max(1.0, np.abs(left).max()))
    head, new = spliced.parts
    assert head.limits is limits and new.limits is softer
    assert head.check().within_limits and new.check().within_limits
    assert spliced.check_result.within_limits and not spliced.check_result.defects


def test_a_tighter_limit_out_of_reach_is_refused(elbow, ipopt_plan):
    """The plan rides its torque-rate limits near its end: from its state there, 10 % less
    is out of reach: refused naming the state and the limits, never planned over them."""
    _, limits = elbow
    with pytest.raises(PlanningError, match=r"no plan from the state at t = 2\.2\d* s") as err:
        online.replan(ipopt_plan, 2.2, limits.scale_jerk(0.9))
    assert err.value.status in (Status.INFEASIBLE, Status.NOT_CONVERGED)


def test_a_splice_without_the_sdd_match_is_refused(elbow, ipopt_plan):
    """The weakening: a new plan from the join's s and sd but sdd = 0 (a velocity-only
    join) makes qdd, and the torque, jump: the certificate says sdd does not join."""
    dyn, limits = elbow
    head = ipopt_plan.before(0.8)
    wrong = State(head.end.s, head.end.sd, 0.0)
    new = solvers.solve("ipopt", dyn, limits, start=wrong, intervals=60)
    with pytest.raises(PlanningError, match="do not join.*sdd"):
        online.splice(head, new)


def test_the_certificate_checks_the_declared_states(ipopt_plan):
    """The weakening of the boundary check: a rest-to-rest plan declared to start at
    s = 0.1, or to end moving, is no such motion."""
    from dataclasses import replace

    assert not ipopt_plan.motion_defects()
    assert "s at the start" in " ".join(replace(ipopt_plan, start=State(0.1)).motion_defects())
    moving = replace(ipopt_plan, end=State(1.0, 0.3))
    assert "sd at the end" in " ".join(moving.motion_defects())


def test_the_stop_of_a_point_on_a_line_is_the_closed_form():
    """Identity dynamics (plain retiming) on a straight joint line q = (2, 1) s, moving at
    0.9 rad/s on joint 1: the time-optimal jerk-limited stop ramps the deceleration to
    a at rate j, holds it, ramps back: T = v0 / a + a / j when v0 >= a^2 / j, distance
    v0 T / 2 (its velocity is point-symmetric about T / 2). N = 200: the grid's error on T
    is ~1e-5 (measured 6e-6), the tolerance 1e-4."""
    path = waypoint_path("line", [[0.0, 0.0], [2.0, 1.0]])
    dyn = PathDynamics(kinematic_robot(2), path)
    v0, a, j = 0.9, 2.0, 10.0
    limits = kinematic_limits(2, velocity=1.0, acceleration=a, jerk=j)
    start = State(0.1, v0 / 2.0, 0.0)
    traj = solvers.solve("ipopt", dyn, limits, start=start, end=stop_at(), intervals=200)
    T = v0 / a + a / j
    assert traj.motion_time == pytest.approx(T, rel=1e-4)
    assert 2.0 * (traj.s[-1] - start.s) == pytest.approx(v0 * T / 2, rel=1e-4)
    assert traj.sd[-1] == 0.0 or traj.sd[-1] < 1e-9


def test_a_stop_too_late_for_the_path_is_refused():
    """The same point at 0.9 rad/s needs 0.29 rad to stop: from 0.1 rad before the end of the
    line it cannot stop on it."""
    path = waypoint_path("line", [[0.0, 0.0], [2.0, 1.0]])
    dyn = PathDynamics(kinematic_robot(2), path)
    limits = kinematic_limits(2, velocity=1.0, acceleration=2.0, jerk=10.0)
    with pytest.raises(PlanningError) as err:
        solvers.solve("ipopt", dyn, limits, start=State(0.95, 0.45), end=stop_at())
    assert err.value.status in (Status.INFEASIBLE, Status.NOT_CONVERGED)


def test_a_stop_spliced_to_a_plan(elbow, ipopt_plan):
    stopped = online.stop(ipopt_plan, 1.0, latency=0.02, intervals=60)
    assert stopped.sd[-1] == 0.0 and stopped.s[-1] < 1.0
    assert stopped.check_result.within_limits and not stopped.check_result.defects


@pytest.mark.parametrize("fraction", [0.3, 0.6])
def test_a_stop_is_the_faster_of_its_two_starts(elbow, ipopt_plan, fraction):
    """A stop is planned from the plan's rest and, where that saves little of the plan's own
    remaining time, from the PCTOM's fastest stop too, the faster kept: on this plan each
    start ends in a local optimum the other misses (measured at 0.3 T: 1.657 s from the rest,
    which brakes only for the end of the path, 0.956 s from the PCTOM; at 0.6 T: 0.591 s
    against 1.122 s). The two solves are redone here from the same state on the same grid;
    the kept stop is no slower than either (1e-9: the same computation)."""
    dyn, limits = elbow
    stopped = online.stop(ipopt_plan, fraction * ipopt_plan.motion_time, latency=0.02)
    head, stop = stopped.parts
    same = {"start": head.end, "end": stop_at(), "intervals": stop.t.size - 1}
    rest = ipopt_plan.after(head.t[-1])
    starts = [solvers.solve("ipopt", dyn, limits, guess=rest, **same)]
    capped = {"ipopt_options": {"ipopt.max_iter": online.TRY_ITERATIONS}}
    with contextlib.suppress(PlanningError):  # a capped try may fail; the kept stop did not
        starts.append(solvers.solve("ipopt", dyn, limits, **same, **capped))
    assert stop.motion_time <= min(s.motion_time for s in starts) * (1 + 1e-9)
    assert stopped.check_result.within_limits and not stopped.check_result.defects


def test_a_stop_whose_first_start_fails_is_planned_from_the_second(monkeypatch, ipopt_plan):
    """The stop from the plan's rest forced to fail (deterministic: a solver that happens to
    find it on another machine would skip the second start): the stop comes from the PCTOM's
    fastest stop, certified, at rest on the path."""
    real = solvers.solve

    def rest_start_fails(method, dyn, limits, *, guess="quintic", **kw):
        if isinstance(guess, Trajectory):
            raise PlanningError(Status.INFEASIBLE, "forced: no stop from the plan's rest")
        return real(method, dyn, limits, guess=guess, **kw)

    monkeypatch.setattr(online.solvers, "solve", rest_start_fails)
    stopped = online.stop(ipopt_plan, 0.6 * ipopt_plan.motion_time, latency=0.02)
    stop = stopped.parts[-1]
    assert stop.info.guess == "pctom" and stop.sd[-1] == 0.0 and stop.s[-1] < 1.0
    assert stopped.check_result.within_limits and not stopped.check_result.defects


def test_the_cli_and_the_batch_take_states(tmp_path, capsys):
    """--start/--end/--stop-by reach the solver and the JSON report records them; a job's
    options take the same keys; bad states are refused naming the option."""
    import json

    from spctom_casadi import batch
    from spctom_casadi.cli import main

    report = tmp_path / "plan.json"
    argv = ["solve", "--start", "0.3,0.4", "--stop-by", "1", "--intervals", "60"]
    assert main([*argv, "--json", str(report)]) == 0
    got = json.loads(report.read_text())
    assert got["start_state"] == {"s": 0.3, "sd": 0.4, "sdd": 0.0, "free_s": False}
    # a stop's end state is where it stopped (the solver chose s)
    assert got["end_state"]["s"] < 1.0 and got["end_state"]["sd"] == 0.0
    for bad, said in (
        (["--start", "0.3,-1"], "sd must be >= 0"),
        (["--start", "0.3,0.4", "--method", "quintic"], "plans from rest"),
        (["--end", "0.5", "--stop-by", "1"], "not both"),
    ):
        assert main(["solve", *bad]) == 2
        assert said in capsys.readouterr().err
    jobs = tmp_path / "jobs.toml"
    jobs.write_text(
        '[[job]]\nname = "a"\nmethod = "pctom"\n'
        "options = { start = [0.3, 0.4], end = [0.8, 0.2] }\n"
        '[[job]]\nname = "b"\nmethod = "pctom"\noptions = { start = "fast" }\n'
    )
    rows = {r["job"]: r for r in batch.run(jobs, tmp_path / "out", workers=1, progress=False).rows}
    assert rows["a"]["status"] == "success"
    assert rows["b"]["status"] == "bad_input" and "start = 'fast'" in rows["b"]["message"]


def test_two_segments_chain_in_motion():
    """Two straight joint lines of the elbow that meet with one direction (B - A parallel to
    C - B, different lengths): the first ends moving, the second starts from the state that
    continues it (sd scaled by the lengths' ratio), and the chain is certified with q, qd,
    qdd continuous at the join to 1e-9; a second line turning away is refused."""
    robot, limits = load_robot("elbow"), load_limits("elbow", "medium")
    A, B = np.array([0.1, 0.9, -1.3]), np.array([0.3, 0.8, -1.2])
    C = B + 1.5 * (B - A)
    first_dyn = PathDynamics(robot, waypoint_path("AB", [A, B]))
    second_dyn = PathDynamics(robot, waypoint_path("BC", [B, C]))
    first = solvers.solve("ipopt", first_dyn, limits, end=State(1.0, 0.5), intervals=60)
    chained = online.chain(first, second_dyn, intervals=60)
    assert max(chained.join_gaps()) <= 1e-9
    assert chained.parts[1].start.sd == pytest.approx(0.5 / 1.5, rel=1e-9)
    assert chained.motion_time == pytest.approx(first.motion_time + chained.parts[1].motion_time)
    away = PathDynamics(robot, waypoint_path("BD", [B, B + np.array([0.2, 0.0, 0.1])]))
    with pytest.raises(ValueError, match="tangents' directions differ"):
        online.chain(first, away)


def test_a_chain_that_does_not_join_is_refused():
    """The first line ends moving; a second plan from rest is no continuation: certified()
    raises (qd jumps at the join)."""
    robot, limits = load_robot("elbow"), load_limits("elbow", "medium")
    A, B = np.array([0.1, 0.9, -1.3]), np.array([0.3, 0.8, -1.2])
    first = solvers.solve(
        "ipopt", PathDynamics(robot, waypoint_path("AB", [A, B])), limits,
        end=State(1.0, 0.5), intervals=40,
    )  # fmt: skip
    second_dyn = PathDynamics(robot, waypoint_path("BC", [B, 2 * B - A]))
    from_rest = solvers.solve("ipopt", second_dyn, limits, intervals=40)
    from dataclasses import replace

    shifted = replace(from_rest, t=from_rest.t + first.t[-1])
    with pytest.raises(PlanningError, match="do not join"):
        online.Chain((first, shifted)).certified()


def test_a_lower_speed_limit_mid_motion_slows_down_first():
    """A speed override to 40 % while cruising at the velocity limit (identity dynamics on a
    straight joint line, so the speed room is the same all along): the state itself breaks
    the new limit, so the re-plan first slows down within the old limits (the soonest
    motion to 10 % below the new room, sdd = 0), then plans within the new ones; each part
    keeps its own limits, the joins are continuous, the last part keeps 40 %. Both solves
    start from the old plan (its rest; then its rest from where the slow-down ends, slowed
    to the override's speed: online._slowed_rest), not from the PCTOM between the states
    (``info.guess`` names the start's method)."""
    from dataclasses import replace

    dyn = PathDynamics(kinematic_robot(2), waypoint_path("line", [[0.0, 0.0], [2.0, 1.0]]))
    limits = kinematic_limits(2, velocity=1.0, acceleration=2.0, jerk=10.0)
    plan = solvers.solve("ipopt", dyn, limits, intervals=80)
    t = 0.5 * plan.motion_time  # cruising: joint 1 at its 1 rad/s
    assert plan.sample([t]).qd[0, 0] == pytest.approx(1.0, rel=2e-3)
    slow = replace(limits, velocity_max=0.4 * limits.velocity_max, name="40 %")
    spliced = online.replan(plan, t, slow, latency=0.02)
    head, down, rest = spliced.parts
    assert down.limits is limits and rest.limits is slow
    assert down.info.guess == "ipopt" and rest.info.guess == "ipopt"
    assert rest.start.sd * 2.0 == pytest.approx(0.9 * 0.4, rel=1e-6)  # q1' = 2
    assert rest.check().ratios["joint_velocity"] <= 1 + 1e-3
    assert spliced.check_result.within_limits and not spliced.check_result.defects
    for t_join in spliced.joins:
        left, right = _join_values(spliced, float(t_join))
        np.testing.assert_allclose(left, right, atol=1e-9 * max(1.0, np.abs(left).max()))


@pytest.fixture(scope="module")
def tool_speed_plan(elbow):
    """The elbow's parabola with a tool-speed limit at 80 % of the plan's own peak (so that
    the plan rides it along with its torque-rate limits), N = 100."""
    from dataclasses import replace

    dyn, medium = elbow
    peak = solvers.solve("ipopt", dyn, medium, intervals=100).dense().tool_speed.max()
    limits = replace(medium, tool_speed_max=0.8 * peak, name="tool speed 80 %")
    return solvers.solve("ipopt", dyn, limits, intervals=100)


def _override(plan, scale: float):
    from dataclasses import replace

    lim = plan.limits
    return replace(lim, tool_speed_max=scale * lim.tool_speed_max, name=f"override {scale:.0%}")


def _assert_overridden(spliced, plan, new):
    """Certified as one motion, the last part within the new limits, q, qd, qdd continuous
    to 1e-9 at every join (the tolerance of the splice test above)."""
    assert spliced.check_result.within_limits and not spliced.check_result.defects
    assert spliced.parts[-1].limits is new and spliced.parts[0].limits is plan.limits
    assert spliced.parts[-1].check().ratios["tool_speed"] <= 1 + 1e-3
    for t_join in spliced.joins:
        left, right = _join_values(spliced, float(t_join))
        np.testing.assert_allclose(left, right, atol=1e-9 * max(1.0, np.abs(left).max()))


def test_an_override_with_no_slow_down_found_stops_then_restarts(monkeypatch, tool_speed_plan):
    """Where neither the direct plan nor a slow-down is found, the re-plan stops on the path
    within the limits in force and plans from rest within the new ones: three parts, the
    middle one ending at rest, certified as one motion. The two failures are forced here
    (a solver that happens to find either on another machine would skip the fallback)."""
    plan = tool_speed_plan
    new = _override(plan, 0.7)
    real = solvers.solve

    def direct_fails(method, dyn, limits, *, start=None, end=None, **kw):
        if start is not None and start.sd > 0 and end is not None and not end.free_s:
            raise PlanningError(Status.INFEASIBLE, "forced: no direct plan")
        return real(method, dyn, limits, start=start, end=end, **kw)

    def no_slow_down(*args):
        raise PlanningError(Status.INFEASIBLE, "forced: no slow-down")

    monkeypatch.setattr(online.solvers, "solve", direct_fails)
    monkeypatch.setattr(online, "_slow_down", no_slow_down)
    spliced = online.replan(plan, 0.3 * plan.motion_time, new, latency=0.02)
    head, halt, rest = spliced.parts
    assert halt.limits is plan.limits and halt.end.sd == 0.0 and halt.end.s < 1.0
    assert rest.start.sd == 0.0 and rest.start.s == pytest.approx(halt.end.s, abs=1e-12)
    _assert_overridden(spliced, plan, new)


def test_a_lowered_tool_speed_mid_motion_is_planned_not_refused(tool_speed_plan):
    """A 70 % tool speed from the state at 0.3 T + 20 ms, where Ipopt finds neither a direct
    plan nor a slow-down on this machine (benchmarks/override_sweep.py): planned and
    certified, by whichever route the solver finds."""
    plan = tool_speed_plan
    new = _override(plan, 0.7)
    spliced = online.replan(plan, 0.3 * plan.motion_time, new, latency=0.02)
    _assert_overridden(spliced, plan, new)
    assert spliced.motion_time > plan.motion_time  # 70 % of a limit the plan rides


def test_a_capped_try_keeps_the_callers_own_ipopt_options():
    """The tries with a route to fall back on get Ipopt's iteration cap only where the caller
    set none: a caller's max_iter (or any other Ipopt option) wins."""
    assert online._tries({})["ipopt_options"] == {"ipopt.max_iter": online.TRY_ITERATIONS}
    given = {"intervals": 50, "ipopt_options": {"ipopt.max_iter": 9, "ipopt.tol": 1e-6}}
    assert online._tries(given) == given


@pytest.mark.parametrize("scale", [1.0, 1.2])
def test_a_warm_re_plan_on_the_plan_s_grid_equals_the_cold_one(elbow, ipopt_plan, scale):
    """The default re-plan joins at a node and starts from the plan's own solution and
    multipliers on its remaining intervals; the same NLP solved cold from the plan's rest
    (the same grid, state and limits) must reach the same optimum: the two motion times
    agree to SAME_OPTIMUM (1e-5, two solves of one NLP from different starts). With the
    same limits both reproduce the rest of the plan (the principle of optimality on the same
    grid, to the same 1e-5)."""
    from spctom_casadi.solvers.transcription import SAME_OPTIMUM

    dyn, limits = elbow
    new = limits.scale_jerk(scale)
    spliced = online.replan(ipopt_plan, 1.0, new, latency=0.02)
    head, warm = spliced.parts
    assert warm.info.guess == "warm start"
    k = int(np.searchsorted(ipopt_plan.t, head.t[-1]))
    cold = solvers.solve(
        "ipopt", dyn, new, start=head.end, intervals=ipopt_plan.t.size - 1 - k,
        guess=ipopt_plan.after(head.t[-1]),
    )  # fmt: skip
    assert warm.motion_time == pytest.approx(cold.motion_time, rel=SAME_OPTIMUM)
    if scale == 1.0:
        assert spliced.motion_time == pytest.approx(ipopt_plan.motion_time, rel=SAME_OPTIMUM)
        # started at the optimum with its own multipliers, Ipopt only confirms it (measured 2-5
        # iterations; cold from the rest 18-39): a start whose multipliers sit on the wrong
        # rows or intervals is not one
        assert warm.info.ipopt_iterations <= 10


def _stationarity(tr, w, lam_x, lam_g, p) -> np.ndarray:
    """grad f + J^T lam_g + lam_x of the NLP's own graph (CasADi's AD of it, not the
    assembled derivatives Ipopt uses), at w with those multipliers."""
    import casadi as ca

    sym = tr.symbols
    f = ca.sum1(sym.w[: tr.N])  # the objective, the motion time
    grad = ca.gradient(f + ca.dot(ca.DM(lam_g), sym.g), sym.w)
    return np.asarray(ca.Function("dL", [sym.w, sym.p], [grad])(w, p)).ravel() + lam_x


def test_the_warm_start_is_stationary_for_the_rest_s_own_nlp(elbow, ipopt_plan):
    """The plan's multipliers on its rest, as the re-plan starts from them, satisfy the
    rest's own stationarity in the steps h to the level of the plan's own optimum: the plan's
    steps are one common h, and its equalities' multiplier between intervals k - 1 and k
    (the elbow: ~0.9) must be balanced over the rest (Transcription._rest_multipliers). The
    reference is the plan's own residual, computed the same way on its NLP (Ipopt's tol
    1e-7 on the scaled error): 10x it, and 1e-9 for round-off."""
    from spctom_casadi.solvers.transcription import Transcription, _rest_of_w

    dyn, limits = elbow
    ws, N = ipopt_plan.warm_start, ipopt_plan.t.size - 1
    full = Transcription(dyn, N, limits=limits)
    p_full = full.parameters(limits, ws.local)
    own = np.abs(_stationarity(full, ws.w, ws.lam_x, ws.lam_g, p_full)[:N]).max()
    k = 40
    rest = Transcription(dyn, N - k, limits=limits)
    assert rest.warm_from(ws, k)
    lam_x, lam_g = rest._multipliers
    p = rest.parameters(limits, ws.local[k:])
    residual = _stationarity(rest, rest.last_solution, lam_x, lam_g, p)[: N - k]
    assert np.abs(residual).max() <= 10 * own + 1e-9
    # the plain slices leave the plan's mu_k-1 at the rest's first step
    sliced = _rest_of_w(ws.lam_x, rest.layout, k), rest._rest_of_g(ws.lam_g, N, k)
    bare = _stationarity(rest, rest.last_solution, *sliced, p)[: N - k]
    assert abs(bare[0]) > 0.1 > 100 * np.abs(residual).max()


def test_a_late_re_plan_joins_at_a_node_too(elbow, ipopt_plan):
    """Within the plan's last MIN_INTERVALS intervals the re-plan still joins at the plan's
    first node after t + latency: a state inside an interval may break a row by up to the
    certificate's tolerance, which the new NLP's first rows do not allow (_on_the_grid),
    while a node keeps the rows of the plan's NLP. It plans cold on LATE_DENSITY times the
    intervals left (finer than the plan's own step, so it can follow the plan's arcs), and
    with the same limits it reproduces the plan's motion time to the issue's 1e-4 (the rest
    of the plan is a motion on the finer grid too, so only the grid's own discretization
    error parts them)."""
    t = 0.95 * ipopt_plan.motion_time
    spliced = online.replan(ipopt_plan, t, latency=0.02)
    head, new = spliced.parts
    N = ipopt_plan.t.size - 1
    k = int(np.searchsorted(ipopt_plan.t, t + 0.02))
    assert head.t[-1] == ipopt_plan.t[k]
    assert new.t.size - 1 == max(online.LATE_MIN, online.LATE_DENSITY * (N - k))
    assert spliced.motion_time == pytest.approx(ipopt_plan.motion_time, rel=1e-4)
    assert spliced.check_result.within_limits and not spliced.check_result.defects


def test_a_pctom_re_plan_keeps_the_plan_s_interval_count(elbow):
    """A PCTOM plan re-planned with the PCTOM: the join at t + latency itself and the plan's
    own N over what is left (the default grid of a method without a warm start), and no
    slower than the plan's rest (the PCTOM is time-optimal from any state on its grid: the
    finer step over the rest can only gain, by its O(ds^2) discretization)."""
    dyn, limits = elbow
    plan = solvers.solve("pctom", dyn, limits.without_rates(), intervals=300)
    spliced = online.replan(plan, 0.5, latency=0.02, method="pctom")
    head, new = spliced.parts
    assert head.t[-1] == pytest.approx(0.52, abs=1e-12) and new.t.size - 1 == 300
    assert spliced.motion_time <= plan.motion_time * (1 + 1e-6)


def _line_plan(length: float):
    """Plain retiming (identity dynamics) on the straight joint line q = (L, L / 2) s, joint 1
    limited to velocity 1, acceleration 2, jerk 10: at mid-motion it cruises at 1 rad/s, off
    every rate limit (jerk 0)."""
    path = waypoint_path("line", [[0.0, 0.0], [length, length / 2]])
    dyn = PathDynamics(kinematic_robot(2), path)
    limits = kinematic_limits(2, velocity=1.0, acceleration=2.0, jerk=10.0)
    return solvers.solve("ipopt", dyn, limits)


def test_a_short_stop_is_planned_on_a_grid_of_its_own():
    """A 20-rad line (T ~ 20.7 s, steps of 0.10 s) stopped at mid-motion: the stop, 0.7 s by
    the closed form (test above), is planned on online.STOP_INTERVALS intervals (35 ms
    steps) instead of the plan's remaining 100 (7 ms). Its time: no less than the closed
    form less the certificate's tolerance (a plan may ride its limits by 1e-3), no more
    than the closed form plus one step (the pseudo-jerk is continuous on the grid, so each
    of the closed form's jerk jumps is spread over an interval: measured +0.04 steps)."""
    plan = _line_plan(20.0)
    stopped = online.stop(plan, 0.5 * plan.motion_time)
    stop = stopped.parts[-1]
    step = stop.motion_time / online.STOP_INTERVALS
    assert stop.t.size - 1 == online.STOP_INTERVALS and step <= np.diff(plan.t).max()
    T = 1.0 / 2.0 + 2.0 / 10.0
    assert T * (1 - TOLERANCE) <= stop.motion_time <= T + step
    assert stopped.check_result.within_limits and not stopped.check_result.defects


def test_a_stop_whose_own_grid_is_coarser_than_the_plan_s_goes_on_the_plan_s():
    """The 2-rad line (T ~ 2.7 s, steps of 13.5 ms): the same 0.7 s stop on 20 intervals
    would take 35 ms steps, coarser than the plan's, where a grid may not follow the state;
    the stop kept is on the plan's own grid, no coarser than its step, and matches the
    closed form to the grid's 1e-4 (test above)."""
    plan = _line_plan(2.0)
    stopped = online.stop(plan, 0.5 * plan.motion_time)
    stop = stopped.parts[-1]
    assert stop.motion_time / (stop.t.size - 1) <= np.diff(plan.t).max()
    assert stop.motion_time == pytest.approx(1.0 / 2.0 + 2.0 / 10.0, rel=1e-4)


def test_a_stop_from_a_rate_arc_tries_no_grid_of_its_own(monkeypatch, elbow, ipopt_plan):
    """The elbow's plan rides a torque-rate limit at the join (checked here): a grid other
    than the plan's cannot follow that arc (online.RATE_ARC), so no try is made on
    STOP_INTERVALS intervals."""
    dyn, limits = elbow
    t_join = float(ipopt_plan.t[np.searchsorted(ipopt_plan.t, 0.3 * ipopt_plan.motion_time)])
    s, sd, sdd, sddd = (np.ravel(v)[:1] for v in ipopt_plan.state(t_join))
    rows = third_order(dyn.evaluate(s), limits)
    ratio = limit_ratio(third_order_values(rows, sd, sdd, sddd), rows.lo, rows.hi)[0]
    assert ratio >= online.RATE_ARC
    grids, real = [], solvers.solve

    def recorded(method, dyn, limits, **kw):
        grids.append(kw.get("intervals"))
        return real(method, dyn, limits, **kw)

    monkeypatch.setattr(online.solvers, "solve", recorded)
    online.stop(ipopt_plan, t_join)
    assert grids and online.STOP_INTERVALS not in grids


@pytest.mark.parametrize("intervals, hinted", [(20, True), (400, False)])
def test_a_refused_re_plan_on_a_coarser_grid_says_so(monkeypatch, ipopt_plan, intervals, hinted):
    """A re-plan refused on a grid the caller gave names the grid's step where it is coarser
    than the plan's (from a state riding a limit such a grid may not follow the arc: docs/
    online.md); the refusal is forced here, so that the message is what is tested. The
    plan's 100 steps of 24.5 ms: 20 intervals over its remaining ~1.9 s step ~96 ms, 400
    step ~5 ms."""

    def refused(*args, **kwargs):
        raise PlanningError(Status.INFEASIBLE, "forced: Ipopt: Infeasible_Problem_Detected")

    monkeypatch.setattr(online.solvers, "solve", refused)
    with pytest.raises(PlanningError) as err:
        online.replan(ipopt_plan, 0.5, latency=0.02, intervals=intervals)
    assert ("coarser than the plan's" in str(err.value)) == hinted
    assert err.value.status is Status.INFEASIBLE


def test_a_late_re_plan_whose_denser_grid_fails_is_planned_on_the_plan_s_n(monkeypatch, ipopt_plan):
    """The late re-plan's grid of LATE_DENSITY times the intervals left forced to fail: it
    is planned again on the plan's N over the rest (the route before), certified."""
    real = solvers.solve
    N = ipopt_plan.t.size - 1

    def late_grid_fails(method, dyn, limits, *, intervals, **kw):
        if intervals < N:
            raise PlanningError(Status.INFEASIBLE, "forced: Ipopt: Infeasible_Problem_Detected")
        return real(method, dyn, limits, intervals=intervals, **kw)

    monkeypatch.setattr(online.solvers, "solve", late_grid_fails)
    spliced = online.replan(ipopt_plan, 0.95 * ipopt_plan.motion_time, latency=0.02)
    assert spliced.parts[-1].t.size - 1 == N
    assert spliced.check_result.within_limits and not spliced.check_result.defects
