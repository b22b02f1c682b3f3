"""Tool-speed limits (issue 14): one second-order row |r'(s)| sd <= v per path, in the PCTOM,
the transcription and the certificate.

Independent check: the tool point from forward kinematics of the resampled joint motion (the
robot's tool frame times the tool offset), its speed by central differences in time.
"""

from __future__ import annotations

from pathlib import Path as FsPath

import casadi as ca
import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi import solvers
from spctom_casadi.model.files import load_joint_limits
from spctom_casadi.model.joint_path import waypoint_path
from spctom_casadi.model.pose_path import PosePath, constant_orientation, pose_ik_path, tool_offset

DATA = FsPath(__file__).parent / "data"
Q0 = np.array([0.0, -1.6, 1.2, -1.2, -1.5, 0.0])
OFFSET = tool_offset([0.0, 0.0, 0.15])
SPEED = 0.4  # [m/s]: well below what the torque limits allow on this 0.35 m line


@pytest.fixture(scope="module")
def ur5():
    return sc.load_robot(DATA / "ur5.urdf")


@pytest.fixture(scope="module")
def weld(ur5):
    T0 = np.asarray(ur5.pose(Q0)) @ OFFSET
    line = sc.Path("line", lambda s: ca.DM(T0[:3, 3]) + s * ca.DM([0.0, 0.3, -0.18]))
    path = PosePath("weld", line, constant_orientation(T0[:3, :3]), OFFSET)
    return sc.PathDynamics(ur5, pose_ik_path(ur5, path, Q0))


def _tool_points(ur5, traj, rate: float) -> np.ndarray:
    """The tool point by forward kinematics of the joint motion resampled at ``rate``."""
    q = traj.resample(rate).q
    return np.array([(np.asarray(ur5.pose(qi)) @ OFFSET)[:3, 3] for qi in q])


def _plan(ur5, weld, method: str, tool_limit):
    """The weld line planned within the URDF's efforts, torque rates of 10 x effort per
    second, and ``tool_limit`` applied to those limits."""
    torque = ur5.limits.effort
    limits = tool_limit(sc.Limits.symmetric(torque, 10 * torque))
    options = {"intervals": 100} if method == "ipopt" else {}
    return solvers.solve(method, weld, limits, **options)


def _measured_speed(ur5, traj, rate=5000.0):
    p = _tool_points(ur5, traj, rate)
    return np.linalg.norm(np.gradient(p, 1.0 / rate, axis=0), axis=1)


@pytest.mark.parametrize("method", ["pctom", "ipopt"])
def test_planned_tool_speed_within_the_limit(ur5, weld, method):
    traj = _plan(ur5, weld, method, lambda lim: lim.with_tool_speed(SPEED))
    speed = _measured_speed(ur5, traj)
    # the certificate's 0.1 %, plus the central differences' O(dt^2) error (dt = 0.2 ms: 1e-6)
    assert speed.max() <= SPEED * 1.001 + 1e-5
    assert speed.max() >= 0.99 * SPEED  # the limit is active on this line
    # the certificate measures the same speed (its dense grid vs 5 kHz samples: within 0.2 %)
    assert traj.check_result.ratios["tool_speed"] == pytest.approx(speed.max() / SPEED, abs=2e-3)
    # the line is 0.35 m long: at most SPEED on it takes at least 0.35 / SPEED
    assert traj.motion_time >= np.linalg.norm([0.0, 0.3, -0.18]) / SPEED


def test_tool_speed_needs_a_tool_point():
    robot = sc.Robot("no fk", 2, lambda q: ca.SX.eye(2), lambda q: ca.SX.zeros(2))
    dyn = sc.PathDynamics(robot, waypoint_path("line", [[0.0, 0.0], [1.0, 1.0]]))
    limits = sc.Limits.symmetric([1.0, 1.0]).with_tool_speed(0.1)
    with pytest.raises(ValueError, match="no tool point"):
        solvers.solve("pctom", dyn, limits)


def test_tool_speed_in_the_limits_file(tmp_path, ur5):
    file = tmp_path / "lim.toml"
    file.write_text("tool_speed = 0.25\n[default]\ntorque_rate = 100\n")
    assert load_joint_limits(file, ur5).tool_speed_max == 0.25
    file.write_text("tool_speed = -1\n")
    with pytest.raises(sc.ModelFileError, match="lim.toml, line 1: .*tool_speed_max must be"):
        load_joint_limits(file, ur5)


ACCELERATION = 1.0  # [m/s^2] per axis: well below what the torque limits allow on this line


def _measured_acceleration(ur5, traj, rate=5000.0):
    """The tool point's acceleration per axis, second central differences of FK in time."""
    p = _tool_points(ur5, traj, rate)
    return (p[2:] - 2 * p[1:-1] + p[:-2]) * rate**2


@pytest.mark.parametrize("method", ["pctom", "ipopt"])
def test_planned_tool_acceleration_within_the_limit(ur5, weld, method):
    traj = _plan(ur5, weld, method, lambda lim: lim.with_tool_acceleration(ACCELERATION))
    worst = np.abs(_measured_acceleration(ur5, traj)).max()
    # the certificate's 0.1 %; a second difference over 2 steps of 0.2 ms is a mean of the
    # acceleration over them, so it never exceeds the worst value (round-off: 1e-16 m / dt^2
    # = 3e-9 m/s^2)
    assert worst <= ACCELERATION * 1.001 + 1e-8
    assert worst >= 0.99 * ACCELERATION  # the limit is active on this line
    # the certificate's own figure agrees with the measured one
    assert traj.check_result.ratios["tool_acceleration"] == pytest.approx(
        worst / ACCELERATION, abs=1e-2
    )
    # rest to rest along 0.35 m with |a| <= ACCELERATION on the line's main axis (y: 0.3 m of
    # it): at least the bang-bang time 2 sqrt(0.3 / a) of that axis
    assert traj.motion_time >= 2 * np.sqrt(0.3 / ACCELERATION) * (1 - 1e-3)
