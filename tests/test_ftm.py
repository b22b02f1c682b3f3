"""Tests for the Flexible Tolerance Method in spctom_casadi.solvers.ftm.optimizer (thesis Appendix
A).

Tolerances. The FTM is a Nelder-Mead search: derivative-free, linearly convergent, and its
polyhedron tends to stall where several constraints are active, which the restarts only partly
cure. Where the optimum is a smooth point (Rosenbrock, HS6, HS35, the unit disc) it is met to
about sqrt(tol) or better, and the tests ask for that. Where two or more constraints are active
at the optimum (Rosen-Suzuki, HS71) the bounds are above the worst error over seeds 0-19,
and far below the distance to any wrong answer (the unconstrained Rosen-Suzuki minimum is
f = -79.9; HS71 starts at f = 16, infeasible). Every run is deterministic (default seed 0) and
identical under every OpenBLAS kernel (the optimizer and these constraints use no BLAS), and
each bound holds for every seed 0-19 ("observed" figures are the worst over those seeds), so
a bound is never met by luck of the seed.
"""

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

if importlib.util.find_spec("spctom_casadi") is None:  # running from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spctom_casadi.solvers.ftm.optimizer import FTMResult, minimize_ftm  # noqa: E402

TOL = 1e-6  # the optimizer's default tol: final T(x) <= tol


# --- classic problems -------------------------------------------------------------------------


def rosen_suzuki_f(x):
    """Rosen-Suzuki (Hock-Schittkowski 43): f* = -44 at (0, 1, 2, -1)."""
    return (
        x[0] ** 2
        + x[1] ** 2
        + 2 * x[2] ** 2
        + x[3] ** 2
        - 5 * x[0]
        - 5 * x[1]
        - 21 * x[2]
        + 7 * x[3]
    )


def rosen_suzuki_g(x):
    a, b, c, d = x
    return np.array(
        [
            8 - a * a - b * b - c * c - d * d - a + b - c + d,
            10 - a * a - 2 * b * b - c * c - 2 * d * d + a + d,
            5 - 2 * a * a - b * b - c * c - 2 * a + b + d,
        ]
    )


RS_X = np.array([0.0, 1.0, 2.0, -1.0])


def hs71_f(x):
    """Hock-Schittkowski 71: f* = 17.0140173 at (1, 4.7429994, 3.8211503, 1.3794082)."""
    return x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]


def hs71_g(x):
    return np.concatenate(([x[0] * x[1] * x[2] * x[3] - 25.0], x - 1.0, 5.0 - x))


def hs71_h(x):
    return np.array([np.sum(x * x) - 40.0])  # not x @ x: BLAS dot rounds per CPU kernel


HS71_X = np.array([1.0, 4.7429994, 3.8211503, 1.3794082])
HS71_F = 17.0140173


def violation(x, g=None, h=None):
    """A-15 recomputed independently of the optimizer."""
    parts = [0.0]
    if g is not None:
        parts.append(float(np.max(-np.asarray(g(x)))))
    if h is not None:
        parts.append(float(np.max(np.abs(h(x)))))
    return max(parts)


# --- known optima -----------------------------------------------------------------------------


def test_rosenbrock_unconstrained():
    # Smooth unconstrained minimum: Nelder-Mead meets x* = (1, 1) to ~sqrt(tol) = 1e-3 at worst;
    # observed 6.6e-7. 1e-4 keeps a margin of 100 and would catch a stall in the valley.
    rosen = lambda x: 100 * (x[1] - x[0] ** 2) ** 2 + (1 - x[0]) ** 2  # noqa: E731
    r = minimize_ftm(rosen, [-1.2, 1.0])
    assert isinstance(r, FTMResult) and r.status == "converged"
    assert len(r.history) == r.iterations and r.evaluations > r.iterations
    assert np.allclose(r.x, [1.0, 1.0], atol=1e-4)
    assert r.f < 1e-8
    assert r.violation == 0.0 and r.feasible
    assert r.f == pytest.approx(rosen(r.x)) and r.f == min(r.history)


