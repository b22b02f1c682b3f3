"""The robot: rigid-body dynamics as CasADi expressions, kinematics, friction.

Dynamics (B-1): ``T = M(q) qdd + C(qd, qd) + G(q)``, with the Christoffel symbols
``C_ijk = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i)`` (B-8) computed from M by algorithmic
differentiation, never typed in (the printed symbols carry misprints, docs/method.md#misprints).
Friction is carried for the tracking simulation only; planning never uses it (section 1).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from spctom_casadi.model.joint_limits import JointLimits
from spctom_casadi.model.kinematics import ElbowIK

Expr = ca.SX


@dataclass(frozen=True)
class Friction:
    """Coulomb [N m] and viscous [N m s] friction per joint (simulation only)."""

    coulomb: np.ndarray
    viscous: np.ndarray

    def torque(self, qd):
        """Friction torque opposing the joint rates ``qd``."""
        return self.coulomb * np.sign(qd) + self.viscous * qd


@dataclass
class Robot:
    """A serial robot given by M(q), G(q), forward and inverse kinematics.

    ``mass_matrix`` and ``gravity`` map a CasADi SX joint vector to SX expressions, so a robot
    can be written in Python (``Robot("mine", 2, lambda q: ..., lambda q: ...)``) or loaded
    from a data file (:mod:`spctom_casadi.model.files`). ``fk(q)`` is the tool point and
    ``fk_pose(q)``, when given, the tool frame as a 4x4 homogeneous matrix (pose paths need it).
    Inverse kinematics: ``elbow``, the closed-form elbow geometry (which lets a path cross the
    reach boundary, :mod:`spctom_casadi.model.branches`), or ``ik(r, branch)``, any other
    closed form; :meth:`inverse_kinematics` uses whichever is given. ``limits``: what the
    model says of its joints' effort, velocity and position limits
    (:class:`~spctom_casadi.model.joint_limits.JointLimits`; a URDF's ``<limit>`` tags).
    ``rnea(q, qd, qdd, with_gravity)``, when given, is a second route to the torques of (B-1)
    (``M qdd + C(qd, qd)``, plus ``G`` with gravity) whose expression grows as O(n), e.g.
    the recursive Newton-Euler of a URDF chain (:mod:`spctom_casadi.model.rnea`);
    :class:`~spctom_casadi.problem.dynamics.PathDynamics` then forms the path coefficients
    with it (``dataclasses.replace(robot, rnea=None)`` forms them from M, C and G instead).
    M, the Christoffel symbols and G stay the model's definition.
    """

    name: str
    n: int
    mass_matrix: Callable[[Expr], Expr]
    gravity: Callable[[Expr], Expr]
    fk: Callable[[Expr], Expr] | None = None
    ik: Callable[..., Expr] | None = None
    elbow: ElbowIK | None = None
    joint_names: Sequence[str] = ()
    branches: Sequence[str] = ("up", "down")
    default_branch: str = "up"
    friction: Friction | None = None
    limits: JointLimits | None = None
    fk_pose: Callable[[Expr], Expr] | None = None
    description: str = ""
    source: str = "<python>"
    rnea: Callable[[Expr, Expr, Expr, bool], Expr] | None = None
    q: Expr = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not self.joint_names:
            self.joint_names = tuple(f"q{i + 1}" for i in range(self.n))
        self.q = ca.SX.sym("q", self.n)
        self._M = ca.SX(self.mass_matrix(self.q))
        self._G = ca.vec(ca.SX(self.gravity(self.q)))
        if self._M.shape != (self.n, self.n) or self._G.shape != (self.n, 1):
            raise ValueError(
                f"{self.source}: robot {self.name!r} has n = {self.n} joints but M is "
                f"{self._M.shape} and G has {self._G.numel()} entries"
            )
        self._C = christoffel(self._M, self.q)
        u, v = ca.SX.sym("u", self.n), ca.SX.sym("v", self.n)
        cuv = ca.vertcat(*[ca.mtimes([u.T, Ci, v]) for Ci in self._C])
        self.C_fun = ca.Function("C", [self.q], self._C)
        self.Cuv_fun = ca.Function("Cuv", [self.q, u, v], [cuv])
        self.M_fun = ca.Function("M", [self.q], [self._M])
        self.fk_fun = None if self.fk is None else ca.Function("fk", [self.q], [self.fk(self.q)])
        self.pose_fun = (
            None if self.fk_pose is None else ca.Function("pose", [self.q], [self.fk_pose(self.q)])
        )
        if self.limits is not None and self.limits.n != self.n:
            raise ValueError(
                f"{self.source}: robot {self.name!r} has {self.n} joints, its limits "
                f"{self.limits.n}"
            )
        self.G_fun = ca.Function("G", [self.q], [self._G])
        self.rnea_fun = None if self.rnea is None else self._rnea_function()

    def _rnea_function(self) -> ca.Function:
        """(q, qd, qdd) -> (M qdd + C(qd, qd), G) by the recursive route, built once: called
        on a path's SX expressions it is copied in by CasADi, not re-traced in Python."""
        qd, qdd, zero = ca.SX.sym("qd", self.n), ca.SX.sym("qdd", self.n), ca.SX.zeros(self.n)
        motion = ca.vec(ca.SX(self.rnea(self.q, qd, qdd, False)))
        gravity = ca.vec(ca.SX(self.rnea(self.q, zero, zero, True)))
        if motion.numel() != self.n or gravity.numel() != self.n:
            raise ValueError(
                f"{self.source}: robot {self.name!r} has n = {self.n} joints but its rnea "
                f"gives {motion.numel()} torques"
            )
        return ca.Function(
            "rnea", [self.q, qd, qdd], [motion, gravity], ["q", "qd", "qdd"], ["tau", "G"]
        )

    def M(self, q):
        """Mass matrix at q (numeric or symbolic)."""
        return self.M_fun(q)

    def position(self, q):
        """Tool position by forward kinematics (numeric or symbolic q)."""
        if self.fk_fun is None:
            raise ValueError(f"robot {self.name!r} has no forward kinematics")
        return self.fk_fun(q)

    def pose(self, q):
        """Tool frame (4x4 homogeneous) by forward kinematics."""
        if self.pose_fun is None:
            raise ValueError(f"robot {self.name!r} has no tool frame (fk_pose)")
        return self.pose_fun(q)

    @property
    def has_ik(self) -> bool:
        return self.elbow is not None or self.ik is not None

    def inverse_kinematics(self, r, branch: str, root=None):
        """Joints for the tool point r on IK ``branch`` (``root``: the elbow's signed root)."""
        if self.elbow is not None:
            return self.elbow.solve(r, branch, root)
        if self.ik is None:
            raise ValueError(f"robot {self.name!r} has no closed-form inverse kinematics")
        return self.ik(r, branch)

    def G(self, q):
        """Gravity torques at q."""
        return self.G_fun(q)

    def christoffel(self, q) -> list:
        """The Christoffel symbols at q as n matrices, ``C[i][j, k] = C_ijk`` (B-8)."""
        return list(self.C_fun(q))

    def coriolis(self, q, u, v):
        """``C(u, v)_i = sum_jk C_ijk(q) u_j v_k``: centrifugal and Coriolis torques."""
        return self.Cuv_fun(q, u, v)

    def inverse_dynamics(self, q, qd, qdd):
        """Torques ``M qdd + C(qd, qd) + G`` (B-1), friction excluded."""
        return ca.mtimes(self.M(q), qdd) + self.coriolis(q, qd, qd) + self.G(q)


def christoffel(M: Expr, q: Expr) -> list[Expr]:
    """Christoffel symbols of the first kind from M by AD (B-8)."""
    n = q.numel()
    dM = [ca.jacobian(M[:, k], q) for k in range(n)]  # dM[k][i, l] = dM_ik/dq_l

    def dMdq(i: int, j: int, k: int) -> Expr:
        return dM[j][i, k]  # dM_ij/dq_k

    return [
        ca.vertcat(
            *[
                ca.horzcat(
                    *[0.5 * (dMdq(i, j, k) + dMdq(i, k, j) - dMdq(j, k, i)) for k in range(n)]
                )
                for j in range(n)
            ]
        )
        for i in range(n)
    ]
