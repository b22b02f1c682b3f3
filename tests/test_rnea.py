"""The recursive Newton-Euler route (spctom_casadi.model.rnea) against the model's definition.

The definition is M(q) from the chain Jacobians, the Christoffel symbols of M by AD (B-8) and
G(q) (:class:`Robot`, :mod:`spctom_casadi.model.urdf`): a different algorithm sharing only the
parsed chain data. Checked here:

- the torques ``M qdd + C(qd, qd) + G`` on random states, on the test URDFs (UR5, Panda,
  planar 2-link, and a tilted prismatic slider under gravity in 3D), with and without gravity;
- the path coefficients of :class:`PathDynamics` formed by the recursive route against those
  formed from M, C and G, field by field, on the UR5 and the Panda (the recursion is what
  PathDynamics uses for URDF robots; ``rnea=None`` gives the other route);
- the ID-based formation of the coefficients (A = ID(q, 0, q'), B = ID(q, q', q''), G =
  ID(q, 0, 0), derivatives by a forward sweep along s) on a TOML model, the elbow on its
  parabolic path, with an inverse dynamics written from the model's own M, C and G;
- the evaluation in fixed chunks against the Function evaluated in one piece.

The s-derivatives of the recursive route are checked against finite differences, and its
coefficients against the torque route through time, in tests/test_dynamics.py.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from pathlib import Path as FsPath

import casadi as ca
import numpy as np
import pytest

from spctom_casadi import PathDynamics
from spctom_casadi.model.rnea import rnea_function
from spctom_casadi.model.urdf import load_urdf, parse_urdf
from spctom_casadi.problem import dynamics
from spctom_casadi.problem.dynamics import FIELDS

DATA = FsPath(__file__).parent / "data"
# Both routes evaluate the same torques in double precision, by sums of O(1)-scaled terms in
# different orders (O(n) recursions against O(n^3) Jacobian and Christoffel sums): measured
# differences are 1e-15 - 3e-15 relative; 1e-12 leaves a factor ~300 for other states and
# machines and still catches any wrong term (a missing Coriolis term is ~1e-1 relative).
RTOL = 1e-12


def _slider_urdf(tmp_path) -> FsPath:
    """planar2.urdf hung from a prismatic slider on a tilted axis (origin rotated too), with
    a prismatic ram at its end."""
    tree = ET.parse(DATA / "planar2.urdf")
    root = tree.getroot()
    next(j for j in root.findall("joint") if j.get("name") == "j1").find("parent").set(
        "link", "carriage"
    )
    root.append(
        ET.fromstring(
            '<link name="carriage"><inertial><origin xyz="0.02 0.01 0.03" rpy="0.2 0.1 0.3"/>'
            '<mass value="3.0"/><inertia ixx="0.03" ixy="0.001" ixz="0" iyy="0.02" '
            'iyz="0.002" izz="0.04"/></inertial></link>'
        )
    )
    root.append(
        ET.fromstring(
            '<joint name="slide" type="prismatic"><parent link="world"/><child link="carriage"/>'
            '<origin xyz="0.1 0.2 0.3" rpy="0.4 -0.3 0.2"/><axis xyz="0.3 0.4 0.866"/>'
            '<limit effort="200" velocity="1" lower="0" upper="1"/></joint>'
        )
    )
    # and a telescopic ram at the end, on a tilted axis: a prismatic joint moved by the
    # revolute ones before it (its Coriolis term 2 w x (axis qd) is not zero there)
    next(j for j in root.findall("joint") if j.get("name") == "tool").find("parent").set(
        "link", "ram"
    )
    root.append(
        ET.fromstring(
            '<link name="ram"><inertial><origin xyz="0.05 -0.02 0.01" rpy="0.1 0.2 -0.3"/>'
            '<mass value="0.8"/><inertia ixx="0.002" ixy="0.0001" ixz="0" iyy="0.003" '
            'iyz="0.0002" izz="0.001"/></inertial></link>'
        )
    )
    root.append(
        ET.fromstring(
            '<joint name="telescope" type="prismatic"><parent link="link2"/><child link="ram"/>'
            '<origin xyz="0.6 0.05 0" rpy="0.3 0 0.5"/><axis xyz="0.8 0 0.6"/>'
            '<limit effort="50" velocity="1" lower="0" upper="0.3"/></joint>'
        )
    )
    out = tmp_path / "slider.urdf"
    tree.write(out)
    return out


def _num(x) -> np.ndarray:
    return np.asarray(x, float).ravel()


@pytest.mark.parametrize(
    "name, gravity",
    [
        ("ur5.urdf", (0.0, 0.0, -9.81)),
        ("panda_arm.urdf", (0.0, 0.0, -9.81)),
        ("planar2.urdf", (0.0, -9.81, 0.0)),
        ("slider", (0.5, -2.0, -9.6)),
    ],
)
def test_rnea_equals_mass_matrix_christoffel_gravity(name, gravity, tmp_path):
    path = _slider_urdf(tmp_path) if name == "slider" else DATA / name
    robot, chain = load_urdf(path, gravity=gravity), parse_urdf(path)
    n, ours = robot.n, rnea_function(chain, gravity)
    if name == "slider":  # the translational terms are exercised, at the base and moved
        kinds = [j.kind for j in chain.joints]
        assert kinds == ["prismatic", "revolute", "continuous", "prismatic"]
    rng = np.random.default_rng(13)
    worst = 0.0
    for _ in range(30):
        q, qd, qdd = rng.uniform(-np.pi, np.pi, n), rng.uniform(-3, 3, n), rng.uniform(-10, 10, n)
        ref = _num(robot.inverse_dynamics(q, qd, qdd))  # M qdd + C(qd, qd) + G (B-1)
        tau = _num(ours(q, qd, qdd))
        worst = max(worst, np.linalg.norm(tau - ref) / np.linalg.norm(ref))
        # without gravity: the motion torques alone, M qdd + C(qd, qd); gravity alone: G
        motion, G = (_num(v) for v in robot.rnea_fun(q, qd, qdd))
        ref_motion = np.asarray(robot.M(q)) @ qdd + _num(robot.coriolis(q, qd, qd))
        assert np.linalg.norm(motion - ref_motion) <= RTOL * np.linalg.norm(ref_motion)
        assert np.linalg.norm(G - _num(robot.G(q))) <= RTOL * max(np.linalg.norm(G), 1.0)
        assert np.linalg.norm(ref) > 1.0  # N m: a real load, not 0 = 0
    print(f"\n{name}: worst relative difference {worst:.1e}")
    assert worst <= RTOL


@pytest.fixture(scope="module")
def arm_routes(arm_dynamics):
    """The arm on issue 13's waypoint path by both routes."""
    name, recursive = arm_dynamics
    definition = PathDynamics(
        dataclasses.replace(recursive.robot, rnea=None),
        recursive.path,
        check_position_limits=False,
    )
    return name, recursive, definition


