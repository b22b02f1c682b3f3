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

# Compiled code (spctom_casadi.solvers.compiled) is off in the suite unless asked for with
# SPCTOM_NO_COMPILE=0: the default "auto" mode would leave a background gcc and a cached
# library behind for every problem the tests build twice. tests/test_compiled.py compiles on purpose
# into a temporary cache; `SPCTOM_NO_COMPILE=0 pytest` runs the whole suite on compiled code.
os.environ.setdefault("SPCTOM_NO_COMPILE", "1")

CASES = (("elbow", "parabolic"), ("elbow", "circular"), ("scorbot", "line"))
CASE_IDS = [f"{r}-{p}" for r, p in CASES]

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
