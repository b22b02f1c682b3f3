"""Tests for the PCTOM solver (spctom_casadi.solvers.pctom) against the thesis's numbers
(docs/method.md#thesis-numbers) and independent recomputations."""

import casadi as ca
import numpy as np
import pytest

from spctom_casadi import Limits, PathDynamics, load_limits, load_path, load_robot
from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem import curves
from spctom_casadi.problem.limits import limit_ratio
from spctom_casadi.solvers.pctom import _check_vlc, end_slopes, solve_pctom
from spctom_casadi.trajectory import Trajectory

CASES = {"parabolic": ("elbow", 1.72), "circular": ("elbow", 1.07), "line": ("scorbot", 0.59)}
# Table 4.3: the parabolic PCTOM's switching points (s, sd)
TABLE_4_3 = [(0.036, 0.344), (0.216, 0.932), (0.492, 0.697), (0.752, 0.955), (0.956, 0.497)]


@pytest.fixture(scope="module")
def dyn():
    return {p: PathDynamics(load_robot(r), load_path(p)) for p, (r, _) in CASES.items()}


@pytest.fixture(scope="module")
def traj(dyn):
    return {p: solve_pctom(d, load_limits(d.robot.name), intervals=1000) for p, d in dyn.items()}


@pytest.fixture(scope="module")
def parabolic_250(dyn):
    """The thesis's own grid for the elbow, ds = 0.004 (docs/method.md#end-slopes)."""
    return solve_pctom(dyn["parabolic"], load_limits("elbow"), intervals=250)


@pytest.mark.parametrize("path", list(CASES))
def test_motion_time_within_two_percent_of_thesis(traj, path):
    # the thesis prints 2-3 digits from its own grid; our time moves by < 1 % from n = 250 to
    # 2000 (test_time_converges_first_order), so 2 % separates a right answer from a wrong one
    assert traj[path].motion_time == pytest.approx(CASES[path][1], rel=0.02)


@pytest.mark.parametrize("path", list(CASES))
def test_result_is_certified_and_complete(traj, path):
    tr = traj[path]
    assert tr.method == "pctom" and tr.check_result.max_torque_ratio <= 1.001
    assert np.all(tr.sddd == 0) and tr.sd[0] == 0 and tr.sd[-1] == 0
    assert tr.info.switching_points and tr.info.intervals == 1000 and tr.info.vlc.size == 1001


@pytest.mark.parametrize("path", list(CASES))
def test_stays_under_the_vlc(traj, path):
    tr = traj[path]
    co = tr.dynamics.evaluate(tr.s)
    vlc = curves.sd_max_T(co, tr.limits)  # recomputed, not the solver's copy
    assert np.all(tr.sd <= vlc * (1 + 1e-9))


def test_switching_points_match_table_4_3(parabolic_250):
    got = parabolic_250.info.switching_points
    assert len(got) == len(TABLE_4_3)
    co = parabolic_250.dynamics.evaluate([p[0] for p in TABLE_4_3 + got])
    vlc = curves.sd_max_T(co, parabolic_250.limits)
    vlc_thesis, vlc_ours = vlc[: len(TABLE_4_3)], vlc[len(TABLE_4_3) :]
    for k, ((s, sd), (s_t, sd_t)) in enumerate(zip(got, TABLE_4_3, strict=True)):
        if k in (1, 3):
            # min->max switches: tangent points on the VLC. The thesis prints the VLC itself
            # there: its (s, sd) lies on our recomputed VLC to its 3 printed digits ...
            assert abs(vlc_thesis[k] - sd_t) <= 0.0006
            # ... and our touch is within two grid steps (0.008) of it, just under our VLC:
            # the two-ended rows put the discrete VLC O(ds) below the node VLC (1.5 %)
            assert abs(s - s_t) <= 0.008 + 1e-12 and vlc_ours[k] * 0.985 <= sd <= vlc_ours[k]
        else:
            # max->min switches: one grid step (0.004) in s, 0.005 in sd (3 printed digits)
            assert abs(s - s_t) <= 0.004 + 1e-12 and abs(sd - sd_t) <= 0.005


