"""The vertex rows between the check points (spctom_casadi/solvers/intervals.py, issue 13's
seventh round): what they promise about the parabola through an interval's samples, and
that a plan with them breaks its limits between the check points far less than one with
plain samples, so that it needs no back-off re-solve."""

import casadi as ca
import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi.solvers import intervals, transcription
from spctom_casadi.solvers.certify import TOLERANCE
from spctom_casadi.solvers.quintic import stretch_to_limits
from spctom_casadi.solvers.transcription import SAME_OPTIMUM, Transcription

EPS = intervals.VERTEX_EPSILON
T = np.linspace(0.0, 1.0, 4001)


def _parabolas(count: int):
    """Parabolas z(t) = p - k (t - t_v)^2 of every curvature (either sign), vertex position
    (inside and outside [0, 1]) and peak near a normalized limit of 1."""
    rng = np.random.default_rng(11)
    for _ in range(count):
        k = rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-4, 0.5)
        p, t_v = rng.uniform(0.9, 1.1), rng.uniform(-0.5, 1.5)
        yield lambda t, p=p, k=k, t_v=t_v: p - k * (t - t_v) ** 2


def _vertex_row(z0: float, zm: float, z1: float) -> float:
    return float(intervals.vertex_rows([ca.DM(z0), ca.DM(zm), ca.DM(z1)])[1])


def test_a_parabola_within_its_rows_stays_within_the_vertex_bound():
    # The promise of intervals.vertex_rows: if the rows at an interval's start and end and its
    # vertex row are within [-1, 1], the parabola through the three samples is within
    # 1 + eps / 4 + c^2 / (1 + c) (c the vertex row's own term) everywhere on the interval.
    # Checked against the parabola's maximum on 4001 points; the plain samples promise
    # nothing of the kind (the second assertion: the bound is not vacuous).
    vertex_worst, sample_worst = 0.0, 0.0
    for z in _parabolas(20000):
        z0, zm, z1 = z(0.0), z(0.5), z(1.0)
        peak = np.abs(z(T)).max()
        c = (np.hypot(z1 - z0, EPS) - EPS) / 4
        if max(abs(z0), abs(_vertex_row(z0, zm, z1)), abs(z1)) <= 1.0:
            vertex_worst = max(vertex_worst, peak - (1 + EPS / 4 + c**2 / (1 + c)))
        if max(abs(z0), abs(zm), abs(z1)) <= 1.0:
            sample_worst = max(sample_worst, peak - (1 + EPS / 4 + c**2 / (1 + c)))
    assert vertex_worst <= 1e-9  # 4001 points resolve a parabola's peak to ~1e-8 of k
    assert sample_worst > 0.02  # a parabola can peak k / 16 above its samples


def test_the_vertex_row_is_the_sample_on_a_flat_row():
    # where a limit is active along an arc the three samples are equal (beta = 0): the row is
    # the sample itself, so the vertex rows cost an active arc nothing
    assert _vertex_row(0.99, 1.0, 0.99) == pytest.approx(1.0, abs=1e-16)
    assert _vertex_row(-0.3, -1.0, -0.3) == -1.0


@pytest.fixture(scope="module")
def first_plans(pd_parabolic):
    """The elbow default's first solve (N = 200) with each form of the rows between the check
    points: a tolerance of 2 % keeps the local back-off from re-solving, so the plan is
    Ipopt's own answer to the NLP."""
    limits = sc.load_limits("elbow", "medium")
    guess = stretch_to_limits(pd_parabolic, limits)
    plans = {}
    for between in intervals.BETWEEN:
        tr = Transcription(pd_parabolic, 200, limits=limits, compile=False, between=between)
        plans[between] = tr.solve(limits, guess, tolerance=0.02)
    return plans


def test_the_vertex_rows_keep_the_plan_within_its_limits_between_the_check_points(first_plans):
    # The samples' plan rides the torque rate's limit at the check points and breaks it in
    # between (1.25 % measured on interval 139: a back-off re-solve follows by default); the
    # vertex rows' plan stays within the parabola bound eps / 4 (the non-parabolic remainder
    # measured at ~1e-3 of the excess), below the certificate's tolerance of 0.1 %.
    worst = {b: plan.check(per_interval=32).worst for b, plan in first_plans.items()}
    assert worst["vertex"] <= 1 + EPS / 4
    assert worst["samples"] > 1 + EPS / 4
    assert worst["vertex"] <= 1 + TOLERANCE


