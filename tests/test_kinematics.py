"""Kinematics: FK against hand derivations, the IK along the paths, the branch crossing of the
circular path at the workspace boundary (docs/method.md#elbow-manipulator), singular paths."""

from __future__ import annotations

import re

import casadi as ca
import numpy as np
import pytest
from conftest import DENSE

from spctom_casadi import Path, PathDynamics, PathError
from spctom_casadi.model.branches import patch_radius

EPS = np.finfo(float).eps
RNG = np.random.default_rng(7)
S_STAR = (np.pi - 0.4) / 5.5  # theta = 5.5 s + 0.4 = pi: the circle's far point, full stretch
K = np.sqrt(2.21 / 2.25)


def _random_poses(m: int) -> np.ndarray:
    """Poses away from the singular ones (q3 = 0 or pi stretched/folded)."""
    q3 = RNG.uniform(0.3, 2.8, m) * RNG.choice([-1, 1], m)
    return np.column_stack([RNG.uniform(-3, 3, m), RNG.uniform(-1.2, 1.2, m), q3])


def test_elbow_fk_by_hand(elbow):
    """docs/method.md#models: x = c1 (l2 c2 + l3 c23), y = s1 (...), z = 0.1 + l2 s2 + l3 s23."""
    for q1, q2, q3 in _random_poses(30):
        reach = 0.75 * np.cos(q2) + 0.75 * np.cos(q2 + q3)
        hand = [
            np.cos(q1) * reach,
            np.sin(q1) * reach,
            0.1 + 0.75 * np.sin(q2) + 0.75 * np.sin(q2 + q3),
        ]
        # roundoff of a product of 3 transforms with entries <= 1.5: ~1e-15
        np.testing.assert_allclose(
            np.asarray(elbow.position([q1, q2, q3])).ravel(), hand, rtol=0, atol=1e-13
        )


def test_scorbot_fk_by_hand(scorbot):
    """Derived by hand from Table 4.8: frame 1 sits at (0.05 c1, 0.05 s1, 0.3585) with axes
    x1 = (c1, s1, 0), y1 = (0, 0, -1) (alpha1 = -pi/2), z1 = (-s1, c1, 0); in frame 1 the
    wrist is at (0.3 c2 + 0.25 c23, 0.3 s2 + 0.25 s23, d2 = -0.037)."""
    for q1, q2, q3 in _random_poses(30):
        planar = 0.05 + 0.3 * np.cos(q2) + 0.25 * np.cos(q2 + q3)
        hand = [
            np.cos(q1) * planar + 0.037 * np.sin(q1),
            np.sin(q1) * planar - 0.037 * np.cos(q1),
            0.3585 - 0.3 * np.sin(q2) - 0.25 * np.sin(q2 + q3),
        ]
        np.testing.assert_allclose(
            np.asarray(scorbot.position([q1, q2, q3])).ravel(), hand, rtol=0, atol=1e-13
        )


@pytest.mark.parametrize("name", ["elbow", "scorbot"])
@pytest.mark.parametrize("branch", ["up", "down"])
def test_closed_form_ik_reaches_random_points(name, branch, robots):
    robot = robots[name]
    sign = robot.elbow.branch_sign(branch)
    for q in _random_poses(30):
        r = np.asarray(robot.position(q)).ravel()
        qb = np.asarray(robot.elbow.solve(r, branch)).ravel()
        # atan2 / sqrt of well-conditioned poses (|q3| >= 0.3 from the singularities): ~1e-15
        np.testing.assert_allclose(np.asarray(robot.position(qb)).ravel(), r, atol=1e-12)
        assert np.sign(qb[2]) == sign


def test_ik_round_trip_along_paths(case, robots, paths, dense_coefficients):
    robot_name, path_name, _ = case
    robot, path = robots[robot_name], paths[path_name]
    q = dense_coefficients[path_name].q
    fk = np.asarray(robot.fk_fun.map(q.shape[0])(q.T)).T
    r = np.asarray(path.r(DENSE.reshape(1, -1))).T
    # Measured 4e-16; the Taylor patch at the circle's touch is exact to 1e-14 relative
    # (branches.py), so 1e-12 m is a safe roundoff bound that still catches any IK error.
    np.testing.assert_allclose(fk, r, rtol=0, atol=1e-12)


