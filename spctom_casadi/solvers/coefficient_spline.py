"""The row coefficients as a cubic spline in s: what the transcription's NLP reads of the path.

The spline is the not-a-knot cubic interpolant through the exact coefficient values on
:data:`KNOTS` equally spaced points of [0, 1] (the decision and its accuracy:
:func:`~spctom_casadi.solvers.transcription.coefficient_function`). It is written here as a
uniform cubic B-spline, control points P_0 .. P_(K+1) on the knots ``(i - 3) h``, so that
the same spline has two evaluations that agree to round-off:

- :meth:`CoefficientSpline.function`, a CasADi B-spline Function, for the NLP on the CasADi
  virtual machine;
- :meth:`CoefficientSpline.table`, its cubic pieces, which the compiled per-interval code
  reads (:mod:`.pieces`): the compiled code then holds no path data, and one library serves
  every path of a problem shape.

Fitting the control points is a tridiagonal solve with two not-a-knot rows, done here in
numpy in a few vectorized passes (:func:`_recurrence`) instead of CasADi's interpolant fit
(a sparse QR per path: 15-40 ms for 30-50 coefficients).
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

KNOTS = 2001  # points of the fit; its worst error ~1e-7 of each coefficient's maximum
# the uniform cubic B-spline's pieces: f(t) = [1 t t^2 t^3] BASIS [P_j .. P_(j+3)], t in [0, 1]
BASIS = np.array([[1, 4, 1, 0], [-3, 0, 3, 0], [3, -6, 3, 0], [-1, 3, -3, 1]]) / 6.0


def _recurrence(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x_0 = b_0, x_i = a_i x_(i-1) + b_i along axis 0, by a doubling scan: after k passes
    x_i holds the terms of the 2^k rows before it. Here |a_i| <= 1/4, so the products of
    the a's fall below 1e-17 after five passes and the scan stops (exact to rounding)."""
    A, B = np.array(a, float), np.array(b, float)
    A[0] = 0.0
    step = 1
    while step < A.size and np.max(np.abs(A[step:])) > 1e-18:
        B[step:] = B[step:] + A[step:, None] * B[:-step]
        A[step:] = A[step:] * A[:-step]
        step *= 2
    return B


@functools.cache
def _thomas_factors(size: int) -> np.ndarray:
    """The forward-sweep factors c'_i of tridiag(1, 4, 1) (path-independent)."""
    c = np.empty(size)
    c[0] = 0.25
    for i in range(1, size):
        c[i] = 1.0 / (4.0 - c[i - 1])
    return c


def _solve_141(d: np.ndarray) -> np.ndarray:
    """x with x_(i-1) + 4 x_i + x_(i+1) = d_i (columns of d), by the Thomas algorithm."""
    c = _thomas_factors(d.shape[0])
    forward = _recurrence(-c, c[:, None] * d)
    return _recurrence(-c[::-1], forward[::-1])[::-1]


def control_points(values: np.ndarray) -> np.ndarray:
    """The control points (K + 2, m) of the not-a-knot cubic B-spline through ``values``
    (K, m) on the uniform grid. Interpolation: ``(P_i + 4 P_(i+1) + P_(i+2)) / 6 = y_i``;
    not-a-knot (the third derivative continuous at the second and the last but one point)
    with the first three rows gives ``P_2 = (8 y_1 - y_0 - y_2) / 6`` (and the mirror image
    at the end), which leaves a tridiagonal system for P_3 .. P_(K-2)."""
    y = np.asarray(values, float)
    K = y.shape[0]
    if K < 6:
        raise ValueError(f"the coefficient spline needs at least 6 points, got {K}")
    P = np.empty((K + 2, y.shape[1]))
    P[2] = (8 * y[1] - y[0] - y[2]) / 6
    P[K - 1] = (8 * y[K - 2] - y[K - 1] - y[K - 3]) / 6
    rhs = 6 * y[2 : K - 2]
    rhs[0] -= P[2]
    rhs[-1] -= P[K - 1]
    P[3 : K - 1] = _solve_141(rhs)
    P[1] = 6 * y[1] - 4 * P[2] - P[3]
    P[0] = 6 * y[0] - 4 * P[1] - P[2]
    P[K] = 6 * y[K - 2] - 4 * P[K - 1] - P[K - 2]
    P[K + 1] = 6 * y[K - 1] - 4 * P[K] - P[K - 1]
    return P


class CoefficientSpline:
    """The cubic spline through ``values`` (KNOTS, m) on ``np.linspace(0, 1, KNOTS)``."""

    def __init__(self, values: np.ndarray) -> None:
        self.points = control_points(values)
        self.knots, self.outputs = values.shape

    @functools.cached_property
    def function(self) -> ca.Function:
        """s -> the m values, as a CasADi B-spline (zero outside [0, 1]: callers clamp s)."""
        h = 1.0 / (self.knots - 1)
        knots = (np.arange(self.knots + 6) - 3.0) * h
        coeffs = self.points.ravel().tolist()  # control point by control point, m each
        spline = ca.Function.bspline("K_bspline", [knots.tolist()], coeffs, [3], self.outputs)
        # a B-spline node has no SX form: called on SX (the interval expressions), it must
        # stay a call node
        s = ca.MX.sym("s")
        return ca.Function("K", [s], [spline(s)], {"never_inline": True})

    @functools.cached_property
    def table(self) -> np.ndarray:
        """The cubic pieces, (KNOTS - 1, 4, m) C-contiguous: on interval j, value ``c0 + t
        (c1 + t (c2 + t c3))`` at ``s = (j + t) h``."""
        P = self.points
        shifted = np.stack([P[k : k + self.knots - 1] for k in range(4)], axis=1)
        return np.ascontiguousarray(np.einsum("ck,jkm->jcm", BASIS, shifted))
