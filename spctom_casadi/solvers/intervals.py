"""One interval of the direct transcription, as CasADi SX expressions: the exact states of
the chain of integrators along the interval (the triple integrator 2.61, or the quadruple
one of the linear pseudo-jerk), the defects, and the normalized second- and third-order limit
rows at the interval's fractions (thesis 2.31, 2.37-2.41).

The row coefficients come from a callable ``coefficients(k, s) -> (K2, K3)``: the coefficient
Function at s for the NLP itself, or its second-order Taylor expansion about the current s
for the derivative code of :mod:`.nlp_derivatives`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

STATES = {"constant": 3, "linear": 4, "jump": 4}  # (s, sd, sdd) or (s, sd, sdd, sddd) at every node


def interval_function(
    K: ca.Function, r2: int, r3: int, fractions: np.ndarray, control: str = "linear"
) -> ca.Function:
    """Defects and normalized row values of one interval (mapped over all N).

    ``control``: "constant", states (s, sd, sdd) and u the pseudo-jerk, whose rows are taken
    at every fraction including the end (the jerk jumps at the nodes); "linear", states
    (s, sd, sdd, sddd) and u the pseudo-snap, the jerk continuous, so its end row is the next
    interval's start row (the last node's is :func:`end_rows_function`)."""
    nx = STATES[control]
    x0, x1 = ca.SX.sym("x0", nx), ca.SX.sym("x1", nx)
    u, h = ca.SX.sym("u"), ca.SX.sym("h")
    prm = [ca.SX.sym(k, r) for k, r in (("mid2", r2), ("rng2", r2), ("mid3", r3), ("rng3", r3))]
    rows = interval_rows(lambda _k, s: K(s), x0, x1, u, h, prm, fractions, control)
    return ca.Function("interval", [x0, x1, u, h, *prm], list(rows))


def interval_rows(coefficients, x0, x1, u, h, prm, fractions, control: str):
    """One interval's defects, normalized second- and third-order rows (SX), with the row
    coefficients at the state of fraction k from ``coefficients(k, s)`` (K2, K3); ``prm``:
    the rows' mid-sums and ranges. The fractions whose rows exist are :func:`row_fractions`."""
    mid2, rng2, mid3, rng3 = prm
    second, third = [], []
    for k, f in enumerate(fractions):
        x = advance(x0, u, f * h)
        interior = k < len(fractions) - 1  # continuous rows: end = next interval's start
        if not (interior or control != "linear"):
            continue
        v2, v3 = row_values(coefficients(k, x[0]), *x[:3], x[3] if x0.numel() == 4 else u)
        if interior:
            second.append((2 * v2 - mid2) / rng2)
        third.append((2 * v3 - mid3) / rng3)
    defect = ca.vertcat(*advance(x0, u, h)) - x1
    if control == "jump":
        defect = defect[:3]
    return defect, ca.vertcat(*second), ca.vertcat(*third)


def row_fractions(fractions: np.ndarray, control: str) -> np.ndarray:
    """The fractions of an interval at which :func:`interval_rows` reads coefficients: all
    but the end for the linear form (its end row is the next interval's start row)."""
    return fractions[:-1] if control == "linear" else fractions


def end_rows_function(K: ca.Function, r3: int) -> ca.Function:
    """The third-order rows at the last node of the linear control (x = (s, sd, sdd, sddd))."""
    x, mid3, rng3 = ca.SX.sym("x", 4), ca.SX.sym("mid3", r3), ca.SX.sym("rng3", r3)
    return ca.Function("end_rows", [x, mid3, rng3], [end_rows(K(x[0]), x, mid3, rng3)])


def end_rows(coefficients, x, mid3, rng3):
    """The normalized third-order rows at state x = (s, sd, sdd, sddd) with the coefficients
    (K2, K3) at its s."""
    return (2 * row_values(coefficients, x[0], x[1], x[2], x[3])[1] - mid3) / rng3


def row_values(coefficients, s, sd, sdd, sddd):
    """The second- and third-order row values at one state with the row coefficients
    (K2, K3) at its s (constraints.py's row forms ``P sdd + Q sd^2 + R + S sd`` and
    ``a sddd + b sd sdd + c sd^3 + d sd + e sdd + f sd^2``, thesis 2.31 and 2.37-2.41)."""
    K2, K3 = coefficients
    v2 = K2[:, 0] * sdd + K2[:, 1] * sd**2 + K2[:, 2] + K2[:, 3] * sd
    v3 = (
        K3[:, 0] * sddd
        + K3[:, 1] * sd * sdd
        + K3[:, 2] * sd**3
        + K3[:, 3] * sd
        + K3[:, 4] * sdd
        + K3[:, 5] * sd**2
    )
    return v2, v3


def advance(x, u, tau) -> list:
    """Exact state of the chain of integrators after time tau with its last derivative u
    constant (the triple integrator 2.61 for 3 states, the quadruple one for 4): component k
    is ``sum_m x_m tau^(m-k) / (m-k)! + u tau^(n-k) / (n-k)!`` (m from k to n - 1)."""
    n = x.numel()
    coeffs = [x[m] for m in range(n)] + [u]
    out = []
    for k in range(n):  # Horner: c_k + tau (c_k+1 + tau / 2 (c_k+2 + ...))
        value = coeffs[n]
        for j in range(n - k - 1, -1, -1):
            value = coeffs[k + j] + tau * value / (j + 1)
        out.append(value)
    return out


def row_matrices(v, live, rows) -> tuple:
    """(K2, K3) of r2 x 4 and r3 x 6 row coefficients from the values ``v`` of the live
    outputs (the others are zero): the layout of :func:`.transcription.coefficient_data`."""
    r2, r3 = rows
    full = ca.SX.zeros(4 * r2 + 6 * r3)
    full[np.asarray(live).tolist()] = v
    return ca.reshape(full[: 4 * r2], 4, r2).T, ca.reshape(full[4 * r2 :], 6, r3).T