def test_rosen_suzuki():
    # Two constraints active at x*: |f + 44| and |x - x*| at most 1.35e-2 and 4.6e-2 over seeds
    # 0-19. Bounds 0.05 (1e-3 relative) and 0.1.
    r = minimize_ftm(rosen_suzuki_f, np.zeros(4), inequality=rosen_suzuki_g)
    assert r.status == "converged", r.message
    assert abs(r.f + 44.0) < 0.05
    assert np.max(np.abs(r.x - RS_X)) < 0.1
    assert r.feasible and violation(r.x, rosen_suzuki_g) <= TOL
    assert r.violation == pytest.approx(violation(r.x, rosen_suzuki_g), abs=1e-15)


def test_hs71_with_equality():
    # An equality and two active inequalities (x1 = 1, x1 x2 x3 x4 = 25). Every seed 0-19
    # converges, within 1.4e-3 in f and 3.9e-2 in x (before the pull-back of the projection and
    # the local restarts: up to 2.8e-2, 4 of the 20 seeds failing). Bounds 5e-3 (3e-4
    # relative), 0.1: the distance from x* along the active edge grows as sqrt(|f - f*|).
    r = minimize_ftm(hs71_f, [1.0, 5.0, 5.0, 1.0], inequality=hs71_g, equality=hs71_h)
    assert r.status == "converged", r.message
    assert abs(r.f - HS71_F) < 5e-3
    assert np.max(np.abs(r.x - HS71_X)) < 0.1
    assert abs(r.x @ r.x - 40.0) <= TOL and np.all(hs71_g(r.x) >= -TOL)


def test_hs6_curved_equality():
    # HS6: min (1 - x1)^2 s.t. 10 (x2 - x1^2) = 0 from (-1.2, 1); f* = 0 at (1, 1). A smooth
    # point on a curved manifold: observed |x - x*| = 2.6e-7 over seeds 0-19, bound 1e-4.
    h = lambda x: [10 * (x[1] - x[0] ** 2)]  # noqa: E731
    r = minimize_ftm(lambda x: (1 - x[0]) ** 2, [-1.2, 1.0], equality=h)
    assert r.status == "converged"
    assert np.allclose(r.x, [1.0, 1.0], atol=1e-4)
    assert r.f < 1e-8 and abs(h(r.x)[0]) <= TOL


@pytest.mark.parametrize("rng", range(20))  # 0.1 s a seed
def test_hs35_linear_constraint(rng):
    # HS35: quadratic, one active linear constraint; f* = 1/9 at (4/3, 7/9, 4/9). Observed
    # |f - f*| <= 2.6e-6 and |x - x*| <= 1.2e-3 over seeds 0-19; bounds 1e-5 and 2e-3 (the
    # minimum is flat along the constraint: |x - x*| ~ sqrt(|f - f*|)). Full-size restarts
    # (side step, Phi(0) = 0.2) missed the f bound for seed 10 (1.8e-5).
    def f(x):
        a, b, c = x
        return 9 - 8 * a - 6 * b - 4 * c + 2 * a * a + 2 * b * b + c * c + 2 * a * b + 2 * a * c

    g = lambda x: np.concatenate(([3 - x[0] - x[1] - 2 * x[2]], x))  # noqa: E731
    r = minimize_ftm(f, [0.5, 0.5, 0.5], inequality=g, rng=rng)
    assert r.status == "converged"
    assert abs(r.f - 1 / 9) < 1e-5
    assert np.allclose(r.x, [4 / 3, 7 / 9, 4 / 9], atol=2e-3)


# --- feasibility handling ---------------------------------------------------------------------


def test_infeasible_start_is_driven_feasible():
    # x0 = (3, 3, 3, 3) violates all three Rosen-Suzuki constraints (T(x0) = 38); the
    # T-minimization must bring it into Phi(0) and the search to the optimum (bounds as above;
    # observed 3.0e-2 in f and 8.4e-2 in x, seed 17 the worst of 0-19).
    x0 = np.full(4, 3.0)
    assert violation(x0, rosen_suzuki_g) == pytest.approx(38.0)
    r = minimize_ftm(rosen_suzuki_f, x0, inequality=rosen_suzuki_g)
    assert r.status == "converged" and r.feasible
    assert abs(r.f + 44.0) < 0.05
    assert np.max(np.abs(r.x - RS_X)) < 0.1


