"""An independent re-check of a plan: its limited quantities without the path coefficients.

The certificate (:meth:`~spctom_casadi.trajectory.Trajectory.check`) evaluates torques and
rates through the path coefficients A, B, Cg, a, b, c, d (thesis 2.31-2.41). This module gets
the same quantities by another route, as the foundation tests do:

- q(t) = q(s(t)) from the joint path's *positions* only, s(t) from each interval's own
  polynomial (:meth:`Trajectory.piece`, extended past its ends, so the one-sided values at
  the nodes keep central stencils);
- joint velocity, acceleration and jerk by central differences in time with steps EPS and
  2 EPS, combined by Richardson extrapolation ((4 D(EPS) - D(2 EPS)) / 3: the EPS^2 error
  term cancels);
- torques by the robot's inverse dynamics M qdd + C(qd, qd) + G (B-1), planned friction
  added; torque rates by the chain rule through that function (CasADi AD of the robot's
  inverse dynamics, fed the differenced qd, qdd, qddd).

Accuracy: below 1e-5 of each quantity's scale on the thesis's motions (0.5-8 s long); the
third difference's round-off grows like 1e-16 / EPS^3, so EPS is not made smaller.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from spctom_casadi.problem.limits import limit_ratio
from spctom_casadi.trajectory import DENSE_PER_INTERVAL, Trajectory

EPS = 1e-3  # [s] the step of the differences in time
_OFFSETS = np.arange(-4, 5)  # multiples of EPS: steps 1 and 2 of a third difference


def _differences(q: np.ndarray, e: int) -> tuple[np.ndarray, ...]:
    """First, second and third central differences of q (m, 9, n) with the step e EPS."""
    c = 4  # the offset-0 column
    d1 = (q[:, c + e] - q[:, c - e]) / (2 * e * EPS)
    d2 = (q[:, c + e] - 2 * q[:, c] + q[:, c - e]) / (e * EPS) ** 2
    d3 = (q[:, c + 2 * e] - 2 * q[:, c + e] + 2 * q[:, c - e] - q[:, c - 2 * e]) / (
        2 * (e * EPS) ** 3
    )
    return d1, d2, d3


def _inverse_dynamics(robot) -> ca.Function:
    """(q, qd, qdd, qddd) -> (torque, its time derivative), friction excluded."""
    q, qd, qdd, qddd = (ca.SX.sym(k, robot.n) for k in ("q", "qd", "qdd", "qddd"))
    tau = robot.inverse_dynamics(q, qd, qdd)
    rate = ca.jtimes(tau, ca.vertcat(q, qd, qdd), ca.vertcat(qd, qdd, qddd))
    return ca.Function("inverse_dynamics", [q, qd, qdd, qddd], [tau, rate])


def quantities(traj: Trajectory, i, tau) -> dict[str, np.ndarray]:
    """Every limited quantity (limits.KINDS names) at times t_i + tau, shape (m, n) each."""
    i, tau = np.atleast_1d(i), np.atleast_1d(np.asarray(tau, float))
    dyn = traj.dynamics
    tt = tau[:, None] + _OFFSETS * EPS
    s = traj.piece(i[:, None], tt)[0]
    path = ca.Function("q", [dyn.s], [dyn.q_expr]).map(s.size)
    q = np.asarray(path(s.ravel())).T.reshape(*s.shape, dyn.n)
    fine, coarse = _differences(q, 1), _differences(q, 2)
    qd, qdd, qddd = ((4 * f - c) / 3 for f, c in zip(fine, coarse, strict=True))
    ident = _inverse_dynamics(dyn.robot).map(s.shape[0])
    torque, rate = (np.asarray(v).T for v in ident(q[:, 4].T, qd.T, qdd.T, qddd.T))
    if dyn.plan_friction:  # the planned friction torque and its rate (dynamics.py)
        f = dyn.robot.friction
        torque = torque + f.coulomb * np.sign(qd) + f.viscous * qd
        rate = rate + f.viscous * qdd
    return {
        "torque": torque,
        "torque_rate": rate,
        "joint_velocity": qd,
        "joint_acceleration": qdd,
        "joint_jerk": qddd,
    }


def dense_quantities(traj: Trajectory, per_interval: int = DENSE_PER_INTERVAL) -> dict:
    """:func:`quantities` at the samples of ``traj.dense(per_interval)``, in its order."""
    N = traj.t.size - 1
    frac = np.linspace(0.0, 1.0, per_interval + 1)
    i = np.repeat(np.arange(N), frac.size)
    return quantities(traj, i, np.tile(frac, N) * np.diff(traj.t)[i])


def worst_ratios(
    traj: Trajectory, per_interval: int = DENSE_PER_INTERVAL
) -> dict[str, float | None]:
    """The worst ratio of every kind the plan's limits bound, by the independent route (None
    for a kind this module has no independent formula for)."""
    values = dense_quantities(traj, per_interval)
    return {
        k.name: float(limit_ratio(values[k.name], *k.bounds(traj.limits)).max())
        if k.name in values
        else None
        for k in traj.limits.kinds
    }
