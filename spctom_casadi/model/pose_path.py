"""Pose paths (issue 14): the tool's position and orientation along s, for 6- and 7-axis arms.

A :class:`PosePath` is a Cartesian path r(s) of the *tool point* plus the tool orientation
R(s) (a 3x3 rotation in the robot's base frame), and the tool frame's pose in the robot's tip
frame (``tool_offset``: a torch, a glue nozzle). :func:`pose_ik_path` solves it by the
numerical IK of :mod:`spctom_casadi.model.joint_path` with exact derivatives.

Orientation along s:
- :func:`constant_orientation`: R(s) = R0 (a weld seam with a fixed torch angle).
- :func:`key_orientations`: R_k at s_k, and between two keys the geodesic (SLERP)
  ``R(s) = R_k exp(sigma(u) log(R_k^T R_(k+1)))``, u = (s - s_k) / (s_(k+1) - s_k), timed by
  the degree-7 smoothstep ``sigma = 35 u^4 - 84 u^5 + 70 u^6 - 20 u^7``. sigma', sigma'',
  sigma''' vanish at u = 0 and 1, so R(s) is C^3 across the keys (the jerk rows need q''')
  and C^inf between them. Decision: the tool's angular rate w.r.t. s is zero at each key
  (it turns key to key, while the position goes on), which a blended spline on SO(3) would
  avoid at the price of leaving the keys' geodesics; for process paths with a few key
  orientations the stop is what one wants to see.

IK of a pose: the task is 6-dimensional, position error ``r(s) - p(q)`` and orientation error
``e_o = vee(R(s) R(q)^T - R(q) R(s)^T) / 2`` (the sine of the rotation error times its axis,
in the base frame; zero exactly when R(q) = R(s) for errors below pi/2), with the geometric
Jacobian ``[J_v; J_w]``, ``J_w`` from ``vee(dR/dq_k R^T)``, and the rate ``[r'(s); w(s)]``,
``[w]x = R'(s) R(s)^T``. For 6 axes the flow is ``q' = J^-1 v``; for 7 axes the redundancy
is resolved by the minimum-norm joint rate ``q' = J^T (J J^T)^-1 v`` from the solution at
s = 0 closest to ``q_start`` (the pseudo-inverse flow: no self-motion is added; the elbow
stays where q_start puts it, up to the drift of the flow).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from spctom_casadi.model.joint_path import IKTask, PiecewisePath, ik_path
from spctom_casadi.model.path import Path
from spctom_casadi.model.robot import Robot
from spctom_casadi.model.urdf import rpy_matrix


def _vee(S) -> ca.SX:
    """The vector of the skew-symmetric part of S: (S32, S13, S21)."""
    return ca.vertcat(S[2, 1], S[0, 2], S[1, 0])


def _rotation_log(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle) of a rotation matrix, for angles < pi."""
    c = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    angle = np.arccos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2
    if angle < 1e-12:
        return w
    if np.pi - angle < 1e-6:
        raise ValueError("key orientations 180 degrees apart: the SLERP between them is ambiguous")
    return w * angle / np.sin(angle)


def _axis_angle_matrix(axis: np.ndarray, angle) -> ca.SX:
    """Rodrigues: I + sin(a) K + (1 - cos(a)) K^2, K = [axis]x (unit axis)."""
    K = ca.DM(np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]))
    return ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * ca.mtimes(K, K)


def smoothstep7(u):
    """35 u^4 - 84 u^5 + 70 u^6 - 20 u^7: 0 to 1, first three derivatives 0 at both ends."""
    return u**4 * (35 - 84 * u + 70 * u**2 - 20 * u**3)


def as_rotation(value) -> np.ndarray:
    """A rotation from a 3x3 matrix or URDF-style roll, pitch, yaw (fixed axes x, y, z)."""
    a = np.asarray(value, float)
    R = rpy_matrix(a) if a.shape == (3,) else a
    if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9):
        raise ValueError(f"not a rotation (3x3 orthonormal, or roll pitch yaw): {value!r}")
    if np.linalg.det(R) < 0:
        raise ValueError(f"not a rotation (determinant -1): {value!r}")
    return R


def constant_orientation(R) -> Callable[[ca.SX], ca.SX]:
    """R(s) = R (matrix or roll, pitch, yaw)."""
    R0 = ca.DM(as_rotation(R))
    return lambda s: R0 + 0 * s