def test_end_slopes_reproduce_the_thesis(traj):
    # docs/method.md#elbow-manipulator: 19.881 / -24.072 (3 decimals); the thesis 19.875 / -24.07
    up, down = end_slopes(traj["parabolic"], 0.004)
    assert up == pytest.approx(19.881, abs=0.001) and down == pytest.approx(-24.072, abs=0.001)
    assert up == pytest.approx(19.875, abs=0.01) and down == pytest.approx(-24.07, abs=0.01)
    # SCORBOT line at ds = 0.01: thesis 41.86 / -55.65 (2 decimals)
    up, down = end_slopes(traj["line"], 0.01)
    assert up == pytest.approx(41.86, abs=0.005) and down == pytest.approx(-55.65, abs=0.005)
    # circular start: thesis 52.7 (1 decimal); its end slope -53.07 is not reproduced (report)
    assert end_slopes(traj["circular"], 0.004)[0] == pytest.approx(52.7, abs=0.05)


def test_first_step_of_the_thesis_grid_is_the_end_slope(parabolic_250):
    # the planned first and last steps on the ds = 0.004 grid are on the torque bound at rest
    np.testing.assert_allclose(
        parabolic_250.info.end_slopes_at_grid, end_slopes(parabolic_250, 0.004), rtol=1e-9
    )


def test_time_grid_is_the_integral_of_ds_over_sd(traj):
    tr = traj["parabolic"]
    # (a) the piecewise-quadratic s(t) of Trajectory reaches every node at its time
    s, sd, _, _ = tr.state(tr.t)
    np.testing.assert_allclose(s, tr.s, atol=1e-12)
    np.testing.assert_allclose(sd, tr.sd, atol=1e-9)
    # (b) 5-point Gauss-Legendre on the interior steps, with x = sd^2 linear in s on each step
    # (constant sdd); its error on 1/sqrt(linear) is ~1e-10 where x doubles over a step (the
    # second step), far below any formula slip; the end steps are singular: skipped
    v, w = np.polynomial.legendre.leggauss(5)
    x, ds = tr.sd**2, np.diff(tr.s)
    f = (v + 1) / 2
    xs = x[1:-2, None] + (x[2:-1] - x[1:-2])[:, None] * f
    integral = np.sum(ds[1:-1, None] * w / 2 / np.sqrt(xs))
    assert integral == pytest.approx(tr.t[-2] - tr.t[1], rel=1e-8)


def test_torques_from_inverse_dynamics_along_q_of_t(traj):
    """q(t) sampled, qd and qdd by central differences in time, T by robot.inverse_dynamics:
    independent of the path coefficients A, B, Cg."""
    tr = traj["parabolic"]
    rob = tr.dynamics.robot
    q, qd, qdd = (ca.SX.sym(n, rob.n) for n in ("q", "qd", "qdd"))
    inv = ca.Function("inv", [q, qd, qdd], [rob.inverse_dynamics(q, qd, qdd)])
    i = np.arange(5, tr.t.size - 6, 25)
    tm = (tr.t[i] + tr.t[i + 1]) / 2
    h = 0.1 * np.diff(tr.t)[i]  # stay inside the step: sdd jumps at the nodes
    qm, q0, qp = (tr.sample(tm + k * h).q for k in (-1, 0, 1))
    v, a = (qp - qm) / (2 * h[:, None]), (qp - 2 * q0 + qm) / h[:, None] ** 2
    torque = np.array([inv(q0[k], v[k], a[k]).full().ravel() for k in range(i.size)])
    # O(h^2) truncation and eps/h^2 round-off: ~1e-5 N m against limits of 50-140 N m
    np.testing.assert_allclose(torque, tr.sample(tm).torque, atol=2e-3)


@pytest.mark.parametrize("path", list(CASES))
def test_a_torque_is_saturated_almost_everywhere(traj, path):
    """Bobrow et al.: at least one actuator is always saturated. On the grid, every step has a
    joint on its limit at one of its ends, except the one transition step of each switch."""
    tr = traj[path]
    co, L = tr.dynamics.evaluate(tr.s), tr.limits
    ends = []
    for j in (slice(None, -1), slice(1, None)):
        T = co.A[j] * tr.sdd[:, None] + co.B[j] * tr.sd[j, None] ** 2 + co.Cg[j]
        ends.append(limit_ratio(T, L.torque_min, L.torque_max))
    free = np.sum(np.maximum(*ends) < 1 - 1e-6)
    assert free <= len(tr.info.switching_points)