def _assert_same_coefficients(label: str, first: PathDynamics, second: PathDynamics) -> None:
    grid = np.linspace(0.0, 1.0, 401)
    a, b = first.evaluate(grid), second.evaluate(grid)
    lines = []
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        scale = np.max(np.abs(y))
        err = np.max(np.abs(x - y))
        lines.append(f"  {name}: max |diff| {err:.1e} of max |value| {scale:.3g}")
        # each field to RTOL of its largest value (the two routes' roundoff, see RTOL)
        assert err <= RTOL * max(scale, 1e-300), (name, err, scale)
    print(f"\n{label}:\n" + "\n".join(lines))


def test_path_coefficients_agree_between_routes(arm_routes):
    name, recursive, definition = arm_routes
    assert recursive.robot.rnea_fun is not None and definition.robot.rnea_fun is None
    # the recursion is the point: a much smaller expression (Panda 5287 against 71784 SX
    # instructions when this was written); a factor 3 is asked for, not the exact figures
    assert 3 * recursive.function.n_instructions() < definition.function.n_instructions()
    _assert_same_coefficients(name, recursive, definition)


def test_inverse_dynamics_route_on_a_toml_model(elbow, paths):
    """The ID-based formation of A, B, G and of their s-derivatives, on the elbow's closed
    forms and its parabolic path (IK through the workspace boundary's signed root)."""

    def inverse_dynamics(q, qd, qdd, with_gravity=True):
        tau = ca.mtimes(elbow.M(q), qdd) + elbow.coriolis(q, qd, qd)
        return tau + elbow.G(q) if with_gravity else tau

    by_id = dataclasses.replace(elbow, rnea=inverse_dynamics)
    path = paths["parabolic"]
    _assert_same_coefficients(
        "elbow parabolic", PathDynamics(by_id, path), PathDynamics(elbow, path)
    )


@pytest.mark.parametrize("size", [1, 5, dynamics.CHUNK, dynamics.CHUNK + 1, 2500])
def test_chunked_evaluation_equals_one_call(arm_routes, size):
    """evaluate() maps its two stages over padded power-of-two chunks; the CSE'd symbolic
    Function mapped over the whole grid at once gives the same numbers to round-off: the same
    derivatives in another order (numpy's spline, the chain rule; measured 1.3e-15 of each
    field's largest value), and 1e-13 of it leaves room for compiled code, where a C compiler
    may fuse a multiply and an add (one rounding less, ~1e-16 relative)."""
    _, dyn, _ = arm_routes
    grid = np.sort(np.random.default_rng(size).uniform(0.0, 1.0, size))
    co = dyn.evaluate(grid)
    whole = dyn.function.map(size)(grid)
    for name, value in zip((*FIELDS, "dr", "ddr"), whole, strict=True):
        ref = np.asarray(value).T
        scale = max(np.max(np.abs(ref)), 1e-300)
        np.testing.assert_allclose(getattr(co, name), ref, rtol=0, atol=1e-13 * scale)


def test_an_inverse_dynamics_of_the_wrong_size_is_refused(elbow):
    with pytest.raises(ValueError, match="n = 3 joints but its rnea gives 2 torques"):
        dataclasses.replace(elbow, rnea=lambda q, qd, qdd, with_gravity=True: qdd[:2])


def test_mass_matrix_on_the_path_is_the_models(arm_routes):
    """PathDynamics.mass_matrix (what the positive-definiteness check reads, compiled with the
    coefficients) against the robot's M at the path's q, point by point (the same sums, 1e-12
    of the largest entry for their order)."""
    _, dyn, _ = arm_routes
    grid = np.linspace(0.0, 1.0, 37)
    mats, q = dyn.mass_matrix(grid), dyn.evaluate(grid).q
    for k in range(grid.size):
        ref = np.asarray(dyn.robot.M(q[k]))
        np.testing.assert_allclose(mats[k], ref, rtol=0, atol=RTOL * np.abs(ref).max())
    assert not np.allclose(mats[0], mats[-1])  # M varies along the path: the order is seen