def key_orientations(s_keys: Sequence[float], rotations: Sequence) -> Callable[[ca.SX], ca.SX]:
    """C^3 smoothstep-timed SLERP through R_k at s_k (the module docstring)."""
    s_keys = np.asarray(s_keys, float)
    Rs = [as_rotation(R) for R in rotations]
    if s_keys.size != len(Rs) or s_keys.size < 2:
        raise ValueError("key_orientations needs as many s values as rotations, at least 2")
    if s_keys[0] != 0.0 or s_keys[-1] != 1.0 or np.any(np.diff(s_keys) <= 0):
        raise ValueError(f"key s values must increase strictly from 0 to 1, got {s_keys}")
    logs = [_rotation_log(Ra.T @ Rb) for Ra, Rb in zip(Rs[:-1], Rs[1:], strict=True)]

    def R_of(s: ca.SX) -> ca.SX:
        pieces = []
        for k, w in enumerate(logs):
            u = (s - s_keys[k]) / (s_keys[k + 1] - s_keys[k])
            angle = np.linalg.norm(w)
            axis = w / angle if angle > 0 else np.array([1.0, 0.0, 0.0])
            pieces.append(ca.mtimes(ca.DM(Rs[k]), _axis_angle_matrix(axis, angle * smoothstep7(u))))
        out = pieces[-1]
        for k in range(len(pieces) - 2, -1, -1):  # exact selection: derivatives piecewise
            out = ca.if_else(s < s_keys[k + 1], pieces[k], out)
        return out

    return R_of


@dataclass
class PosePath:
    """Tool point ``position.r(s)`` and tool orientation ``orientation(s)`` (3x3, base frame);
    ``tool_offset``: the tool frame in the robot's tip frame (4x4; identity: the tip)."""

    name: str
    position: Path
    orientation: Callable[[ca.SX], ca.SX]
    tool_offset: np.ndarray = field(default_factory=lambda: np.eye(4))
    description: str = ""
    source: str = "<python>"

    def R(self, s):
        return ca.SX(self.orientation(s)) if isinstance(s, ca.SX) else self.orientation(s)


def tool_offset(xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The 4x4 pose of a tool frame in the tip frame: translation xyz, rotation rpy."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = rpy_matrix(np.asarray(rpy, float)), np.asarray(xyz, float)
    return T


def pose_task(robot: Robot, path: PosePath) -> IKTask:
    """The 6-row IK task of a pose path (the module docstring)."""
    if robot.pose_fun is None:
        raise ValueError(f"robot {robot.name!r} has no tool frame (fk_pose): load it from URDF")
    if robot.n < 6:
        raise ValueError(f"robot {robot.name!r}: pose IK needs n >= 6 joints, has {robot.n}")
    q, s = ca.SX.sym("q", robot.n), ca.SX.sym("s")
    T = ca.mtimes(robot.pose_fun(q), ca.DM(np.asarray(path.tool_offset, float)))
    p, Rq = T[:3, 3], T[:3, :3]
    r, Rs = ca.vec(path.position.r(s)), path.R(s)
    Jv = ca.jacobian(p, q)
    Jw = ca.horzcat(
        *[
            _vee(ca.mtimes(ca.jacobian(ca.vec(Rq), q[k]).reshape((3, 3)), Rq.T))
            for k in range(robot.n)
        ]
    )
    e_o = _vee(ca.mtimes(Rs, Rq.T) - ca.mtimes(Rq, Rs.T)) / 2
    dRs = ca.jacobian(ca.vec(Rs), s).reshape((3, 3))
    rate = ca.vertcat(ca.jacobian(r, s), _vee(ca.mtimes(dRs, Rs.T)))
    return IKTask(q, s, ca.vertcat(r - p, e_o), ca.vertcat(Jv, Jw), rate)


def pose_ik_path(
    robot: Robot, path: PosePath, q_start, *, grid: int = 401, tol: float = 1e-12, **options
) -> PiecewisePath:
    """q(s) with the tool frame on the pose path: septic Hermite JointPath of the IK flow
    (:func:`~spctom_casadi.model.joint_path.numerical_ik_path` for the method; the module
    docstring for the task and the 7-axis redundancy). PathError names s where it fails."""
    q0 = np.asarray(q_start, float).ravel()
    if q0.size != robot.n or not np.all(np.isfinite(q0)):
        raise ValueError(f"q_start must be {robot.n} finite joint values, got {q_start!r}")
    where = f"{path.source}: pose IK of {path.name!r} on {robot.name!r}"
    about = f"{path.name} by pose IK on {robot.name}"
    return ik_path(
        pose_task(robot, path),
        q0,
        f"{path.name} (pose IK)",
        about,
        where,
        grid=grid,
        tol=tol,
        tool_point=path.position.r,
        **options,
    )