def test_branches_chosen(dense_coefficients):
    q3 = {p: co.q[:, 2] for p, co in dense_coefficients.items()}
    assert np.all(q3["parabolic"] < 0)  # elbow up on the elbow robot: q3 < 0
    assert np.all(q3["line"] > 0)  # front, elbow up on the SCORBOT: q3 > 0
    before, after = DENSE < S_STAR - 1e-6, DENSE > S_STAR + 1e-6
    assert np.all(q3["circular"][before] < 0) and np.all(q3["circular"][after] > 0)


def test_joint_path_is_continuous(case, dense_coefficients):
    """No jump between dense samples: each step of q is the trapezoid of q' to O(ds^3)."""
    _, path_name, _ = case
    co = dense_coefficients[path_name]
    ds = DENSE[1] - DENSE[0]
    step = np.diff(co.q, axis=0)
    trapezoid = ds * (co.dq[1:] + co.dq[:-1]) / 2
    # trapezoid rule error ds^3/12 |q'''| (10% margin: q''' sampled), plus roundoff of q ~1e-15
    bound = 1.1 * ds**3 / 12 * np.max(np.abs(co.dddq), axis=0) + 1e-13
    assert np.all(np.abs(step - trapezoid) <= bound)


def test_circular_touch_location(pd_circular):
    assert len(pd_circular.touches) == 1
    # Newton on h'(s) = 0 with exact AD derivatives converges to roundoff (~1e-16)
    assert abs(pd_circular.touches[0].s - S_STAR) < 1e-12
    assert abs(S_STAR - 0.4985) < 5e-5  # the 4-digit value of docs/method.md#elbow-manipulator


@pytest.fixture(scope="module")
def closed_form_q3():
    """q3 = -2 asin(sqrt(2.21/2.25) cos(theta/2)) and its s-derivatives by AD (independent of
    the package: law of cosines on |p|^2 = 1.145 - 1.105 cos theta in the shoulder plane)."""
    s = ca.SX.sym("s")
    q3 = -2 * ca.asin(K * ca.cos((5.5 * s + 0.4) / 2))
    d1 = ca.jacobian(q3, s)
    d2 = ca.jacobian(d1, s)
    d3 = ca.jacobian(d2, s)
    f = ca.Function("q3", [s], [q3, d1, d2, d3])
    return lambda grid: np.asarray(f.map(grid.size)(grid)).reshape(4, -1)


def _touch_grid() -> np.ndarray:
    near = np.logspace(-12, -1, 45)
    return np.unique(
        np.concatenate(
            [
                np.linspace(0.3, 0.7, 2001),
                S_STAR + near,
                S_STAR - near,
                [S_STAR, S_STAR + 1e-9, S_STAR - 1e-9],
            ]
        )
    )


def test_circular_q3_matches_closed_form(pd_circular, closed_form_q3):
    grid = _touch_grid()
    co, ref = pd_circular.evaluate(grid), closed_form_q3(grid)
    radius = patch_radius(pd_circular.touches[0])
    dist = np.maximum(np.abs(grid - S_STAR), radius)
    for k, field in enumerate(("q", "dq", "ddq", "dddq")):
        err = np.abs(getattr(co, field)[:, 2] - ref[k])
        # Outside the Taylor patch q^(k) comes from sqrt(h), h ~ (s - s*)^2 computed with
        # absolute error ~eps: it loses ~eps / |s - s*|^(k+1) (branches.py); inside, the patch
        # is exact to 1e-14. Measured worst, at the patch edge: 1.2e-10 for q''' (bound 1.8e-9).
        tol = 50 * EPS / dist ** (k + 1)
        assert np.all(err <= tol), (field, err.max(), grid[err.argmax()] - S_STAR)
        print(f"\ncircular q3 {field}: max |err| vs closed form {err.max():.2e}")


