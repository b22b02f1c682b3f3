"""Pose paths (issue 14): tool position and orientation along s, solved by the numerical IK
with exact derivatives, on the UR5 (6 axes) and the Panda (7 axes) of tests/data.

Independent checks: the IK residual of the interpolated q(s) at 2001 s values, by the
robot's forward kinematics; q', q'', q''' of the JointPath against finite differences of
pointwise IK solutions (a plain Newton written here, started from the interpolant); for the
Panda, the documented minimum-norm redundancy resolution (q' has no self-motion part).
"""

from __future__ import annotations

from pathlib import Path as FsPath

import casadi as ca
import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi.model.files import load_robot_path
from spctom_casadi.model.pose_path import (
    PosePath,
    constant_orientation,
    key_orientations,
    pose_ik_path,
    tool_offset,
)
from spctom_casadi.model.urdf import rpy_matrix

DATA = FsPath(__file__).parent / "data"
DENSE = np.linspace(0.0, 1.0, 2001)
Q_UR5 = np.array([0.0, -1.6, 1.2, -1.2, -1.5, 0.0])
Q_PANDA = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.8, 0.8])
OFFSET = tool_offset([0.0, 0.02, 0.12], [0.0, 0.3, 0.0])  # a torch, tilted


@pytest.fixture(scope="module")
def ur5():
    return sc.load_robot(DATA / "ur5.urdf")


@pytest.fixture(scope="module")
def panda():
    return sc.load_robot(DATA / "panda_arm.urdf")


def _tool(robot, q, offset):
    return np.asarray(robot.pose(q)) @ offset


def _line_from(robot, q0, offset, delta):
    """A straight tool line from the tool pose at q0, by ``delta`` [m]."""
    T0 = _tool(robot, q0, offset)
    p0 = T0[:3, 3]
    return sc.Path("line", lambda s: ca.DM(p0) + s * ca.DM(delta)), T0[:3, :3]


class _Targets:
    """The path's target pose at s (numpy), from the same expressions the user gave."""

    def __init__(self, path: PosePath):
        s = ca.SX.sym("s")
        self.f = ca.Function("target", [s], [ca.vec(path.position.r(s)), path.R(s)])

    def __call__(self, s):
        p, R = self.f(s)
        return np.asarray(p).ravel(), np.asarray(R)


def _residuals(robot, path: PosePath, jp):
    """max position [m] and orientation [rad] error of fk(q(s)) on DENSE."""
    target, Q = _Targets(path), np.asarray(jp.joints.map(DENSE.size)(DENSE)).T
    pos, ang = 0.0, 0.0
    for s, q in zip(DENSE, Q, strict=True):
        T = _tool(robot, q, path.tool_offset)
        p, R = target(s)
        pos = max(pos, np.linalg.norm(T[:3, 3] - p))
        E = R.T @ T[:3, :3]  # the rotation error; its angle by atan2(sin, cos), accurate near 0
        sin = np.linalg.norm([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]]) / 2
        ang = max(ang, np.arctan2(sin, (np.trace(E) - 1) / 2))
    return pos, ang


def _pointwise_ik(robot, path: PosePath, q, s):
    """Independent Newton on the 6 pose equations (min-norm steps), from q."""
    target = _Targets(path)
    qs = ca.SX.sym("q", robot.n)
    T = ca.mtimes(robot.pose_fun(qs), ca.DM(path.tool_offset))
    p, R = target(s)
    e = ca.vertcat(T[:3, 3] - p, ca.vec(T[:3, :3] - R))  # 12 equations, consistent
    F = ca.Function("F", [qs], [e, ca.jacobian(e, qs)])
    for _ in range(8):
        r, J = (np.asarray(x) for x in F(q))
        q = q - np.linalg.lstsq(J, r.ravel(), rcond=None)[0]
    return q


def _derivatives(jp, s):
    x = ca.SX.sym("s")
    d = [jp.q(x)]
    for _ in range(3):
        d.append(ca.jacobian(d[-1], x))
    return [np.asarray(v).ravel() for v in ca.Function("d", [x], d)(s)]


def _check_derivatives(robot, path, jp, s_values):
    """The JointPath's first three derivatives against fourth-order central differences of
    pointwise IK solutions, step h = 2e-3: truncation O(h^4) (~1e-9 here), roundoff
    ~30 x 1e-15 / (8 h^3) ~ 5e-7 in the third. Tolerance 1e-5 relative to the largest entry."""
    h = 2e-3
    for s in s_values:
        d = _derivatives(jp, s)
        q = {
            k: _pointwise_ik(robot, path, np.asarray(jp.q(s + k * h)).ravel(), s + k * h)
            for k in range(-3, 4)
        }
        np.testing.assert_allclose(q[0], d[0], atol=1e-10)
        fd1 = (-q[2] + 8 * q[1] - 8 * q[-1] + q[-2]) / (12 * h)
        fd2 = (-q[2] + 16 * q[1] - 30 * q[0] + 16 * q[-1] - q[-2]) / (12 * h**2)
        fd3 = (-q[3] + 8 * q[2] - 13 * q[1] + 13 * q[-1] - 8 * q[-2] + q[-3]) / (8 * h**3)
        for fd, exact in ((fd1, d[1]), (fd2, d[2]), (fd3, d[3])):
            np.testing.assert_allclose(fd, exact, rtol=0, atol=1e-5 * max(1, np.abs(exact).max()))


