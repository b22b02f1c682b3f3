"""Inverse dynamics of a URDF serial chain by the recursive Newton-Euler algorithm, in CasADi.

The same physics as the terms of (B-1), ``T = M(q) qdd + C(qd, qd) + G(q)``, but computed by
one outward pass (link velocities and accelerations) and one inward pass (link forces and
moments), in link frames (Craig, *Introduction to Robotics*, ch. 6; Featherstone, *Rigid Body
Dynamics Algorithms*, 5.3). Its expression grows as O(n) in the number of joints, where M(q)
from chain Jacobians and the Christoffel symbols by AD grow as O(n^3) or more: a 7-axis arm's
path coefficients (:class:`~spctom_casadi.problem.dynamics.PathDynamics`, every field with
its s-derivatives) take ~5300 SX operations this way, against ~72000 from M and the
Christoffels (the torques alone: ~1200 against ~57000).

The model's definition stays M, the Christoffel symbols (B-8) and G
(:class:`~spctom_casadi.model.robot.Robot`); this is a second, cheaper route to the same
torques, checked against it in tests/test_rnea.py. Gravity enters as an upward acceleration
of the base (``with_gravity=False`` drops it: the torques ``M qdd + C(qd, qd)`` exactly, with
no ``G - G`` cancellation). The chain is the one :func:`~spctom_casadi.model.urdf.parse_urdf`
builds: per moving joint, its origin in the previous segment, its axis in its own frame, and
the rigid body it drives (mass, centre of mass, inertia about it, in its frame).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from spctom_casadi.model.kinematics import axis_rotation

if TYPE_CHECKING:  # urdf.py imports this module to give its robots the recursive route
    from spctom_casadi.model.urdf import Chain

Expr = ca.SX


def _cross(a, b):
    return ca.vertcat(
        a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]
    )


def _outward(chain: Chain, q, qd, qdd, base_acceleration):
    """Per joint: (R, p) of its frame in the previous one, the force F and moment N (about
    the centre of mass) that move its body, in its frame (Craig 6.45-6.53)."""
    w, dw, a = ca.SX.zeros(3), ca.SX.zeros(3), ca.SX(ca.DM(base_acceleration))
    out = []
    for i, j in enumerate(chain.joints):
        R0, p0, z = ca.DM(j.origin[:3, :3]), ca.DM(j.origin[:3, 3]), ca.DM(j.axis)
        prismatic = j.kind == "prismatic"
        R = R0 if prismatic else ca.mtimes(R0, axis_rotation(j.axis, q[i]))
        p = p0 + ca.mtimes(R0, z) * q[i] if prismatic else ca.SX(p0)
        Rt = R.T
        a = ca.mtimes(Rt, a + _cross(dw, p) + _cross(w, _cross(w, p)))
        w, dw = ca.mtimes(Rt, w), ca.mtimes(Rt, dw)
        if prismatic:
            a = a + 2 * _cross(w, z * qd[i]) + z * qdd[i]
        else:
            dw = dw + _cross(w, z * qd[i]) + z * qdd[i]
            w = w + z * qd[i]
        body = j.body
        c, inertia = ca.DM(body.com), ca.DM(body.inertia)
        ac = a + _cross(dw, c) + _cross(w, _cross(w, c))
        F = body.mass * ac
        N = ca.mtimes(inertia, dw) + _cross(w, ca.mtimes(inertia, w))
        out.append((R, p, F, N))
    return out


def rnea(
    chain: Chain,
    q: Expr,
    qd: Expr,
    qdd: Expr,
    gravity: Sequence[float] = (0.0, 0.0, -9.81),
    with_gravity: bool = True,
) -> Expr:
    """Joint torques (forces for prismatic joints) ``M qdd + C(qd, qd) [+ G]`` of the chain
    at (q, qd, qdd), as an SX column (:func:`rnea_function` for numbers)."""
    q, qd, qdd = (ca.vec(ca.SX(x)) for x in (q, qd, qdd))
    base = -np.asarray(gravity, float) if with_gravity else np.zeros(3)
    links = _outward(chain, q, qd, qdd, base)
    n = len(chain.joints)
    tau = [None] * n
    f, m = ca.SX.zeros(3), ca.SX.zeros(3)
    for i in range(n - 1, -1, -1):
        _, _, F, N = links[i]
        c = ca.DM(chain.joints[i].body.com)
        if i + 1 < n:  # what the next link pulls on this one, in this link's frame
            R_next, p_next = links[i + 1][0], links[i + 1][1]
            f_next, m_next = ca.mtimes(R_next, f), ca.mtimes(R_next, m)
            m = N + m_next + _cross(c, F) + _cross(p_next, f_next)
            f = f_next + F
        else:
            f, m = F, N + _cross(c, F)
        axis = ca.DM(chain.joints[i].axis)
        tau[i] = ca.dot(axis, f if chain.joints[i].kind == "prismatic" else m)
    return ca.vertcat(*tau)


def rnea_function(chain: Chain, gravity: Sequence[float] = (0.0, 0.0, -9.81)) -> ca.Function:
    """``rnea(q, qd, qdd)``: the torques with gravity, as a CasADi Function (numeric use)."""
    n = len(chain.joints)
    q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
    return ca.Function("rnea", [q, qd, qdd], [rnea(chain, q, qd, qdd, gravity)])
