"""Forward kinematics from a Denavit-Hartenberg table (and the rotation about a joint axis
that URDF chains use), and the closed-form inverse kinematics of the "elbow" arm class (a
base yaw joint, then two parallel pitch joints).

Both robots of the thesis are of this class: the elbow manipulator of Appendix B.1 and the
SCORBOT ER VII of Table 4.8. Their inverse kinematics has one square root whose radicand
vanishes where the arm is fully stretched; the smooth crossing of that boundary
(docs/method.md#elbow-manipulator) is handled by :mod:`spctom_casadi.model.branches`, which
builds the signed root along a path and hands it to :meth:`ElbowIK.solve`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

BRANCHES = ("up", "down")


@dataclass(frozen=True)
class DHRow:
    """One standard DH row: T = Rz(theta + offset) Tz(d) Tx(a) Rx(alpha)."""

    offset: float
    d: float
    a: float
    alpha: float


def dh_transform(theta, row: DHRow):
    """The homogeneous transform of one standard DH row for joint angle ``theta``."""
    ct, st = ca.cos(theta + row.offset), ca.sin(theta + row.offset)
    ca_, sa = np.cos(row.alpha), np.sin(row.alpha)
    return ca.vertcat(
        ca.horzcat(ct, -st * ca_, st * sa, row.a * ct),
        ca.horzcat(st, ct * ca_, -ct * sa, row.a * st),
        ca.horzcat(0, sa, ca_, row.d),
        ca.horzcat(0, 0, 0, 1),
    )


def dh_forward(q, rows: Sequence[DHRow]):
    """Tool position (3-vector) of a revolute DH chain at joint angles ``q``."""
    T = ca.SX.eye(4) if isinstance(q, ca.SX) else ca.MX.eye(4)
    for i, row in enumerate(rows):
        T = T @ dh_transform(q[i], row)
    return T[:3, 3]


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def axis_rotation(a: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rotation by ``angle`` about the unit axis a: a a^T + (I - a a^T) cos + [a]x sin.

    Entry by entry, so a coordinate axis gives the plain 2x2 rotation (SX drops 0 * x).
    """
    c, s = ca.cos(angle), ca.sin(angle)
    A, K = np.outer(a, a), _skew(a)
    return ca.vertcat(
        *[
            ca.horzcat(*[A[i, j] + (float(i == j) - A[i, j]) * c + K[i, j] * s for j in range(3)])
            for i in range(3)
        ]
    )


@dataclass(frozen=True)
class ElbowIK:
    """Closed-form IK of a yaw + pitch + pitch arm, derived from its DH table.

    Geometry: shoulder height ``z0`` (d1), radial shoulder offset ``a1``, lateral offset
    ``lateral`` (d2 + d3), link lengths ``l2``, ``l3``; ``pitch_sign`` is +1 when q2 raises
    the arm (alpha1 = +pi/2, the elbow robot) and -1 when it lowers it (alpha1 = -pi/2, the
    SCORBOT). Elbow "up" means the elbow lies above the shoulder-wrist line: q3 < 0 for the
    elbow robot, q3 > 0 for the SCORBOT (docs/method.md#models).
    """

    z0: float
    a1: float
    lateral: float
    l2: float
    l3: float
    pitch_sign: float

    @classmethod
    def from_dh(cls, rows: Sequence[DHRow]) -> ElbowIK:
        if len(rows) != 3:
            raise ValueError("the elbow IK needs exactly three DH rows")
        r1, r2, r3 = rows
        if not np.isclose(abs(r1.alpha), np.pi / 2) or r2.alpha != 0 or r3.alpha != 0:
            raise ValueError("the elbow IK needs alpha = (+-pi/2, 0, 0)")
        if any(r.offset != 0 for r in rows) or r1.a < 0:
            raise ValueError("the elbow IK needs zero joint offsets and a1 >= 0")
        return cls(r1.d, r1.a, r2.d + r3.d, r2.a, r3.a, float(np.sign(r1.alpha)))

    def branch_sign(self, branch: str) -> float:
        """Sign of q3 on the named branch."""
        if branch not in BRANCHES:
            raise ValueError(f"unknown IK branch {branch!r}; choose one of {BRANCHES}")
        up = -self.pitch_sign
        return up if branch == "up" else -up

    def _plane(self, r):
        """Planar target (u, w) of the two pitch links, and the radial distance."""
        rho2 = r[0] ** 2 + r[1] ** 2 - self.lateral**2
        rho = ca.sqrt(rho2)
        u = rho - self.a1
        w = self.pitch_sign * (r[2] - self.z0)
        return u, w, rho

    def radicand(self, r):
        """``(l2 + l3)^2 - |p|^2``: zero at full stretch, negative out of reach."""
        u, w, _ = self._plane(r)
        return (self.l2 + self.l3) ** 2 - (u**2 + w**2)

    def inner_radicand(self, r):
        """``|p|^2 - (l2 - l3)^2``: zero when the arm is folded onto itself."""
        u, w, _ = self._plane(r)
        return (u**2 + w**2) - (self.l2 - self.l3) ** 2

    def solve(self, r, branch: str = "up", root=None):
        """Joint angles reaching ``r``.

        q3 = 2 atan2(sigma sqrt(h_out), sqrt(h_in)) (the half-angle form of the law of
        cosines, accurate at both ends of its range). ``root`` replaces ``sigma sqrt(h_out)``
        by a signed root that is smooth along a path touching the workspace boundary.
        """
        u, w, rho = self._plane(r)
        if root is None:
            root = self.branch_sign(branch) * ca.sqrt(ca.fmax(self.radicand(r), 0))
        q3 = 2 * ca.atan2(root, ca.sqrt(ca.fmax(self.inner_radicand(r), 0)))
        q2 = ca.atan2(w, u) - ca.atan2(self.l3 * ca.sin(q3), self.l2 + self.l3 * ca.cos(q3))
        q1 = ca.atan2(r[1], r[0]) - ca.atan2(self.lateral, rho)
        return ca.vertcat(q1, q2, q3)
