"""Tests for the thesis's phase-plane spline and its motion
(spctom_casadi.solvers.ftm.phase_spline):
Chapter 3 and A-8..A-14, checked against independent computations (scipy's clamped spline,
a time integration of the steps, a quadrature of integral ds / sd, the analytic growth of the
motion time of a linear start, the dense check of Trajectory)."""

import math

import numpy as np
import pytest

from spctom_casadi import Limits, load_limits
from spctom_casadi.solvers.ftm.phase_spline import (
    Motion,
    PhaseSpline,
    SplineProblem,
    Steps,
    _march,
    phase_steps,
)

KNOTS = [0.2, 0.5, 0.8]
P = np.array([3.0, 0.5, 1.0, 0.7, -4.0])  # end slopes 3 and -4, knot sd 0.5, 1.0, 0.7


def motion(end_model: str, N: int, cancel: bool = False, p=P) -> Motion:
    sp = PhaseSpline(KNOTS, end_model)
    s = np.linspace(0.0, 1.0, N + 1)
    sd = sp(p, s)
    sd[[0, -1]] = 0.0
    curve = sd * (sp.basis(s, 1) @ p) if cancel else None
    return phase_steps(s, sd, end_model, curve)


def test_spline_matches_scipy_clamped_cubic():
    scipy = pytest.importorskip("scipy.interpolate")
    ref = scipy.CubicSpline([0, *KNOTS, 1], [0, *P[1:-1], 0], bc_type=((1, P[0]), (1, P[-1])))
    s = np.linspace(0, 1, 1001)
    sp = PhaseSpline(KNOTS)
    # two implementations of the same spline: equal to round-off
    assert np.allclose(sp(P, s), ref(s), atol=1e-12)
    assert np.allclose(sp.basis(s, 1) @ P, ref(s, 1), atol=1e-10)


def test_spline_passes_through_knots_with_the_end_slopes():
    sp = PhaseSpline(KNOTS)
    assert np.allclose(sp(P, [0, *KNOTS, 1]), [0, *P[1:-1], 0], atol=1e-14)
    h = 1e-6  # one-sided differences: slope error O(h * sd'') ~ 1e-5
    assert (sp(P, [h])[0] - 0) / h == pytest.approx(P[0], abs=1e-4)
    assert (0 - sp(P, [1 - h])[0]) / h == pytest.approx(P[-1], abs=1e-4)


def test_jerk_end_model_grows_like_s_two_thirds_and_keeps_the_knots():
    sp = PhaseSpline(KNOTS, "jerk")
    eps = sp.blend[0]  # half the way to the first knot
    assert eps == pytest.approx(0.1)
    assert np.allclose(sp(P, KNOTS), P[1:-1], atol=1e-14)  # the blend ends before the knots
    s = np.array([1e-9, 1e-7])
    # sd ~ k eps^(1/3) s^(2/3) (1 + O(s)); at s <= 1e-7 the correction is < 1e-5
    assert np.allclose(sp(P, s) / s ** (2 / 3), P[0] * eps ** (1 / 3), rtol=1e-5)
    z = np.linspace(0.01, 0.99, 99)
    fd = (sp(P, z + 1e-7) - sp(P, z - 1e-7)) / 2e-7  # the analytic derivative vs differences
    assert np.allclose(sp.basis(z, 1) @ P, fd, rtol=1e-6, atol=1e-6)