def test_the_vertex_rows_cost_no_motion_time(first_plans):
    # Exact on flat arcs and at a peak on the midpoint, the vertex rows give up less than the
    # back-off the samples' plan needs: the default's certified T at N = 200 is within 0.1 %
    # of the mesh-converged optimum (issue 13's target; T_inf = 2.447116 s, the Richardson
    # limit of N = 400 ... 1600, benchmarks/bench_speed_results.md), as the samples' is.
    assert first_plans["vertex"].motion_time <= 2.447116 * (1 + 1e-3)
    assert first_plans["vertex"].motion_time >= 2.447116 * (1 - 1e-4)  # a coarse grid is not faster


def test_the_vertex_rows_are_the_default_with_one_check_point_only(pd_parabolic):
    # with none there is nothing between the samples to bound; with two or more the denser
    # samples bound the bulges themselves (Transcription's docstring has the measurements)
    limits = sc.load_limits("elbow", "medium")
    forms = {k: Transcription(pd_parabolic, 8, k, limits=limits).between for k in (0, 1, 2, 3)}
    assert forms == {0: "samples", 1: "vertex", 2: "samples", 3: "samples"}


def test_an_unknown_form_of_the_rows_is_refused(pd_parabolic):
    with pytest.raises(ValueError, match="between must be one of"):
        Transcription(pd_parabolic, 20, limits=sc.load_limits("elbow", "medium"), between="max")


# The state rows (joint velocity, tool speed: functions of s and sd alone) are bounded between
# the check points by the hull of the cubic Hermite through their values and rates at the
# points (intervals.hull_rows), not by the vertex rows.
HULL = intervals.HULL_EPSILON


def _hull_row(z: float, change: float) -> float:
    state = np.array([0])
    return float(intervals.hull_rows(ca.DM(z), ca.DM(z), ca.DM(change), state))


def test_a_cubic_within_its_hull_rows_stays_within_the_hull_bound():
    # The promise of intervals.hull_rows: if the hull rows at both ends of a stretch between
    # check points are within [-1, 1], the cubic Hermite through the ends' values z and
    # changes D (rate x time between the points) stays within 1 + eps / 3 + c^2 / (1 + c)
    # (c the larger row term): its Bezier points z0 + D0 / 3 and z1 - D1 / 3 are, and a
    # cubic lies in the hull of its Bezier points. Checked on 20000 random cubics against
    # their maximum on 4001 points; the plain samples promise nothing of the kind.
    rng = np.random.default_rng(5)
    hull_worst, sample_worst = 0.0, 0.0
    for _ in range(20000):
        z0, z1 = rng.uniform(-1.05, 1.05, 2)
        d0, d1 = rng.choice([-1.0, 1.0], 2) * 10 ** rng.uniform(-4, 0, 2)
        cubic = (
            (2 * T**3 - 3 * T**2 + 1) * z0
            + (T**3 - 2 * T**2 + T) * d0
            + (3 * T**2 - 2 * T**3) * z1
            + (T**3 - T**2) * d1
        )
        c = max((np.hypot(d, HULL) - HULL) / 3 for d in (d0, d1))
        excess = np.abs(cubic).max() - (1 + HULL / 3 + c**2 / (1 + c))
        if max(abs(_hull_row(z0, d0)), abs(_hull_row(z1, d1))) <= 1.0:
            hull_worst = max(hull_worst, excess)
        if max(abs(z0), abs(z1)) <= 1.0:
            sample_worst = max(sample_worst, excess)
    assert hull_worst <= 1e-9  # 4001 points resolve a cubic's peak to ~1e-8 of its slopes
    assert sample_worst > 0.02  # a cubic can peak |D| / 4 above its end values


def test_the_hull_row_is_the_sample_where_the_row_is_flat():
    # where a state row rides its limit (a velocity arc) its rate is zero: the row costs nothing
    assert _hull_row(1.0, 0.0) == 1.0
    assert _hull_row(-0.7, 0.0) == -0.7


