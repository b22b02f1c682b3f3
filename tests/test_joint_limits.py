"""Joint velocity, acceleration and jerk limits (issue 8) in the PCTOM, the velocity limit
curves, the transcription and the dense check."""

import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi.problem import curves
from spctom_casadi.solvers.pctom import solve_pctom
from spctom_casadi.solvers.transcription import solve_ipopt


@pytest.fixture(scope="module")
def parabolic():
    return sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("parabolic"))


def test_velocity_rows_cap_the_vlc_at_v_over_dq(parabolic):
    torque = sc.load_limits("elbow")
    v = np.array([1.0, 2.0, 3.0])
    co = parabolic.evaluate(np.linspace(0, 1, 401))
    both = curves.sd_max_T(co, torque.with_joint_limits(velocity=v))
    # independent: |q'_i sd| <= v_i  <=>  sd <= v_i / |q'_i|, on top of the torque VLC
    with np.errstate(divide="ignore"):
        cap = np.min(v / np.abs(co.dq), axis=1)
    assert np.allclose(both, np.fmin(curves.sd_max_T(co, torque), cap), rtol=1e-9)


def test_pctom_with_joint_velocity_and_acceleration_limits(parabolic):
    torque = sc.load_limits("elbow")
    free = solve_pctom(parabolic, torque, intervals=500)
    peak_qd = np.abs(free.dense().qd).max(axis=0)
    limited = torque.with_joint_limits(velocity=0.6 * peak_qd, acceleration=[20, 20, 20])
    traj = solve_pctom(parabolic, limited, intervals=500)
    c = traj.check(per_interval=16)
    # within 0.1% on the dense resampling, and the velocity bound is active (ratio ~ 1)
    assert c.ratios["joint_velocity"] <= 1.001 and c.ratios["joint_acceleration"] <= 1.001
    assert c.ratios["joint_velocity"] >= 0.99
    assert traj.motion_time > free.motion_time


def test_ipopt_with_joint_jerk_limits(parabolic):
    medium = sc.load_limits("elbow", "medium")
    free = solve_ipopt(parabolic, medium, intervals=80)
    peak = np.abs(free.dense().qddd).max(axis=0)
    traj = solve_ipopt(parabolic, medium.with_joint_limits(jerk=0.5 * peak), intervals=80)
    c = traj.check(per_interval=16)
    assert c.ratios["joint_jerk"] <= 1.001 and c.ratios["torque_rate"] <= 1.001
    assert c.ratios["joint_jerk"] >= 0.99  # the halved joint jerk is binding
    assert traj.motion_time > free.motion_time


def test_limits_file_with_joint_limits(tmp_path):
    f = tmp_path / "arm.toml"
    f.write_text(
        "torque = [140, 140, 50]\nvelocity = [2, 2, 3]\nacceleration = [9, 9, 9]\n"
        "[jerk]\nfast = [500, 500, 100]\n"
    )
    lim = sc.load_limits(f, "fast")
    assert lim.velocity_max.tolist() == [2, 2, 3] and lim.acceleration_max.tolist() == [9] * 3
    f.write_text("torque = [140, 140, 50]\nvelocity = [2, -2, 3]\n")
    with pytest.raises(sc.ModelFileError, match="velocity_max"):
        sc.load_limits(f)


def test_a_joint_without_a_velocity_limit_drops_no_other_joints_limit(tmp_path):
    # A URDF joint with velocity="0" once removed every joint's velocity limit (the UR5 then
    # ran shoulder_pan at 7.46 rad/s against 3.15). Decision (joint_limits.planning_limits):
    # such a URDF's own limits are refused, naming the joint; a limits file gives the joint
    # its limit, and then every joint keeps its own (checked on the plan's resampling).
    from pathlib import Path

    from spctom_casadi.model.files import load_joint_limits
    from spctom_casadi.model.joint_path import waypoint_path

    text = (Path(__file__).parent / "data" / "ur5.urdf").read_text()
    first = 'effort="150.0" velocity="3.15"'
    assert first in text
    urdf = tmp_path / "ur5.urdf"
    urdf.write_text(text.replace(first, 'effort="150.0" velocity="0"', 1))
    robot = sc.load_robot(urdf, tip_link="tool0")
    with pytest.raises(ValueError, match="'shoulder_pan_joint' has no positive velocity"):
        robot.limits.planning_limits()
    (tmp_path / "limits.toml").write_text("[joints.shoulder_pan_joint]\nvelocity = 1.0\n")
    limits = load_joint_limits(tmp_path / "limits.toml", robot)
    expect = np.r_[1.0, 3.15, 3.15, 3.2, 3.2, 3.2]  # the file's, then the URDF's
    assert np.array_equal(limits.velocity_max, expect)
    path = waypoint_path(
        "sweep", [[-1.5, -1.0, 1.0, -1.0, 1.0, 0.0], [1.5, -2.0, 2.0, 1.0, -1.0, 2.0]]
    )
    plan = solve_pctom(sc.PathDynamics(robot, path), limits, intervals=300)
    qd = np.abs(plan.resample(2000.0).qd).max(axis=0)
    # within the certificate's 0.1 % on every joint; the pan joint rides its 1 rad/s
    assert np.all(qd <= expect * (1 + 1e-3)) and qd[0] > 0.99