@pytest.mark.parametrize("rng", range(20))  # 0.05 s a seed
def test_safe_point_walk(rng):
    # Max x1 + x2 in the unit disc from the infeasible (2, 2), with the origin as safe point:
    # the first repair is the walk toward the origin (points on the segment), and the optimum
    # (1, 1)/sqrt(2) is met: observed 5.2e-7 in f and 2.0e-4 in x over seeds 0-19 (a smooth
    # optimum on one active constraint, f error ~ |x - x*|^2 along it). A walk in fixed steps
    # of the polyhedron's size stalled 4.6e-4 short in f for 18 of those 20 seeds.
    seen = []

    def f(x):
        seen.append(x.copy())
        return -(x[0] + x[1])

    g = lambda x: [1 - np.sum(x * x)]  # noqa: E731
    r = minimize_ftm(f, [2.0, 2.0], inequality=g, safe_point=[0.0, 0.0], rng=rng)
    assert r.status == "converged" and r.feasible
    assert np.allclose(seen[1], seen[1][0]) and 0 < seen[1][0] < 2  # on the way to the origin
    assert abs(r.f + math.sqrt(2)) < 1e-4
    assert np.allclose(r.x, [1 / math.sqrt(2)] * 2, atol=1e-2)


def test_no_feasible_point():
    # g = -1 - |x|^2 < 0 everywhere: T >= 1 > Phi(0), reported, not raised.
    r = minimize_ftm(lambda x: x @ x, [1.0, 1.0], inequality=lambda x: [-1 - x @ x])
    assert r.status == "infeasible" and not r.feasible
    assert r.violation >= 1.0


def test_inadmissible_points_inf_nan_and_errors():
    # f is inf (x1 < 0, x2 < 1), raises ZeroDivisionError (x1 < 0, x2 >= 1) or is nan (x2 > 2):
    # all are inadmissible points, none escapes the optimizer. The minimum (0, 1) lies on the
    # inadmissible boundary; observed |x - x*| < 1e-6, bound 1e-3.
    hits = {"inf": 0, "error": 0, "nan": 0}

    def f(x):
        if x[1] > 2:
            hits["nan"] += 1
            return math.nan
        if x[0] < 0:
            hits["inf" if x[1] < 1 else "error"] += 1
            return math.inf if x[1] < 1 else 1 / 0
        return x[0] + (x[1] - 1) ** 2

    r = minimize_ftm(f, [1.0, 0.0], step=1.5)
    assert min(hits.values()) > 0, hits  # every kind of inadmissible point was met
    assert r.status == "converged"
    assert math.isfinite(r.f) and r.f < 1e-3
    assert np.allclose(r.x, [0.0, 1.0], atol=1e-3)
    assert all(math.isfinite(v) for v in r.history)
    # nan everywhere: there is no admissible point at all (T = inf), reported as infeasible.
    r = minimize_ftm(lambda x: math.nan, [0.0, 0.0])
    assert r.status == "infeasible" and not r.feasible and r.violation == math.inf


def test_nan_constraint_is_nonfeasible():
    # A nan constraint value counts as T = inf, never as satisfied: the optimum of
    # (x1 - 2)^2 + x2^2 restricted to x1 <= 1 (g nan beyond) is (1, 0).
    g = lambda x: [math.nan if x[0] > 1 else 1.0]  # noqa: E731
    r = minimize_ftm(lambda x: (x[0] - 2) ** 2 + x[1] ** 2, [0.0, 0.0], inequality=g)
    assert r.status == "converged"
    assert r.x[0] <= 1.0 and np.allclose(r.x, [1.0, 0.0], atol=1e-3)


# --- run control ------------------------------------------------------------------------------


def test_reproducible_with_seed():
    # The seed fixes every random choice: equal seeds give identical runs; the seed matters
    # (Rosen-Suzuki is restarted with rotated polyhedra, so seeds 0 and 1 differ).
    kw = dict(inequality=rosen_suzuki_g)
    a = minimize_ftm(rosen_suzuki_f, np.zeros(4), rng=1, **kw)
    b = minimize_ftm(rosen_suzuki_f, np.zeros(4), rng=np.random.default_rng(1), **kw)
    c = minimize_ftm(rosen_suzuki_f, np.zeros(4), rng=0, **kw)
    assert np.array_equal(a.x, b.x) and a.f == b.f
    assert a.evaluations == b.evaluations and a.history == b.history
    assert not np.array_equal(a.x, c.x)


