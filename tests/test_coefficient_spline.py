"""The row coefficients' spline (spctom_casadi/solvers/coefficient_spline.py): the not-a-knot
cubic interpolant, against SciPy's, in both of its evaluations (the CasADi B-spline of the
virtual machine and the table of cubic pieces the compiled lookup reads)."""

import casadi as ca
import numpy as np
import pytest
from scipy import interpolate

from spctom_casadi.solvers.coefficient_spline import (
    KNOTS,
    CoefficientSpline,
    _recurrence,
    _solve_141,
)

GRID = np.linspace(0.0, 1.0, KNOTS)


def _values(m: int = 5, seed: int = 3) -> np.ndarray:
    """Smooth coefficient-like columns of different scales and shapes."""
    rng = np.random.default_rng(seed)
    w, phase, scale = rng.uniform(1, 12, m), rng.uniform(0, 6, m), 10.0 ** rng.uniform(-3, 3, m)
    return scale * (np.sin(np.outer(GRID, w) + phase) + np.exp(np.outer(GRID, w / 10)))


def _pieces(table: np.ndarray, s: np.ndarray, order: int) -> np.ndarray:
    """The table's cubic pieces (or their s-derivatives) at s in [0, 1], as the C reads them."""
    n = table.shape[0]
    j = np.minimum(np.floor(s * n).astype(int), n - 1)
    t = (s * n - j)[:, None]
    c0, c1, c2, c3 = (table[j, k] for k in range(4))
    return [
        c0 + t * (c1 + t * (c2 + t * c3)),
        n * (c1 + t * (2 * c2 + 3 * t * c3)),
        n * n * (2 * c2 + 6 * t * c3),
    ][order]


def test_the_spline_is_scipys_not_a_knot_cubic():
    # scipy.interpolate.make_interp_spline(k=3) with its default (not-a-knot) ends: an
    # independent fit. Tolerance 1e-11 of each column's scale: both solve the same banded
    # system in double precision (condition ~3), far below the fit's own error (~1e-7).
    y = _values()
    ref = interpolate.make_interp_spline(GRID, y, k=3)
    spline = CoefficientSpline(y)
    s = np.r_[np.random.default_rng(1).uniform(0, 1, 500), 0.0, 1.0, GRID[:3], GRID[-3:]]
    ours = np.array(spline.function.map(s.size)(s)).T
    scale = np.abs(y).max(axis=0)
    assert np.all(np.abs(ours - ref(s)).max(axis=0) <= 1e-11 * scale)
    for order in range(3):
        piece = _pieces(spline.table, s, order)
        expect = ref(s, nu=order)
        # the slopes and curvatures scale with the knot count (2000, 2000^2)
        assert np.all(np.abs(piece - expect).max(axis=0) <= 1e-11 * scale * 2000**order)


def test_the_casadi_spline_differentiates_like_the_table():
    # The virtual machine differentiates the B-spline by AD; the compiled lookup reads the
    # table's pieces: the same slopes and curvatures (through 1e-9 of their scale).
    y = _values(3, seed=8)
    spline = CoefficientSpline(y)
    s = ca.MX.sym("s")
    v = spline.function(s)
    d1 = ca.jacobian(v, s)
    F = ca.Function("kd", [s], [v, d1, ca.jacobian(d1, s)])
    points = np.array([0.1234, 0.5, 0.8765])
    for order in range(3):
        ad = np.array([np.asarray(F(x)[order]).ravel() for x in points])
        scale = np.abs(y).max(axis=0) * 2000**order
        assert np.all(np.abs(ad - _pieces(spline.table, points, order)).max(axis=0) <= 1e-9 * scale)


def test_the_tridiagonal_solve_and_its_scan():
    rng = np.random.default_rng(5)
    d = rng.standard_normal((300, 4))
    A = 4 * np.eye(300) + np.eye(300, k=1) + np.eye(300, k=-1)
    assert np.allclose(_solve_141(d), np.linalg.solve(A, d), rtol=0, atol=1e-13)
    a, b = rng.uniform(-0.25, 0.25, 50), rng.standard_normal((50, 2))
    x = b.copy()
    for i in range(1, 50):  # the recurrence, row by row
        x[i] = a[i] * x[i - 1] + b[i]
    assert np.allclose(_recurrence(a, b), x, rtol=0, atol=1e-14)


def test_too_few_points_are_refused():
    with pytest.raises(ValueError, match="at least 6"):
        CoefficientSpline(np.ones((5, 2)))
