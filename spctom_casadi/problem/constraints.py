"""Every limit as rows linear in the path's pseudo-acceleration and pseudo-jerk.

Second-order rows (torque (2.37), joint velocity and joint acceleration), per row r::

    lo_r <= P_r(s) sdd + Q_r(s) sd^2 + R_r(s) + S_r(s) sd <= hi_r

- torque: P = A, Q = B, R = Cg + Fc, S = Fv (Fc, Fv: friction, when planned with it; S = 0
  otherwise, and only then are the rows linear in x = sd^2, as the PCTOM and VLC need);
- joint acceleration ``qdd = q' sdd + q'' sd^2``: P = q', Q = q'', R = 0;
- joint velocity ``|q' sd| <= v``, squared to stay linear in x = sd^2: P = 0, Q = q'^2,
  R = 0, bounds [-v^2, v^2];
- tool speed ``|r' sd| <= v_tool`` (r the tool point), squared likewise: one row, P = 0,
  Q = |r'|^2, R = 0, bounds [-v_tool^2, v_tool^2].

Third-order rows (torque rate (2.31) and joint jerk), per row r::

    lo_r <= a_r sddd + b_r sd sdd + c_r sd^3 + d_r sd + e_r sdd + f_r sd^2 <= hi_r

- torque rate: (a, b, c, d) of PathDynamics, e = Fv, f = dFv (viscous friction's rate);
- joint jerk ``q' sddd + 3 q'' sd sdd + q''' sd^3`` (the corrected (2.25)).

The PCTOM, the velocity limit curves and the transcription all read these rows, so a new
kind of limit is added here once. Inputs may be numpy arrays (m, n) on a grid or CasADi
column vectors for one symbolic s.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from spctom_casadi.problem.limits import Limits


@dataclass
class Rows:
    """Stacked rows: coefficient arrays (m, r) or CasADi (r, 1), bounds (r,), names (r,)."""

    coeffs: tuple
    lo: np.ndarray
    hi: np.ndarray
    names: tuple[str, ...]


def _cat(parts, symbolic: bool):
    return ca.vertcat(*parts) if symbolic else np.hstack(parts)


def _zeros_like(x, symbolic: bool):
    return ca.SX.zeros(x.shape) if symbolic else np.zeros_like(x)


def second_order_bounds(limits: Limits) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """(lo, hi, names) of the second-order rows, in the order of :func:`second_order`."""
    lo, hi, names = [limits.torque_min], [limits.torque_max], ["torque"] * limits.n
    for name, bound, power in (
        ("joint_acceleration", limits.acceleration_max, 1),
        ("joint_velocity", limits.velocity_max, 2),
    ):
        if bound is not None:
            lo, hi = lo + [-(bound**power)], hi + [bound**power]
            names += [name] * limits.n
    if limits.tool_speed_max is not None:
        lo, hi = lo + [[-(limits.tool_speed_max**2)]], hi + [[limits.tool_speed_max**2]]
        names += ["tool_speed"]
    return np.concatenate(lo), np.concatenate(hi), tuple(names)


def third_order_bounds(limits: Limits) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """(lo, hi, names) of the third-order rows, in the order of :func:`third_order`."""
    lo, hi, names = [], [], []
    if limits.has_jerk:
        lo, hi, names = [limits.jerk_min], [limits.jerk_max], ["torque_rate"] * limits.n
    if limits.joint_jerk_max is not None:
        lo, hi = lo + [-limits.joint_jerk_max], hi + [limits.joint_jerk_max]
        names += ["joint_jerk"] * limits.n
    if not lo:
        return np.zeros(0), np.zeros(0), ()
    return np.concatenate(lo), np.concatenate(hi), tuple(names)


def second_order(co, limits: Limits) -> Rows:
    """(P, Q, R) rows of torque, joint acceleration and joint velocity limits."""
    sym = isinstance(co.A, ca.SX)
    zero = _zeros_like(co.dq, sym)
    P, Q, R, S = [co.A], [co.B], [co.Cg + co.Fc], [co.Fv]
    if limits.acceleration_max is not None:
        P, Q, R, S = P + [co.dq], Q + [co.ddq], R + [zero], S + [zero]
    if limits.velocity_max is not None:
        P, Q, R, S = P + [zero], Q + [co.dq * co.dq], R + [zero], S + [zero]
    if limits.tool_speed_max is not None:
        speed2 = ca.sumsqr(co.dr) if sym else np.sum(co.dr**2, axis=1, keepdims=True)
        one = _zeros_like(speed2, sym)
        P, Q, R, S = P + [one], Q + [speed2], R + [one], S + [one]
    return Rows(tuple(_cat(x, sym) for x in (P, Q, R, S)), *second_order_bounds(limits))


def third_order(co, limits: Limits) -> Rows:
    """(a, b, c, d) rows of torque-rate and joint-jerk limits (empty without either)."""
    sym = isinstance(co.A, ca.SX)
    parts, zero = [], _zeros_like(co.dq, sym)
    if limits.has_jerk:
        parts.append((co.a, co.b, co.c, co.d, co.Fv, co.dFv))
    if limits.joint_jerk_max is not None:
        parts.append((co.dq, 3 * co.ddq, co.dddq, zero, zero, zero))
    coeffs = tuple(_cat([p[k] for p in parts], sym) for k in range(6)) if parts else ()
    return Rows(coeffs, *third_order_bounds(limits))


def second_order_values(rows: Rows, sd, sdd):
    """Row values on a grid: P sdd + Q sd^2 + R + S sd, shape (m, r)."""
    P, Q, R, S = rows.coeffs
    sd, sdd = np.asarray(sd)[:, None], np.asarray(sdd)[:, None]
    return P * sdd + Q * sd**2 + R + S * sd


def third_order_values(rows: Rows, sd, sdd, sddd):
    """Row values on a grid: a sddd + b sd sdd + c sd^3 + d sd + e sdd + f sd^2, (m, r)."""
    a, b, c, d, e, f = rows.coeffs
    sd, sdd, sddd = (np.asarray(x)[:, None] for x in (sd, sdd, sddd))
    return a * sddd + b * sd * sdd + c * sd**3 + d * sd + e * sdd + f * sd**2


def linear_in_x(rows: Rows):
    """(P, Q, R) of second-order rows without an sd term, as the PCTOM and VLC need."""
    P, Q, R, S = rows.coeffs
    if np.any(S != 0):
        raise ValueError(
            "viscous friction in the planned torque is linear in sd, not in "
            "sd^2: the PCTOM and the velocity limit curve cannot take it (plan "
            "with the transcription, or without plan_friction)"
        )
    return P, Q, R