def test_ur5_constant_orientation_line(ur5):
    line, R0 = _line_from(ur5, Q_UR5, np.eye(4), [0.0, 0.3, -0.1])
    path = PosePath("weld", line, constant_orientation(R0))
    jp = pose_ik_path(ur5, path, Q_UR5)
    pos, ang = _residuals(ur5, path, jp)
    # nodes solved to 1e-12; between them the septic's O(h^8) error (h = 1/400) is far below
    assert pos < 1e-9 and ang < 1e-9
    _check_derivatives(ur5, path, jp, [0.13, 0.5, 0.871])


def test_ur5_key_orientations_with_tool_offset(ur5):
    line, R0 = _line_from(ur5, Q_UR5, OFFSET, [0.05, 0.25, 0.0])
    keys = [R0, R0 @ rpy_matrix(np.array([0.3, 0.0, 0.0])), R0 @ rpy_matrix([0.3, 0.2, -0.2])]
    path = PosePath("turning torch", line, key_orientations([0, 0.4, 1], keys), OFFSET)
    jp = pose_ik_path(ur5, path, Q_UR5)
    pos, ang = _residuals(ur5, path, jp)
    assert pos < 1e-9 and ang < 1e-9
    # not within 3 h of the key at 0.4: the stencils assume q'''' continuous, which jumps there
    _check_derivatives(ur5, path, jp, [0.2, 0.55, 0.7])


def test_key_orientations_are_c3_through_the_keys():
    keys = [np.eye(3), rpy_matrix(np.array([0.5, -0.2, 0.1])), rpy_matrix([0.0, 0.4, 1.0])]
    R = key_orientations([0, 0.3, 1], keys)
    s = ca.SX.sym("s")
    d = [ca.vec(R(s))]
    for _ in range(3):
        d.append(ca.jacobian(d[-1], s))
    f = ca.Function("d", [s], d)
    for k, sk in enumerate([0.0, 0.3, 1.0]):
        np.testing.assert_allclose(
            np.asarray(f(sk)[0]).reshape(3, 3, order="F"), keys[k], atol=1e-15
        )
    # at the key the right piece starts with zero derivatives 1..3; just left of it the left
    # piece ends: the third derivative ~ sigma''''(1) eps / ds^4, far below 1e-6 (eps 1e-12)
    left, right = f(0.3 - 1e-12), f(0.3)
    for k in range(1, 4):
        assert np.abs(np.asarray(left[k])).max() < 1e-6
        assert np.abs(np.asarray(right[k])).max() < 1e-6
    mid = np.asarray(f(0.65)[0]).reshape(3, 3, order="F")
    np.testing.assert_allclose(mid @ mid.T, np.eye(3), atol=1e-14)  # a rotation everywhere


def test_panda_seven_axes_minimum_norm(panda):
    line, R0 = _line_from(panda, Q_PANDA, np.eye(4), [0.0, 0.2, 0.1])
    path = PosePath("panda line", line, constant_orientation(R0))
    jp = pose_ik_path(panda, path, Q_PANDA)
    pos, ang = _residuals(panda, path, jp)
    assert pos < 1e-9 and ang < 1e-9
    _check_derivatives(panda, path, jp, [0.25, 0.6])
    # minimum-norm resolution: q' lies in the row space of the 6x7 Jacobian (no self-motion)
    qs = ca.SX.sym("q", 7)
    T = panda.pose_fun(qs)
    e = ca.vertcat(T[:3, 3], ca.vec(T[:3, :3]))
    Jf = ca.Function("J", [qs], [ca.jacobian(e, qs)])
    for s in (0.1, 0.5, 0.9):
        q, dq = _derivatives(jp, s)[:2]
        null = np.linalg.svd(np.asarray(Jf(q)))[2][-1]  # the one self-motion direction
        assert abs(null @ dq) < 1e-9 * np.linalg.norm(dq)


def test_pose_path_file(tmp_path, ur5):
    T0 = _tool(ur5, Q_UR5, OFFSET)
    x, y, z = (float(v) for v in T0[:3, 3])
    file = tmp_path / "weld.toml"
    file.write_text(
        f'name = "weld"\n[position]\nx = "{x!r}"\ny = "{y!r} + 0.2*s"\nz = "{z!r}"\n'
        f"[orientation]\nmatrix = {T0[:3, :3].tolist()}\n"
        "[tool]\nxyz = [0.0, 0.02, 0.12]\nrpy = [0.0, 0.3, 0.0]\n"
        f"[ik]\nq_start = {Q_UR5.tolist()}\n"
    )
    jp = load_robot_path(file, ur5)
    np.testing.assert_allclose(np.asarray(jp.q(0.0)).ravel(), Q_UR5, atol=1e-9)
    T1 = _tool(ur5, np.asarray(jp.q(1.0)).ravel(), OFFSET)
    np.testing.assert_allclose(T1[:3, 3], [x, y + 0.2, z], atol=1e-9)
    np.testing.assert_allclose(T1[:3, :3], T0[:3, :3], atol=1e-9)
