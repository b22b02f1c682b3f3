"""One interval of the direct transcription, as CasADi SX expressions: the exact states of
the chain of integrators along the interval (the triple integrator 2.61, or the quadruple
one of the linear pseudo-jerk), the defects, and the normalized second- and third-order limit
rows at the interval's fractions (thesis 2.31, 2.37-2.41).

The row coefficients come from a callable ``coefficients(k, s) -> (K2, K3)``: the coefficient
Function at s for the NLP itself, or its second-order Taylor expansion about the current s
for the derivative code of :mod:`.nlp_derivatives`.

Between the check points (``between``, decision; docs/speed.md, "Seventh round"): a row
sampled at the fractions 0, 1/2, 1 lets the optimizer ride the limit at the samples and
bulge over it in between (by up to 1.3 % of the limit on the elbow, 2.7 % on the Panda),
which the dense check then finds and a back-off re-solve corrects. The default "vertex"
rows bound the bulge inside the NLP: each interior sample z_j of a normalized row is
replaced by ``z_j (1 + c_j)`` with ``c_j = (sqrt(beta^2 + eps^2) - eps) / 4`` and
``beta = z_{j+1} - z_{j-1}`` (:func:`vertex_rows`). The parabola through the three samples
peaks at ``z_j + beta^2 / (4 k)`` (``k = 2 (2 z_j - z_{j-1} - z_{j+1}) > 0``) when its
vertex lies between the outer two, i.e. when ``|beta| <= k``, so at most at
``z_j + |beta| / 4``; ``c_j`` is that slope term made smooth at ``beta = 0`` (where it is
exact, and where the rows of an active arc sit), short of it by at most ``eps / 4``: within
its rows, the parabola stays within ``1 + eps / 4 + c^2 / (1 + c)`` of the limit
(tests/test_vertex_rows.py). "samples" keeps the plain samples.

The state rows (joint velocity, tool speed: ``Q(s) sd^2``, functions of the state (s, sd)
alone; :mod:`spctom_casadi.problem.constraints`) are not parabolas between the samples (a
velocity arc's entry bulges 0.3 % over the limit where the three samples sit at it, twice
what the parabola through them says), but their rate at a point is a function of that
point's (s, sd, sdd), the same from both sides of a node. So under "vertex" each state row
at a check point is ``z (1 + c)`` with ``c = (sqrt(D^2 + eps^2) - eps) / 3`` and D its
change over the time between check points at its rate there (:func:`hull_rows`): where
both ends' rows hold, the Bezier points ``z0 + D0 / 3`` and ``z1 - D1 / 3`` of the cubic
Hermite between them are within ``1 + eps / 3 + c^2 / (1 + c)``, hence the cubic is (its
error against the true row: ~3e-5 of the limit on the arms). Where a row rides its limit
its rate is zero and the row is the sample.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

STATES = {"constant": 3, "linear": 4, "jump": 4}  # (s, sd, sdd) or (s, sd, sdd, sddd) at every node
BETWEEN = ("vertex", "samples")
# The smoothing of |beta| in the vertex rows, on rows normalized to [-1, 1]: exact at beta =
# 0 and short of |beta| / 4 by at most eps / 4 = 0.5 % of the limit (the dense check and the
# local back-off take what is left), with the row's curvature in beta 1 / (4 eps) = 12.5.
# Measured (docs/speed.md, "Seventh round"): 1e-3 makes Ipopt crawl (946 iterations on the
# elbow default), 0.03 and 0.05 leave back-offs; 0.015 and 0.02 take about as many
# iterations over the elbow cases, the arms and the robustness problems (726 / 716), 0.02
# the elbow default the fewest (23 against 29).
VERTEX_EPSILON = 0.02
# The smoothing of |D| in the state rows' hull rows: short of |D| / 3 by at most eps / 3 =
# 0.17 % of the limit. Measured on the UR5 / Panda benchmark (docs/speed.md, "Eighth round"):
# 0.002 24 / 31 iterations, 0.005 26 / 29, 0.01 43 / 48; over 16 velocity-limited arm
# cases 0.002 / 0.003 / 0.005 / 0.0075 597 / 589 / 558 / 570 (the vertex rows 635).
HULL_EPSILON = 0.005
NO_STATE_ROWS = np.zeros(0, dtype=int)  # an NLP without state rows


def interval_function(
    K: ca.Function,
    r2: int,
    r3: int,
    fractions: np.ndarray,
    control: str = "linear",
    between: str = "vertex",
    state: np.ndarray = NO_STATE_ROWS,
) -> ca.Function:
    """Defects and normalized row values of one interval (mapped over all N).

    ``control``: "constant", states (s, sd, sdd) and u the pseudo-jerk, whose rows are taken
    at every fraction including the end (the jerk jumps at the nodes); "linear", states
    (s, sd, sdd, sddd) and u the pseudo-snap, the jerk continuous, so its end row is the next
    interval's start row (the last node's is :func:`end_rows_function`). ``between``: the
    interior rows as "vertex" rows or plain "samples" (module docstring)."""
    nx = STATES[control]
    x0, x1 = ca.SX.sym("x0", nx), ca.SX.sym("x1", nx)
    u, h = ca.SX.sym("u"), ca.SX.sym("h")
    prm = [ca.SX.sym(k, r) for k, r in (("mid2", r2), ("rng2", r2), ("mid3", r3), ("rng3", r3))]
    rows = interval_rows(lambda _k, s: K(s), x0, x1, u, h, prm, fractions, control, between, state)
    return ca.Function("interval", [x0, x1, u, h, *prm], list(rows))


def interval_rows(
    coefficients, x0, x1, u, h, prm, fractions, control: str, between: str, state: np.ndarray
):
    """One interval's defects, normalized second- and third-order rows (SX): the rows of
    :func:`limit_rows` on the values of :func:`point_rows` at each :func:`point_states`,
    with the row coefficients at point k from ``coefficients(k, s)`` (K2, K3)."""
    points = point_states(x0, u, h, fractions, control, between)
    spacing = fractions[1] - fractions[0]
    values = [
        point_rows(coefficients(k, y[0]), y, prm, state, spacing) for k, y in enumerate(points)
    ]
    second, third, change = ([v[i] for v in values] for i in range(3))
    rows = limit_rows(second, third, change, state, control, between)
    return (interval_defect(x0, x1, u, h, control), *rows)


def point_states(x0, u, h, fractions, control: str, between: str) -> list[ca.SX]:
    """(s, sd, sdd, sddd, h) at each fraction of :func:`row_fractions` of the interval (the
    pseudo-jerk u itself for the constant form; the step h, for the state rows' change)."""
    out = []
    for f in row_fractions(fractions, control, between):
        x = advance(x0, u, f * h)
        out.append(ca.vertcat(*x[:3], x[3] if x0.numel() == 4 else u, h))
    return out


def point_rows(coefficients, y, prm, state: np.ndarray, spacing: float):
    """At one point y = (s, sd, sdd, sddd, h) with the row coefficients (K2, K3) there: the
    normalized second- and third-order rows, and the state rows' change over ``spacing``
    of the interval at their rate there (:func:`state_row_change`); ``prm``: the rows'
    mid-sums and ranges."""
    mid2, rng2, mid3, rng3 = prm
    v2, v3 = row_values(coefficients, y[0], y[1], y[2], y[3])
    change = state_row_change(coefficients[0], y, rng2, state, spacing)
    return (2 * v2 - mid2) / rng2, (2 * v3 - mid3) / rng3, change


def state_row_change(K2, y, rng2, state: np.ndarray, spacing: float):
    """The normalized state rows' rate at y = (s, sd, sdd, sddd, h) times the time
    ``spacing * h`` between check points: ``2 (Q_s sd^2 + 2 Q sdd) sd / rng`` per row
    (constraints.py's ``d/dt (Q sd^2)``), the cubic Hermite's slope in the fraction."""
    if state.size == 0:
        return ca.SX(0, 1)
    i = state.tolist()
    sd, sdd = y[1], y[2]
    rate = (K2[i, 4] * sd**2 + 2 * K2[i, 1] * sdd) * sd
    return 2 * spacing * y[4] * rate / rng2[i]


def limit_rows(
    second: list, third: list, change: list, state: np.ndarray, control: str, between: str
) -> tuple[ca.SX, ca.SX]:
    """The NLP's rows from the point values of :func:`point_rows`: the vertex rows and the
    state rows' hull rows (or the samples), the second-order ones short of the interval's
    end (the next interval's start row), and so the third-order ones of the linear form."""
    m = len(second) - (control != "linear" or between == "vertex")  # rows short of the end
    if between == "vertex":
        vertex = vertex_rows(second)
        second = [hull_rows(*p, state) for p in zip(second, vertex, change, strict=True)]
        third = vertex_rows(third)
    keep = third[:m] if control == "linear" else third
    return ca.vertcat(*second[:m]), ca.vertcat(*keep)


def hull_rows(z, vertex, change, state: np.ndarray):
    """The second-order rows at one point: the vertex row (:func:`vertex_rows`), except
    for the state rows, ``z (1 + c)`` with ``c = (sqrt(D^2 + eps^2) - eps) / 3`` and D their
    change over the spacing (:func:`state_row_change`; module docstring)."""
    if state.size == 0:
        return vertex
    c = (ca.sqrt(change**2 + HULL_EPSILON**2) - HULL_EPSILON) / 3
    out = ca.SX(vertex)
    out[state.tolist()] = z[state.tolist()] * (1 + c)
    return out


def interval_defect(x0, x1, u, h, control: str):
    """The exact end state of the interval less the next node (s, sd, sdd only for the
    jumping jerk)."""
    defect = ca.vertcat(*advance(x0, u, h)) - x1
    return defect[:3] if control == "jump" else defect


def vertex_rows(z: list) -> list:
    """The rows at equally spaced fractions with each interior sample z_j replaced by its
    vertex row ``z_j (1 + c_j)``, ``c_j = (sqrt(beta^2 + eps^2) - eps) / 4``, ``beta = z_{j+1}
    - z_{j-1}`` (module docstring): with |z_{j-1}|, |row|, |z_{j+1}| <= 1 the parabola
    through the three samples stays within ``1 + eps / 4 + c^2 / (1 + c)`` between them
    (the last term the product form's own slack: |z_j| <= 1 / (1 + c) against 1 - c; a
    product, not a sum, so that one row bounds both sides of the limit)."""
    out = [z[0]]
    for j in range(1, len(z) - 1):
        beta = z[j + 1] - z[j - 1]
        out.append(z[j] * (1 + (ca.sqrt(beta**2 + VERTEX_EPSILON**2) - VERTEX_EPSILON) / 4))
    return out + [z[-1]]


def row_fractions(fractions: np.ndarray, control: str, between: str = "vertex") -> np.ndarray:
    """The fractions of an interval at which :func:`interval_rows` reads coefficients: all,
    except the end for the linear form's plain samples (its end row is the next interval's
    start row; the vertex rows need the end value within the interval)."""
    return fractions[:-1] if control == "linear" and between == "samples" else fractions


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
    """(K2, K3) of r2 x 5 and r3 x 6 row coefficients from the values ``v`` of the live
    outputs (the others are zero): the layout of :func:`.transcription.coefficient_data`."""
    r2, r3 = rows
    full = ca.SX.zeros(5 * r2 + 6 * r3)
    full[np.asarray(live).tolist()] = v
    return ca.reshape(full[: 5 * r2], 5, r2).T, ca.reshape(full[5 * r2 :], 6, r3).T