def test_the_state_row_slopes_are_dq_ds(arm_dynamics):
    # constraints.state_row_slopes against central differences of Q(s) = q'^2 (the joint
    # velocity rows) and |r'|^2 (tool speed) on the exact coefficients: the differences' error
    # is ~ delta^2 Q''' / 6, below 1e-6 of Q's scale at delta = 1e-5
    from spctom_casadi.problem.constraints import second_order, state_row_slopes, state_rows

    _, dyn = arm_dynamics
    limits = dyn.robot.limits.planning_limits().with_tool_speed(1.0)
    s, delta = np.linspace(0.05, 0.95, 7), 1e-5
    Q = [second_order(dyn.evaluate(x), limits).coeffs[1] for x in (s - delta, s + delta)]
    rows = state_rows(limits)
    assert rows.size == dyn.n + 1  # n joint velocity rows and the tool speed row
    slopes = state_row_slopes(dyn.evaluate(s), limits)
    fd = (Q[1] - Q[0]) / (2 * delta)
    scale = np.abs(second_order(dyn.evaluate(s), limits).coeffs[1]).max(axis=0)
    np.testing.assert_allclose(slopes[:, rows], fd[:, rows], atol=1e-6 * scale[rows].max())
    others = np.setdiff1d(np.arange(slopes.shape[1]), rows)
    assert np.all(slopes[:, others] == 0)


@pytest.fixture(scope="module")
def arm_first_plans(arm_dynamics):
    """The test UR5 / Panda on issue 13's paths with the benchmark's limits (URDF efforts and
    velocities, torque rates of 10 x effort per second): the first solve (N = 200, a 2 %
    tolerance keeps the local back-off from re-solving) with the hull rows for the joint
    velocities, and with the vertex rows instead (no state rows)."""
    _, dyn = arm_dynamics
    torque = dyn.robot.limits.planning_limits()
    limits = sc.Limits(
        torque.torque_min,
        torque.torque_max,
        -10 * torque.torque_max,
        10 * torque.torque_max,
        velocity_max=torque.velocity_max,
    )
    guess = stretch_to_limits(dyn, limits)
    tr = Transcription(dyn, 200, limits=limits, compile=False)
    plans = {"hull": tr.solve(limits, guess, tolerance=0.02)}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(transcription, "state_rows", lambda _limits: intervals.NO_STATE_ROWS)
        tr = Transcription(dyn, 200, limits=limits, compile=False)
    plans["vertex"] = tr.solve(limits, guess, tolerance=0.02)
    # and certified, with the local back-off re-solves it needs
    plans["vertex certified"] = tr.solve(limits, guess)
    return plans


def _velocity_worst(plan) -> float:
    return plan.check(per_interval=32).ratios["joint_velocity"]


def test_the_hull_rows_keep_the_joint_velocities_within_their_limits(arm_first_plans):
    # Measured (docs/speed.md, eighth round): with vertex rows the first solve's joint
    # velocities bulge over their limits between the check points by 0.31 % (UR5) and 0.15 %
    # (Panda), so each needed a back-off re-solve; with the hull rows the plan stays within
    # the hull bound eps / 3 and within the certificate's tolerance of 0.1 %, where the
    # cubic Hermite's own error is ~3e-5.
    assert _velocity_worst(arm_first_plans["hull"]) <= 1 + TOLERANCE
    assert _velocity_worst(arm_first_plans["vertex"]) > 1 + TOLERANCE


def test_the_hull_rows_cost_no_motion_time(arm_first_plans):
    # the back-off the vertex rows' plan needs costs more than the hull rows' conservatism
    # (measured: T -1.8e-5 UR5, -2.8e-5 Panda): the hull plan, certified as it is, is not
    # slower than the vertex rows' certified plan, to the two solves' agreement
    # (transcription.SAME_OPTIMUM)
    hull, vertex = arm_first_plans["hull"], arm_first_plans["vertex certified"]
    assert hull.certified().motion_time <= vertex.motion_time * (1 + SAME_OPTIMUM)
