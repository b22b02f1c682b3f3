"""Joint position limits (issue 14): read from URDF and robot files, checked on every path
before planning, and a waypoint spline that stays inside them.

The Panda waypoints are those of issue 13; tests/data/panda_arm.urdf carries the Panda's
<limit> tags. Every excess is re-measured here by sampling the path densely (1e-5 in s), not
read from the code under test.
"""

from __future__ import annotations

import re
from pathlib import Path as FsPath

import casadi as ca
import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi.errors import ModelFileError, PathError
from spctom_casadi.model.files import model_file
from spctom_casadi.model.joint_path import waypoint_path

DATA = FsPath(__file__).parent / "data"
PANDA_WAYPOINTS = np.array(
    [
        [0.714, -0.73, -2.394, -2.877, 1.634, 2.736, 0.556],
        [1.197, 0.138, 2.269, -0.717, -2.593, 2.578, -2.432],
        [1.198, -1.029, 1.894, -1.459, -1.045, 1.342, -2.46],
        [-1.959, 0.541, 0.768, -1.259, -0.607, 2.976, 2.508],
        [0.968, 0.477, 0.983, -1.871, -1.903, 2.192, 0.132],
    ]
)
FINE = np.linspace(0.0, 1.0, 100001)


@pytest.fixture(scope="module")
def panda():
    return sc.load_robot(DATA / "panda_arm.urdf")


def _samples(path, s=FINE) -> np.ndarray:
    return np.asarray(path.joints.map(s.size)(s)).T


def _excess(q, limits) -> np.ndarray:
    """Largest excess over the limits per joint (<= 0: inside)."""
    return np.maximum(q - limits.upper, limits.lower - q).max(axis=0)


def test_natural_spline_leaving_the_limits_is_refused(panda):
    path = waypoint_path("panda", PANDA_WAYPOINTS)
    excess = _excess(_samples(path), panda.limits)
    # issue 13/14: joints 5 and 6 leave their limits between the waypoints, by up to 0.41 rad
    assert excess[4] > 0.4 and excess[5] > 0.3 and np.all(excess[[0, 1, 2, 3, 6]] < 0)
    with pytest.raises(PathError, match="joint 'panda_joint5'.*lower limit -2.8973") as err:
        sc.PathDynamics(panda, path)
    said = float(re.search(r"by ([0-9.]+)", str(err.value)).group(1))
    s_said = float(re.search(r"s = ([0-9.]+)", str(err.value)).group(1))
    # the check's grid is 1e-4 in s: near the extremum q is flat, the excess within 1e-4 rad
    assert abs(said - excess[4]) < 1e-4
    q_there = _samples(path, np.array([s_said]))[0, 4]
    assert abs((panda.limits.lower[4] - q_there) - excess[4]) < 1e-4


def test_position_check_opt_out(tmp_path):
    # the planar arm of tests/data with a narrow range on joint 2: cheap to build twice
    text = (DATA / "planar2.urdf").read_text()
    narrow = text.replace(
        '<joint name="j2" type="continuous">', '<joint name="j2" type="revolute">'
    ).replace('<limit effort="25"', '<limit lower="-0.5" upper="0.5" effort="25"')
    file = tmp_path / "narrow.urdf"
    file.write_text(narrow)
    robot = sc.load_robot(file)
    assert robot.limits.upper[1] == 0.5
    path = waypoint_path("sweep", [[0.0, 0.0], [0.3, 0.8]])
    with pytest.raises(PathError, match="joint 'j2'.*s = 1.0000.*upper limit 0.5000 by 0.3"):
        sc.PathDynamics(robot, path)
    dyn = sc.PathDynamics(robot, path, check_position_limits=False)
    assert dyn.evaluate([1.0]).q[0, 1] == pytest.approx(0.8)


def test_limit_respecting_spline_stays_inside_on_the_panda(panda):
    natural = waypoint_path("panda", PANDA_WAYPOINTS)
    inside = waypoint_path("panda", PANDA_WAYPOINTS, position_limits=panda.limits)
    q = _samples(inside)
    assert np.all(_excess(q, panda.limits) <= 0)  # 100001 samples, independent of the roots
    knots = inside.knots
    np.testing.assert_allclose(_samples(inside, knots), PANDA_WAYPOINTS, atol=1e-12)
    # the intervals where the natural spline is inside keep its shape (here: after knot 1)
    later = FINE[knots[2] <= FINE]
    np.testing.assert_allclose(_samples(inside, later), _samples(natural, later), atol=1e-9)
    sc.PathDynamics(panda, inside)  # the default check passes


def test_limit_respecting_spline_is_c3():
    """q, q', q'', q''' continuous at the knots, the jerk coefficients' need: the one-sided
    values at knot -+ 1e-9 agree to what the next derivative (bounded) can move in 1e-9."""
    limits = (np.full(7, -2.8973), np.full(7, 2.8973))
    path = waypoint_path("c3", PANDA_WAYPOINTS[:, [0, 1, 2, 3, 4, 4, 6]], position_limits=limits)
    assert path.info["shrunk_knots"]  # the limits were active
    s = ca.SX.sym("s")
    d = [path.q(s)]
    for _ in range(4):
        d.append(ca.jacobian(d[-1], s))
    f = ca.Function("d", [s], d)
    eps = 1e-9
    for knot in path.knots[1:-1]:
        left, right = f(knot - eps), f(knot + eps)
        for k in range(4):
            jump = np.abs(np.asarray(left[k]) - np.asarray(right[k])).max()
            slope = max(np.abs(np.asarray(x[k + 1])).max() for x in (left, right))
            assert jump <= 2 * eps * slope * 1.01 + 1e-12, (knot, k, jump)


def test_waypoint_outside_the_limits_is_an_error(panda):
    wp = PANDA_WAYPOINTS.copy()
    wp[2, 5] = 3.9  # joint 6's upper limit is 3.7525
    with pytest.raises(ValueError, match="waypoint 2 is outside the position limits of joint 6"):
        waypoint_path("out", wp, position_limits=panda.limits)


def test_robot_file_position_limits(tmp_path):
    text = model_file("robots", "elbow").read_text()
    file = tmp_path / "elbow_limited.toml"
    file.write_text(text + "\n[limits]\nposition = [[-3, 3], [-3, 3], [-0.5, 0.5]]\n")
    robot = sc.load_robot(file)
    np.testing.assert_array_equal(robot.limits.lower, [-3, -3, -0.5])
    # the parabolic path is elbow up with q3 down to about -2.5 rad: refused, naming 'elbow'
    with pytest.raises(PathError, match="joint 'elbow'.*lower limit -0.5000"):
        sc.PathDynamics(robot, sc.load_path("parabolic"))
    file.write_text(text + "\n[limits]\nposition = [[-3, 3], [-3, 3]]\n")
    with pytest.raises(ModelFileError, match="one \\[lower, upper\\] pair per joint"):
        sc.load_robot(file)


def test_waypoint_on_its_limit_needs_the_smoothstep():
    """A waypoint on the limit that the natural spline crosses with nonzero slope: only
    zero derivatives there (the smoothstep pieces) keep the path inside."""
    wp = np.array([[0.0, 0.0], [0.5, 0.3], [1.0, 0.6], [0.2, 0.9]])
    path = waypoint_path("edge", wp, position_limits=([-1, -1], [1.0, 1.0]))
    q = _samples(path)
    assert q[:, 0].max() <= 1.0 + 1e-12  # the tolerance of the exact extreme search
    i = np.argmin(np.abs(FINE - path.knots[2]))
    assert q[i, 0] == pytest.approx(1.0, abs=1e-12)
