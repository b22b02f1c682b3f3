"""A user's own URDF arm (issue 14): joint-name limits files, path files for arms without a
closed-form IK, and the CLI's --tip, --limits-file and --no-position-limits.

Expected limits are the numbers written in the files here and in tests/data/ur5.urdf.
"""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi.cli import main
from spctom_casadi.errors import ModelFileError
from spctom_casadi.model.files import load_joint_limits, load_robot_path

DATA = FsPath(__file__).parent / "data"
UR5 = DATA / "ur5.urdf"
EFFORT = np.array([150.0, 150, 150, 28, 28, 28])  # ur5.urdf's <limit effort>
VELOCITY = np.array([3.15, 3.15, 3.15, 3.2, 3.2, 3.2])  # and velocity
WAYPOINTS = "[[0.0, -1.6, 1.2, -1.2, -1.5, 0.0], [0.5, -1.3, 1.0, -1.0, -1.2, 0.3]]"


@pytest.fixture(scope="module")
def ur5():
    return sc.load_robot(UR5)


def _write(tmp_path, name: str, text: str) -> FsPath:
    file = tmp_path / name
    file.write_text(text)
    return file


def test_joint_name_limits_with_urdf_defaults(tmp_path, ur5):
    file = _write(
        tmp_path,
        "lim.toml",
        'name = "weld"\n[default]\ntorque_rate = 300.0\nacceleration = 8\n'
        "[joints.shoulder_pan_joint]\ntorque_rate = 1500.0\n"
        "[joints.wrist_3_joint]\ntorque = 20.0\nvelocity = 1.5\n",
    )
    lim = load_joint_limits(file, ur5)
    assert lim.name == "weld"
    np.testing.assert_array_equal(lim.torque_max, [150, 150, 150, 28, 28, 20])
    np.testing.assert_array_equal(lim.torque_min, -lim.torque_max)
    np.testing.assert_array_equal(lim.jerk_max, [1500, 300, 300, 300, 300, 300])
    np.testing.assert_array_equal(lim.velocity_max, [3.15, 3.15, 3.15, 3.2, 3.2, 1.5])
    np.testing.assert_array_equal(lim.acceleration_max, np.full(6, 8.0))
    assert lim.joint_jerk_max is None  # not in the file, no model default


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[joints.wrist_9_joint]\ntorque = 1\n", r"line 1: no joint 'wrist_9_joint'"),
        ("[joints.elbow_joint]\ntorque_rate = 100\n", r"joint 'shoulder_pan_joint' has no"),
        ("[joints.elbow_joint]\neffort = 100\n", r"line 2: .*unknown key 'effort'"),
        ("[joints.elbow_joint]\ntorque = -5\n", r"torque must be a positive number"),
        ("[default]\njerk = 1\n[joint.elbow_joint]\n", r"unknown key 'joint'"),
    ],
)
def test_joint_name_limits_errors_name_the_file(tmp_path, ur5, text, message):
    file = _write(tmp_path, "bad.toml", text)
    with pytest.raises(ModelFileError, match=f"{file}.*{message}"):
        load_joint_limits(file, ur5)


def test_waypoint_path_file(tmp_path, ur5):
    file = _write(tmp_path, "wp.toml", f'name = "sweep"\n[joints]\nwaypoints = {WAYPOINTS}\n')
    path = load_robot_path(file, ur5)
    np.testing.assert_allclose(np.asarray(path.q(1.0)).ravel(), [0.5, -1.3, 1.0, -1.0, -1.2, 0.3])
    cartesian = _write(tmp_path, "line.toml", 'name = "l"\n[position]\nx="0.4"\ny="s"\nz="0.3"\n')
    with pytest.raises(ModelFileError, match=r"no closed-form IK: give \[ik\] q_start"):
        load_robot_path(cartesian, ur5)


def test_cli_urdf_with_tip_and_limits_file(tmp_path, capsys):
    wp = _write(tmp_path, "wp.toml", f'name = "sweep"\n[joints]\nwaypoints = {WAYPOINTS}\n')
    lim = _write(tmp_path, "lim.toml", "[joints.wrist_3_joint]\ntorque = 20.0\n")
    argv = ["solve", "--robot", str(UR5), "--path", str(wp), "--method", "pctom"]
    assert main([*argv, "--tip", "tool0", "--limits-file", str(lim)]) == 0
    assert "T = " in capsys.readouterr().out
    assert main([*argv, "--tip", "no_such_link"]) == 2
    assert "no link 'no_such_link'" in capsys.readouterr().err
    assert main([*argv, "--limits", "high"]) == 2  # a TOML limit set means nothing here
    assert "limit sets are for TOML robots" in capsys.readouterr().err


def test_cli_position_limit_opt_out(tmp_path, capsys):
    # the elbow joint's limits are +-pi in ur5.urdf: 3.3 rad leaves them
    far = WAYPOINTS.replace("1.0, -1.0", "3.3, -1.0")
    wp = _write(tmp_path, "far.toml", f'name = "far"\n[joints]\nwaypoints = {far}\n')
    argv = ["solve", "--robot", str(UR5), "--path", str(wp), "--method", "pctom"]
    assert main(argv) == 2
    assert "joint 'elbow_joint' leaves its position limits" in capsys.readouterr().err
    assert main([*argv, "--no-position-limits"]) == 0
