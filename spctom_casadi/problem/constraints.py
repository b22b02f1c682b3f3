"""Every limit as rows linear in the path's pseudo-acceleration and pseudo-jerk.

Second-order rows (torque (2.37), joint velocity and joint acceleration), per row r::

    lo_r <= P_r(s) sdd + Q_r(s) sd^2 + R_r(s) + S_r(s) sd <= hi_r

- torque: P = A, Q = B, R = Cg + Fc, S = Fv (Fc, Fv: friction, when planned with it; S = 0
  otherwise, and only then are the rows linear in x = sd^2, as the PCTOM and VLC need);
- joint acceleration ``qdd = q' sdd + q'' sd^2``: P = q', Q = q'', R = 0;
- joint velocity ``|q' sd| <= v``, squared to stay linear in x = sd^2: P = 0, Q = q'^2,
  R = 0, bounds [-v^2, v^2];
- tool speed ``|r' sd| <= v_tool`` (r the tool point), squared likewise: one row, P = 0,
  Q = |r'|^2, R = 0, bounds [-v_tool^2, v_tool^2];
- tool acceleration ``r' sdd + r'' sd^2`` per axis of the base frame: three rows, P = r',
  Q = r'', R = 0, bounds [-a_tool, a_tool].

Third-order rows (torque rate (2.31) and joint jerk), per row r::

    lo_r <= a_r sddd + b_r sd sdd + c_r sd^3 + d_r sd + e_r sdd + f_r sd^2 <= hi_r

- torque rate: (a, b, c, d) of PathDynamics, e = Fv, f = dFv (viscous friction's rate);
- joint jerk ``q' sddd + 3 q'' sd sdd + q''' sd^3`` (the corrected (2.25)).

State rows: the joint velocity and tool speed rows bound a function of the state (s, sd)
alone, ``Q(s) sd^2``, so their time derivative at a point is a function of that point's
(s, sd, sdd): ``d/dt (Q sd^2) = (Q_s sd^2 + 2 Q sdd) sd`` with ``Q_s = dQ/ds``
(:func:`state_row_slopes`; the transcription bounds them between its check points by it).

The PCTOM, the velocity limit curves and the transcription all read these rows: a new kind
of limit is a row of :data:`spctom_casadi.problem.limits.KINDS` plus its formula here
(:data:`ROW_FORMULAS`). Inputs may be numpy arrays (m, n) on a grid or CasADi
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


def _torque(co, zero):
    return co.A, co.B, co.Cg + co.Fc, co.Fv


def _joint_acceleration(co, zero):
    return co.dq, co.ddq, zero, zero


def _joint_velocity(co, zero):
    return zero, co.dq * co.dq, zero, zero


def _torque_rate(co, zero):
    return co.a, co.b, co.c, co.d, co.Fv, co.dFv


def _joint_jerk(co, zero):
    return co.dq, 3 * co.ddq, co.dddq, zero, zero, zero


def _tool_speed(co, zero):
    """|dr/ds sd| <= v squared (one row): P = 0, Q = |dr/ds|^2, R = S = 0, linear in x = sd^2."""
    if isinstance(co.dr, ca.SX):
        speed2 = ca.sumsqr(co.dr)
        return speed2 * 0, speed2, speed2 * 0, speed2 * 0
    speed2 = np.sum(co.dr**2, axis=1, keepdims=True)
    none = np.zeros_like(speed2)
    return none, speed2, none, none


def _tool_acceleration(co, zero):
    """r' sdd + r'' sd^2 per Cartesian axis (3 rows): P = r', Q = r'', R = S = 0."""
    none = co.dr * 0
    return co.dr, co.ddr, none, none


# Per kind of limit (limits.KINDS): its row coefficients, (P, Q, R, S) for order 2 or
# (a, b, c, d, e, f) for order 3, and the power its bound is raised to in the row.
ROW_FORMULAS = {
    "torque": (_torque, 1),
    "torque_rate": (_torque_rate, 1),
    "joint_acceleration": (_joint_acceleration, 1),
    "joint_velocity": (_joint_velocity, 2),  # |q' sd| <= v squared: linear in x = sd^2
    "joint_jerk": (_joint_jerk, 1),
    "tool_speed": (_tool_speed, 2),
    "tool_acceleration": (_tool_acceleration, 1),
}


# The state rows' kinds (module docstring) and dQ/ds of their rows: joint velocity 2 q' q'',
# tool speed 2 r' . r''.
STATE_ROW_SLOPES = {
    "joint_velocity": lambda co, sym: 2 * co.dq * co.ddq,
    "tool_speed": lambda co, sym: (
        2 * ca.dot(co.dr, co.ddr) if sym else 2 * np.sum(co.dr * co.ddr, axis=1, keepdims=True)
    ),
}


def state_rows(limits: Limits) -> np.ndarray:
    """Indices, among the second-order rows (:func:`second_order`), of the state rows."""
    names = row_bounds(limits, 2)[2]
    return np.flatnonzero([name in STATE_ROW_SLOPES for name in names])


def state_row_slopes(co, limits: Limits):
    """dQ/ds of every second-order row, zero except for the state rows (module docstring):
    (m, r2) on a grid, a CasADi (r2, 1) for one symbolic s."""
    sym = isinstance(co.A, ca.SX)
    parts = []
    for kind in (k for k in limits.kinds if k.order == 2):
        if kind.name in STATE_ROW_SLOPES:
            parts.append(STATE_ROW_SLOPES[kind.name](co, sym))
        else:
            size = kind.rows(limits.n)
            parts.append(ca.SX.zeros(size) if sym else np.zeros((co.dq.shape[0], size)))
    if not parts:
        return ca.SX.zeros(0) if sym else np.zeros((co.dq.shape[0], 0))
    return _cat(parts, sym)


def row_bounds(limits: Limits, order: int) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """(lo, hi, names) of the rows of one order, in the order of :data:`limits.KINDS`."""
    lo, hi, names = [], [], []
    for kind in limits.kinds:
        if kind.order != order:
            continue
        power = ROW_FORMULAS[kind.name][1]
        size = (kind.rows(limits.n),)  # a scalar bound holds for each of its rows
        k_lo, k_hi = (np.broadcast_to(b, size) for b in kind.bounds(limits))
        lo.append(-(np.abs(k_lo) ** power) if power != 1 else k_lo)
        hi.append(k_hi**power)
        names += [kind.name] * kind.rows(limits.n)
    if not lo:
        return np.zeros(0), np.zeros(0), ()
    return np.concatenate(lo), np.concatenate(hi), tuple(names)


def second_order_bounds(limits: Limits) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """(lo, hi, names) of the second-order rows, in the order of :func:`second_order`."""
    return row_bounds(limits, 2)


def third_order_bounds(limits: Limits) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """(lo, hi, names) of the third-order rows, in the order of :func:`third_order`."""
    return row_bounds(limits, 3)


def rows(co, limits: Limits, order: int) -> Rows:
    """The rows of one order for every kind the limits bound (coefficients side by side)."""
    sym = isinstance(co.A, ca.SX)
    zero = _zeros_like(co.dq, sym)
    parts = [ROW_FORMULAS[k.name][0](co, zero) for k in limits.kinds if k.order == order]
    coeffs = tuple(_cat([p[k] for p in parts], sym) for k in range(len(parts[0]))) if parts else ()
    return Rows(coeffs, *row_bounds(limits, order))


def second_order(co, limits: Limits) -> Rows:
    """(P, Q, R, S) rows of torque, joint acceleration and joint velocity limits."""
    return rows(co, limits, 2)


def third_order(co, limits: Limits) -> Rows:
    """(a, b, c, d, e, f) rows of torque-rate and joint-jerk limits (empty without either)."""
    return rows(co, limits, 3)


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