def test_iteration_and_evaluation_limits():
    r = minimize_ftm(rosen_suzuki_f, np.zeros(4), inequality=rosen_suzuki_g, max_iterations=5)
    assert r.status == "max_iterations" and r.iterations == 5 and len(r.history) == 5
    r = minimize_ftm(rosen_suzuki_f, np.zeros(4), inequality=rosen_suzuki_g, max_evaluations=100)
    assert r.status == "max_evaluations" and r.evaluations == 100
    assert math.isfinite(r.f) and r.violation <= 0.2  # the best near-feasible vertex so far


def test_progress_and_keyboard_interrupt():
    # progress(iteration, best_f, phi) each iteration; Phi <= Phi(0) = 0.2 and non-increasing
    # within the first pass; a KeyboardInterrupt is not swallowed: it stops the
    # optimizer at once (the CLI maps it to exit 130).
    calls = []

    def progress(k, best_f, phi):
        calls.append((k, best_f, phi))
        if k == 30:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        minimize_ftm(rosen_suzuki_f, np.zeros(4), inequality=rosen_suzuki_g, progress=progress)
    assert [c[0] for c in calls] == list(range(31))
    phis = [c[2] for c in calls]
    assert phis[0] <= 0.2 and all(b <= a for a, b in zip(phis, phis[1:], strict=False))


def test_phi_a17_default_kappa_and_phi0():
    # A-17 at the first iteration, unconstrained, from a regular simplex of side 0.2 (step):
    # without the highest vertex the centroid is the midpoint of an edge, so
    # sum ||x_i - x_centr|| = 0.1 + 0.1 + 0.2 sin(60 deg). Phi = min(phi0, kappa * sum), with
    # the default kappa = (m + 1) / (n - m + 1): 1/3 here, 1 with one (always satisfied)
    # equality constraint.
    spread = 0.2 + 0.2 * math.sin(math.pi / 3)
    for kwargs, expected in [
        ({}, spread / 3),
        ({"kappa": 0.1}, 0.1 * spread),
        ({"kappa": 10.0}, 0.2),
        ({"kappa": 10.0, "phi0": 0.05}, 0.05),
        ({"equality": lambda x: [0.0 * x[0]], "phi0": 1.0}, spread),
    ]:
        phis = []
        minimize_ftm(
            lambda x: x @ x,
            [1.0, 1.0],
            max_iterations=1,
            progress=lambda k, f, p, out=phis: out.append(p),
            **kwargs,
        )
        assert phis[0] == pytest.approx(expected, rel=1e-12), kwargs


def test_line_search_resolution():
    """With a resolution the bisection stops once its bracket is shorter: on a segment of
    length 2 whose accepted part ends at 0.6 (s = 0.3), resolution 0.2 needs 4 steps
    (bracket 2/16 = 0.125 < 0.2 <= 2/8), not 6, and the point lies within 0.2 of the edge."""
    from spctom_casadi.solvers.ftm.optimizer import _bisect, _Context

    f = lambda x: float(x[0])  # noqa: E731
    g = lambda x: [0.6 - x[0]]  # noqa: E731
    anchor, trial = np.array([0.0]), np.array([2.0])
    for resolution, steps in ((0.0, 6), (0.2, 4)):
        ev = _Context(f, g, None, 100, None, np.random.default_rng(0))
        ev.resolution = resolution
        p = _bisect(ev, anchor, trial, lambda q: q.t <= 0.0)
        assert ev.evaluations == steps
        assert 0.6 - max(resolution, 2 * 2.0**-6) <= p.x[0] <= 0.6


def test_walk_to_safe_starts_no_shorter_than_the_resolution():
    """A vertex 0.05 outside the boundary x <= 0.6, the safe point at 0, a tiny polyhedron
    (scale 1e-4): steps of 1e-4 / 16 doubling need 14 evaluations to reach past 0.05; with
    resolution 0.01 the steps 0.01, 0.02, 0.04, 0.08 need 4, and land within 0.08 of it."""
    from spctom_casadi.solvers.ftm.optimizer import _Context, _walk_to_safe

    f = lambda x: -float(x[0])  # noqa: E731
    g = lambda x: [0.6 - x[0]]  # noqa: E731
    for resolution, evaluations in ((0.0, 14), (0.01, 4)):
        ev = _Context(f, g, None, 100, [0.0], np.random.default_rng(0))
        ev.resolution = resolution
        q = _walk_to_safe(ev, ev(np.array([0.65])), 0.0, 1e-4)
        assert ev.evaluations - 1 == evaluations
        assert 0.6 - 0.08 <= q.x[0] <= 0.6