def test_time_converges_first_order(dyn):
    """The two-ended torque rows are a restriction of order ds: the time must fall with the
    grid and each halving of ds must roughly halve the change (first order)."""
    times = [
        solve_pctom(dyn["parabolic"], load_limits("elbow"), intervals=n).motion_time
        for n in (250, 500, 1000, 2000)
    ]
    steps = -np.diff(times)
    assert np.all(steps > 0)
    ratios = steps[:-1] / steps[1:]
    assert np.all((ratios > 1.5) & (ratios < 2.5))  # 2 for an exact first-order error
    extrapolated = 2 * times[-1] - times[-2]  # Richardson, first order
    assert extrapolated == pytest.approx(1.72, rel=0.02)


def test_coarse_grid_backs_off_the_limits(dyn):
    tr = solve_pctom(dyn["parabolic"], load_limits("elbow"), intervals=50)
    assert tr.info.margin > 0 and tr.check_result.max_torque_ratio <= 1.001


@pytest.mark.parametrize(("torque", "where"), [([140, 50, 50], "start"), ([140, 70, 50], "inside")])
def test_gravity_beyond_the_limits_is_infeasible(dyn, torque, where):
    d = dyn["parabolic"]
    with pytest.raises(PlanningError) as err:
        solve_pctom(d, Limits.symmetric(torque), intervals=200)
    assert err.value.status == Status.INFEASIBLE and "s = " in err.value.message
    s = err.value.info["s"]
    assert (s == 0.0) if where == "start" else (0.0 < s < 1.0)
    g2 = d.at(s).Cg[0, 1]  # the named s: joint 2's gravity torque really is beyond 50 / 70
    assert abs(g2) > torque[1]


def test_vlc_reaching_zero_inside_is_infeasible():
    s = np.linspace(0.0, 1.0, 11)
    vlc = np.ones(11)
    vlc[4] = 0.0
    with pytest.raises(PlanningError, match=r"s = 0\.4000"):
        _check_vlc(s, vlc)


def test_certificate_on_the_s_grid_sees_what_the_time_grid_sees(dyn):
    # Issue 13: the PCTOM's dense check samples uniformly in s (its coefficients then do not
    # depend on the limits). On a coarse grid without back-off the torque bulges between the
    # nodes by O(ds^2) (pctom module docstring); both samplings (8 points per step) must find
    # it, and agree on its size to a few % of the bulge (the points differ: uniform in s vs t).
    d, lim = dyn["parabolic"], load_limits("elbow")
    with pytest.raises(PlanningError) as err:
        solve_pctom(d, lim, intervals=30, max_backoffs=0)
    plan = err.value.trajectory
    s_grid = plan.check_result.max_torque_ratio
    t_grid = Trajectory.check(plan).max_torque_ratio  # the base class: uniform in time
    assert s_grid > 1.001 and t_grid > 1.001
    assert s_grid - 1 == pytest.approx(t_grid - 1, rel=0.1)
    # the independent recomputation of one interior point: exact state at a given s
    smp = plan.dense(8)
    k = 9 * 13 + 3  # step 13 (9 points a step, both ends), 3/8 of the way in s
    x = plan.sd[13] ** 2 + 2 * plan.sdd[13] * (smp.s[k] - plan.s[13])
    assert smp.sd[k] == pytest.approx(np.sqrt(x), rel=1e-12)
    assert plan.state(smp.t[k])[0] == pytest.approx(smp.s[k], abs=1e-12)


def test_replanning_the_same_path_reuses_the_coefficients(dyn):
    d = dyn["line"]
    first = solve_pctom(d, load_limits("scorbot"), intervals=400)
    co = d.evaluate(first.s)
    assert d.evaluate(first.s.copy()) is co  # remembered, by value
    with pytest.raises(ValueError):
        co.A[0, 0] = 1.0  # read-only: a caller cannot corrupt what others are given
    again = solve_pctom(d, load_limits("scorbot", "medium"), intervals=400)  # jerk limits: ignored
    assert again.motion_time == first.motion_time