def integrate(m: Motion, substeps: int = 8):
    """RK4 through the whole motion with the steps' piecewise-constant jerk, carrying the state
    from step to step (sdd reset only where Motion says it jumps: at node N-1)."""
    y = np.array([0.0, 0.0, m.sdd[0]])
    nodes = [y[:2].copy()]
    for i in range(m.t.size):
        if i == m.t.size - 1:
            y[2] = m.sdd[i]  # the closing step's documented jump (Motion.end_jump)
        f = lambda y, j=m.sddd[i]: np.array([y[1], y[2], j])  # noqa: E731
        h = m.t[i] / substeps
        for _ in range(substeps):
            k1 = f(y)
            k2 = f(y + h / 2 * k1)
            k3 = f(y + h / 2 * k2)
            k4 = f(y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        nodes.append(y[:2].copy())
    return np.array(nodes)


@pytest.mark.parametrize("end_model", ["linear", "jerk"])
def test_steps_reach_every_node_in_a_time_integration(end_model):
    m = motion(end_model, 200, cancel=end_model == "jerk")
    got = integrate(m)
    # at every step, A-10 (sdd carried on) between them: the integrated s and sd
    # hit the grid nodes; round-off over 200 steps stays below 1e-9
    assert np.allclose(got[:, 0], m.s, atol=1e-9)
    assert np.allclose(got[:, 1], m.sd, atol=1e-9)


def test_last_step_of_a_linear_stop_has_no_root():
    """After sd ~ k (1 - s) no A-8, A-9 step reaches rest (docs/method.md#closing-the-motion)."""
    m = motion("linear", 250)
    h, sd_last = m.s[-1] - m.s[-2], m.sd[-2]
    sdd_arriving = m.sdd_end()[-2]  # what A-10 carries into node N-1
    assert _march(Steps.of([0.0, h], [sd_last, 0.0]), sdd_arriving, 0, 1) is None
    # the recursion arrives near the curve's -k^2 ds, past the -(2/3) sd^2 / ds one step allows
    assert sdd_arriving < -2 / 3 * sd_last**2 / h
    # hence the closing step: constant deceleration, t = 2 ds / sd_{N-1} (the mirror of the start)
    assert m.t[-1] == pytest.approx(2 * h / sd_last) and m.sddd[-1] == 0
    assert m.t[0] == pytest.approx(2 * m.s[1] / m.sd[1]) and abs(m.sddd[0]) < 1e-12


def test_linear_end_model_time_diverges_like_log_of_grid():
    # sd ~ k s near s = 0 costs integral ds / (k s) = ln(s* / ds) / k: quadrupling the grid adds
    # ln(4) (1 / k_0 + 1 / |k_f|) = 0.8087 s; the knots' curvature changes it by < 1 %
    grow = motion("linear", 4000).time - motion("linear", 1000).time
    assert grow == pytest.approx(math.log(4) * (1 / P[0] + 1 / -P[-1]), rel=0.01)


def test_jerk_end_model_time_converges_to_the_integral():
    quad = pytest.importorskip("scipy.integrate").quad
    sp = PhaseSpline(KNOTS, "jerk")
    exact = quad(lambda s: 1 / sp(P, [s])[0], 0, 1, points=KNOTS, limit=400, epsrel=1e-10)[0]
    # measured: T(4000) is 0.05 % below the integral (the end steps), T(250) 1 % below; the
    # error shrinks with the grid; 0.2 % and 2 % leave room for that and nothing else
    assert motion("jerk", 4000, cancel=True).time == pytest.approx(exact, rel=2e-3)
    assert motion("jerk", 250, cancel=True).time == pytest.approx(exact, rel=2e-2)


def curve_jerk(end_model: str, s: np.ndarray) -> np.ndarray:
    """sddd of the curve itself, sd (sd'^2 + sd sd''), by central differences of sd(s)."""
    sp, h = PhaseSpline(KNOTS, end_model), 1e-5
    sd, up, dn = sp(P, s), sp(P, s + h), sp(P, s - h)
    return sd * (((up - dn) / (2 * h)) ** 2 + sd * (up - 2 * sd + dn) / h**2)


def jerk_error(end_model: str, N: int, cancel: bool) -> tuple[float, float]:
    """Worst |sddd_steps - sddd_curve| over the middle 80 % of the path, and max |sddd_curve|."""
    m = motion(end_model, N, cancel)
    mid = slice(N // 10, 9 * N // 10)  # away from the jerk model's blends at the ends
    truth = curve_jerk(end_model, ((m.s[:-1] + m.s[1:]) / 2)[mid])
    return float(np.max(np.abs(m.sddd[mid] - truth))), float(np.max(np.abs(truth)))


def test_parasitic_mode_of_a10_rings_in_the_literal_steps():
    (e1, scale), (e4, _) = jerk_error("linear", 1000, False), jerk_error("linear", 4000, False)
    # the constant-acceleration start leaves an error e ~ k^2 ds in sdd at sd ~ k ds; the mode
    # keeps (-1)^i e_i sd_i^(1/3), so its pseudo-jerk 2 e sd / ds ~ ds^(1/3) everywhere after:
    # a visible error (measured 10 % of the curve's jerk) falling by 4^(-1/3) per 4x grid
    assert e1 > 0.05 * scale
    assert e4 / e1 == pytest.approx(4 ** (-1 / 3), rel=0.1)


def test_matched_start_gives_the_curves_jerk():
    (e1, scale), (e4, _) = jerk_error("jerk", 1000, True), jerk_error("jerk", 4000, True)
    plain, _ = jerk_error("jerk", 1000, False)
    # without the mode the steps' constant jerk is the curve's to O(ds) (a step average): 1 %
    # of its size at N = 1000, halving at least by N = 4000; the literal start is 5x worse
    assert e1 < 0.01 * scale and e4 < e1 / 2
    assert plain > 5 * e1


@pytest.mark.parametrize("bad", [[3.0, 0.5, -0.1, 0.7, -4.0], [3.0, 0.5, 1.0, 0.7, 4.0]])
def test_negative_sd_is_inadmissible(pd_line, bad):
    # a negative knot, or a positive end slope at s = 1 (sd < 0 just before the end)
    lim = load_limits("scorbot", "medium")
    pr = SplineProblem(pd_line, lim, PhaseSpline(KNOTS), np.ones(5), 100)
    assert pr.motion(bad) is None
    assert pr.time(bad) == math.inf and np.all(pr.constraints(bad) == -math.inf)


def test_constraints_agree_with_the_dense_check(pd_line):
    lim = load_limits("scorbot", "medium")
    x = np.array([0.5, 0.8, 0.7, 0.8, 0.4])
    scale = [41.86, 2.173, 3.362, 2.582, -55.65]  # the thesis's normalizers (4.6)
    pr = SplineProblem(
        pd_line, lim, PhaseSpline([0.25, 0.49, 0.75], "jerk"), scale, 100, cancel_mode=True
    )
    g = pr.constraints(x)
    c = pr.trajectory(x).check()  # torques from the Trajectory's own resampling
    # the nodes are among the dense samples: the dense worst is at least the nodes' worst, and
    # between nodes the smooth torque bulges by O(ds^2) only (< 1 % at ds = 0.01)
    assert 1 - g[0] <= c.max_torque_ratio + 1e-9 <= (1 - g[0]) * 1.01
    assert 1 - g[1] <= c.max_jerk_ratio + 1e-9 <= (1 - g[1]) * 1.05
    assert pr.trajectory(x).motion_time == pytest.approx(pr.time(x), abs=1e-12)


def test_bad_spline_inputs():
    with pytest.raises(ValueError, match="inside"):
        PhaseSpline([0.5, 0.3])
    with pytest.raises(ValueError, match="inside"):
        PhaseSpline([0.0, 0.5])
    with pytest.raises(ValueError, match="end_model"):
        PhaseSpline([0.5], "quadratic")


def scalar_steps(s: np.ndarray, sd: np.ndarray, a: float, stop: int):
    """A-8..A-10 written out per step, an independent reference for the vectorized set-up of
    the march (:class:`Steps`): the smallest positive root of (sdd/6) t^2 + ((2 sd_i +
    sd_{i+1})/3) t - h = 0 (as 2 h / (b + sqrt(b^2 + 2 sdd h / 3))), the jerk from A-8, the
    next sdd from A-10; None where a step has no root or sd dips below 0 inside it."""
    t, sdd, sddd = [], [], []
    for i in range(stop):
        h, sd0, sd1 = float(s[i + 1] - s[i]), float(sd[i]), float(sd[i + 1])
        b = (2 * sd0 + sd1) / 3
        disc = b * b + 2 * a * h / 3
        if disc < 0 or b + math.sqrt(disc) <= 0:
            return None
        ti = 2 * h / (b + math.sqrt(disc))
        j = 2 * (sd1 - sd0 - a * ti) / (ti * ti)
        if j > 0 and 0 < -a < j * ti and sd0 - a * a / (2 * j) < -1e-12:
            return None
        t.append(ti), sdd.append(a), sddd.append(j)
        a = a + j * ti
    return t, sdd, sddd, a


def test_march_equals_the_steps_written_out():
    """The march reads per-step constants computed by numpy once per sd; each is the same
    IEEE operation as in the scalar formulas (a doubling is exact), so the steps must agree
    bit for bit, admissible or not, on random grids, curves and starting sdd."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        N = int(rng.integers(4, 60))
        s = np.r_[0.0, np.sort(rng.uniform(0, 1, N - 1)), 1.0]
        sd = np.r_[0.0, rng.uniform(0.05, 2.0, N - 1), 0.0]
        a = float(rng.uniform(-3.0, 3.0))
        stop = int(rng.integers(1, N))
        ref, got = scalar_steps(s, sd, a, stop), _march(Steps.of(s, sd), a, 0, stop)
        assert (ref is None) == (got is None)
        if ref is not None:
            assert all(list(r) == list(g) for r, g in zip(ref[:3], got[:3], strict=True))
            assert ref[3] == got[3]
        if got is not None and stop < N - 1:  # resumed from a node: the same steps again
            rest = _march(Steps.of(s, sd), got[3], stop, N - 1)
            whole = _march(Steps.of(s, sd), a, 0, N - 1)
            assert (rest is None) == (whole is None)
            if whole is not None:
                assert got[0] + rest[0] == whole[0] and rest[3] == whole[3]


def test_constraints_equal_the_rows_written_out(pd_line):
    """g(x) against the torques (2.37) and torque rates (2.31) evaluated node by node and
    joint by joint from the exact coefficients at each step's two ends (an independent
    re-implementation of SplineProblem.values and the A-11..A-14 ratios). 1e-12: the two
    sum the same terms in a different order, rounding at ~1e-16 of the torque's size."""
    # the thesis's medium set made asymmetric and different per joint, so that a limit paired
    # with the wrong joint or side would show
    lim = Limits(
        np.array([-9.0, -12.0, -10.0]),
        np.array([11.0, 8.0, 10.5]),
        np.array([-90.0, -120.0, -100.0]),
        np.array([110.0, 80.0, 105.0]),
    )
    scale = [41.86, 2.173, 3.362, 2.582, -55.65]
    pr = SplineProblem(
        pd_line, lim, PhaseSpline([0.25, 0.49, 0.75], "jerk"), scale, 100, cancel_mode=True
    )
    co = pd_line.evaluate(pr.s)
    checked = 0
    for x in 0.5 + 0.15 * np.random.default_rng(3).standard_normal((25, 5)):
        m, g = pr.motion(x), pr.constraints(x)
        if m is None:
            assert np.all(g == -math.inf)
            continue
        worst_t = worst_j = 0.0
        for k in range(m.t.size):
            sdd_end = m.sdd[k] + m.sddd[k] * m.t[k]
            for node, sd, sdd in ((k, m.sd[k], m.sdd[k]), (k + 1, m.sd[k + 1], sdd_end)):
                for j in range(pd_line.n):
                    torque = co.A[node, j] * sdd + co.B[node, j] * sd**2 + co.Cg[node, j]
                    rate = (
                        co.a[node, j] * m.sddd[k]
                        + co.b[node, j] * sd * sdd
                        + co.c[node, j] * sd**3
                        + co.d[node, j] * sd
                    )
                    mid_t, span_t = (
                        lim.torque_max[j] + lim.torque_min[j],
                        lim.torque_max[j] - lim.torque_min[j],
                    )
                    mid_j, span_j = (
                        lim.jerk_max[j] + lim.jerk_min[j],
                        lim.jerk_max[j] - lim.jerk_min[j],
                    )
                    worst_t = max(worst_t, abs(2 * torque - mid_t) / span_t)
                    worst_j = max(worst_j, abs(2 * rate - mid_j) / span_j)
        assert 1 - g[0] == pytest.approx(worst_t, rel=1e-12)
        assert 1 - g[1] == pytest.approx(worst_j, rel=1e-12)
        checked += 1
    assert checked >= 15  # most of the random splines are admissible motions
