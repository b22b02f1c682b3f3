"""Shared fixtures: each built-in robot, path and PathDynamics is built once per session.

The three cases of the thesis (docs/method.md#models): the elbow manipulator on the
parabolic path (2.1) and on the circular path (4.2), the SCORBOT ER VII on the line (4.5).
Building a PathDynamics derives every coefficient by AD, so sharing them keeps the suite fast.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path as FsPath

import numpy as np
import pytest

if importlib.util.find_spec("spctom_casadi") is None:  # running from a source checkout
    sys.path.insert(0, str(FsPath(__file__).resolve().parents[1]))

from spctom_casadi import PathDynamics, load_path, load_robot  # noqa: E402
from spctom_casadi.model.joint_path import waypoint_path  # noqa: E402

# Compiled code (spctom_casadi.solvers.compiled) is off in the suite unless asked for with
# SPCTOM_NO_COMPILE=0: the default "auto" mode would leave a background gcc and a cached
# library behind for every problem the tests build twice. tests/test_compiled.py compiles on purpose
# into a temporary cache; `SPCTOM_NO_COMPILE=0 pytest` runs the whole suite on compiled code.
os.environ.setdefault("SPCTOM_NO_COMPILE", "1")

CASES = (("elbow", "parabolic"), ("elbow", "circular"), ("scorbot", "line"))
CASE_IDS = [f"{r}-{p}" for r, p in CASES]

# The URDF arms of tests/data on issue 13's waypoint paths (benchmarks/bench_speed.py's).
ARM_FILES = {"ur5": "ur5.urdf", "panda": "panda_arm.urdf"}
ISSUE13_WAYPOINTS = {
    "ur5": [
        [0.775, -1.302, -2.596, -2.734, 1.772, 2.334],
        [0.603, 1.298, 0.247, 2.46, 1.786, -2.812],
        [2.021, -2.638, 1.299, -1.834, 2.054, 0.234],
        [-1.133, -0.437, -2.667, -2.125, 0.965, 0.832],
        [0.652, -0.658, 2.812, 2.719, 1.049, 0.851],
    ],
    "panda": [
        [0.714, -0.73, -2.394, -2.877, 1.634, 2.736, 0.556],
        [1.197, 0.138, 2.269, -0.717, -2.593, 2.578, -2.432],
        [1.198, -1.029, 1.894, -1.459, -1.045, 1.342, -2.46],
        [-1.959, 0.541, 0.768, -1.259, -0.607, 2.976, 2.508],
        [0.968, 0.477, 0.983, -1.871, -1.903, 2.192, 0.132],
    ],
}

# A dense grid for sampled checks: 5e-5 apart, fine enough that a jump or a kink of q shows.
DENSE = np.linspace(0.0, 1.0, 20001)


@pytest.fixture(scope="session")
def elbow():
    return load_robot("elbow")


@pytest.fixture(scope="session")
def scorbot():
    return load_robot("scorbot")


@pytest.fixture(scope="session")
def robots(elbow, scorbot):
    return {"elbow": elbow, "scorbot": scorbot}


@pytest.fixture(scope="session")
def paths():
    return {name: load_path(name) for _, name in CASES}


@pytest.fixture(scope="session")
def dynamics(robots, paths):
    """PathDynamics of each case, keyed by path name."""
    return {p: PathDynamics(robots[r], paths[p]) for r, p in CASES}


@pytest.fixture(scope="session")
def pd_parabolic(dynamics):
    return dynamics["parabolic"]


@pytest.fixture(scope="session")
def pd_circular(dynamics):
    return dynamics["circular"]


@pytest.fixture(scope="session")
def pd_line(dynamics):
    return dynamics["line"]


@pytest.fixture(scope="session", params=CASES, ids=CASE_IDS)
def case(request, dynamics):
    """(robot name, path name, PathDynamics) for each of the three cases."""
    robot_name, path_name = request.param
    return robot_name, path_name, dynamics[path_name]


@pytest.fixture(scope="session")
def dense_coefficients(dynamics):
    """Every case evaluated once on the dense grid."""
    return {p: pd.evaluate(DENSE) for p, pd in dynamics.items()}


@pytest.fixture(scope="session", params=sorted(ARM_FILES))
def arm_dynamics(request):
    """(name, PathDynamics) of a test URDF arm on issue 13's waypoint path: the recursive
    Newton-Euler route (URDF robots), position limits off (the Panda's spline leaves them
    between the waypoints, as the issue says)."""
    robot = load_robot(FsPath(__file__).parent / "data" / ARM_FILES[request.param])
    path = waypoint_path(request.param, np.array(ISSUE13_WAYPOINTS[request.param]))
    return request.param, PathDynamics(robot, path, check_position_limits=False)