def test_a_joint_at_rest_on_part_of_the_path_keeps_its_torque_row():
    """The elbow's waist stands still for s < 0.5 (its A_1 = B_1 = Cg_1 = 0 there: M is block
    diagonal, G_1 = 0), then turns by 2 rad: its torque row bounds sdd on the second half
    only. The plan must still ride the waist's torque limit there, at the nodes, without a
    back-off (a row dropped from the passes because it vanishes somewhere would be found
    only by the dense check, as a broken limit)."""
    from spctom_casadi.model.joint_path import JointPath

    def joints(s):
        blend = 10 * s**3 - 15 * s**4 + 6 * s**5
        waist = ca.if_else(s < 0.5, 0.0, 2.0 * (2 * s - 1) ** 4)  # C3 at s = 0.5
        return ca.vertcat(waist, 0.3 + 0.6 * blend, -1.2 + 0.8 * blend)

    dyn = PathDynamics(load_robot("elbow"), JointPath("waist late", joints))
    co = dyn.evaluate(np.linspace(0.0, 0.5, 51))
    assert np.all(co.A[:, 0] == 0) and np.all(co.B[:, 0] == 0)  # the row really vanishes
    limits = load_limits("elbow")
    traj = solve_pctom(dyn, limits, intervals=1000)
    assert traj.info.margin == 0 and traj.check_result.max_torque_ratio <= 1.001
    late = traj.s >= 0.5
    torque = dyn.evaluate(traj.s).torque(traj.sd, np.r_[traj.sdd, traj.sdd[-1]])
    waist = limit_ratio(torque[late, :1], limits.torque_min[:1], limits.torque_max[:1])
    assert waist.max() >= 0.999  # the waist's limit is what the second half rides


def test_rows_that_bound_x_alone_once_per_node_is_exact(arm_dynamics, monkeypatch):
    """_interval_rows leaves out the end copy of a row with P = 0 (a joint velocity row is the
    next step's start row there). Against the plain two-ended rows written here, every row at
    both ends of every step: the same plan, on an arm whose joint velocity limits are met."""
    from spctom_casadi.problem.constraints import linear_in_x
    from spctom_casadi.solvers import pctom

    def both_ends(rows, ds):
        A, B, C = linear_in_x(rows)
        P = np.hstack([A[:-1], A[1:] + 2 * ds * B[1:]])
        lo, hi = np.tile(rows.lo, 2), np.tile(rows.hi, 2)
        return P, np.hstack([B[:-1], B[1:]]), np.hstack([C[:-1], C[1:]]), lo, hi

    _, dyn = arm_dynamics
    limits = dyn.robot.limits.planning_limits()  # URDF efforts and joint velocities
    co = dyn.evaluate(np.linspace(0.0, 1.0, 501))
    fast = pctom.plan_pctom(dyn, co, limits)
    monkeypatch.setattr(pctom, "_interval_rows", both_ends)
    plain = pctom.plan_pctom(dyn, co, limits)
    speed = np.abs(co.dq * plain.sd[:, None]) / limits.velocity_max
    assert speed.max() >= 0.999  # a velocity limit is met: the left-out rows matter here
    # the same min / max over the same candidate lines, the redundant ones removed: equal up
    # to the order of the comparisons (roundoff, 1e-12 of the largest sd)
    np.testing.assert_allclose(fast.sd, plain.sd, rtol=0, atol=1e-12 * plain.sd.max())


def test_the_fastest_stop_of_a_point_on_a_line_is_the_closed_form():
    """Identity dynamics (plain retiming) on the straight joint line q = (2, 1) s, joint 1 at
    0.9 rad/s, acceleration limit 2 (no jerk limit: the PCTOM's stop): the fastest stop
    decelerates at the limit, T = v0 / a = 0.45 s over v0^2 / (2 a) = 0.2025 rad of joint 1,
    i.e. ds = 0.10125. The bisection runs on BISECTION_INTERVALS and the plan on 400: its
    end lies no nearer than the closed form (no motion stops sooner; 1e-6 for round-off)
    and within 2 % of the distance beyond it (the room the finer grid may take, pctom_stop);
    T to 1e-3 (the PCTOM's O(ds^2) on 400 intervals is far below)."""
    from spctom_casadi.model.joint_path import waypoint_path
    from spctom_casadi.problem.states import State
    from spctom_casadi.retime import kinematic_limits, kinematic_robot
    from spctom_casadi.solvers.pctom import pctom_stop

    dyn = PathDynamics(kinematic_robot(2), waypoint_path("line", [[0.0, 0.0], [2.0, 1.0]]))
    limits = kinematic_limits(2, velocity=1.0, acceleration=2.0)
    stop = pctom_stop(dyn, limits, State(0.1, 0.45))
    distance = 0.9**2 / (2 * 2.0) / 2.0
    assert distance * (1 - 1e-6) <= stop.s[-1] - 0.1 <= distance * 1.02
    assert stop.motion_time == pytest.approx(0.9 / 2.0, rel=1e-3)
    assert stop.check_result.within_limits and stop.sd[-1] == 0.0