def test_circular_smooth_across_touch(pd_circular):
    """q, q', q'' of every joint continuous across s* and across the patch edges."""
    radius = patch_radius(pd_circular.touches[0])
    for centre, eps in ((S_STAR, 1e-9), (S_STAR + radius, 1e-12), (S_STAR - radius, 1e-12)):
        left, right = pd_circular.at(centre - eps), pd_circular.at(centre + eps)
        for k, (field, nxt) in enumerate((("q", "dq"), ("dq", "ddq"), ("ddq", "dddq"))):
            jump = np.abs(getattr(right, field) - getattr(left, field))
            slope = np.maximum(np.abs(getattr(left, nxt)), np.abs(getattr(right, nxt)))
            # 2 eps |f'| of honest change, plus the sqrt-route error at the patch edge (above)
            tol = 2 * eps * 1.5 * slope + 2 * 50 * EPS / radius ** (k + 1)
            assert np.all(jump <= tol), (centre - S_STAR, field, jump)


def test_one_branch_ik_kinks_at_touch(elbow, paths, pd_circular):
    """Staying elbow up through s* folds q3 back: q3' jumps by ~2 * 5.45 (docs/method.md#models)."""
    s = ca.SX.sym("s")
    q3 = elbow.elbow.solve(paths["circular"].r(s), "up")[2]
    f = ca.Function("f", [s], [q3, ca.jacobian(q3, s)])
    d = 1e-3  # far enough from s* that sqrt(h) is accurate (h ~ 1e-6 >> eps)
    (q_l, dq_l), (q_r, dq_r) = ([float(v) for v in f(x)] for x in (S_STAR - d, S_STAR + d))
    assert q_l < 0 and q_r < 0  # it stays on the branch ...
    # ... so its slope flips: |q3'(s*)| = 5.5 K / sqrt(1 - 0) = 5.45 on each side
    assert dq_l > 5 and dq_r < -5
    smooth = pd_circular.evaluate([S_STAR - d, S_STAR + d]).dq[:, 2]
    assert abs(smooth[1] - smooth[0]) < 2 * d * 1.0  # 2 d |q3''|, |q3''| <= 0.23 here


def _s_in_message(message: str) -> float:
    return float(re.search(r"s = ([0-9.]+)", message).group(1))


def test_line_through_base_axis_off_grid_is_rejected(elbow):
    """Crossing x = y = 0 between check samples flips q1 by pi: the rate check must see it."""
    s0 = 0.123457 / 0.4  # the crossing, deliberately off every regular grid
    line = Path("axis", lambda s: ca.vertcat(0.4 * s - 0.123457, 0.1 * s - 0.123457 / 4, 0.5))
    with pytest.raises(PathError, match="blow up") as err:
        PathDynamics(elbow, line)
    assert abs(_s_in_message(str(err.value)) - s0) < 1e-3  # named within one check interval


def test_line_near_base_axis_is_rejected(elbow):
    """1e-4 m from the axis, q1' peaks at ~|v| / 1e-4 ~ 4e3 > the 1e3 default bound."""
    line = Path("near", lambda s: ca.vertcat(0.4 * s - 0.2, 0.1 * s - 0.05 + 1e-4, 0.5))
    with pytest.raises(PathError, match="blow up") as err:
        PathDynamics(elbow, line)
    assert abs(_s_in_message(str(err.value)) - 0.5) < 1e-3


def test_path_reaching_boundary_transversally_is_rejected(elbow):
    """Ending at full stretch (x = 1.5 at s = 1, h' != 0): q3' ~ h' / sqrt(h) is infinite."""
    line = Path("stretch", lambda s: ca.vertcat(0.5 + 1.0 * s, 0.0, 0.1))
    with pytest.raises(PathError, match="blow up") as err:
        PathDynamics(elbow, line)
    assert _s_in_message(str(err.value)) == pytest.approx(1.0, abs=1e-3)


def test_path_crossing_boundary_transversally_is_out_of_reach(elbow):
    line = Path("cross", lambda s: ca.vertcat(1.0 + 1.0 * s, 0.0, 0.1))  # |p| = 1.5 at s = 0.5
    with pytest.raises(PathError, match="out of the robot's reach") as err:
        PathDynamics(elbow, line)
    lo, hi = map(float, re.search(r"\[([0-9.]+), ([0-9.]+)\]", str(err.value)).groups())
    assert abs(lo - 0.5) < 1e-3 and hi == 1.0  # to the 4001-point scan's resolution
