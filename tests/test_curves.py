"""Tests for the velocity limit curves (spctom_casadi.problem.curves): VLC (2.47), sdd bounds
(2.45-2.46), JL-VLC (2.53-2.56) and SMVLC (2.57), each against an independent computation."""

import numpy as np
import pytest

from spctom_casadi import (
    Coefficients,
    Limits,
    PathDynamics,
    load_limits,
    load_path,
    load_robot,
)
from spctom_casadi.problem import curves
from spctom_casadi.problem.limits import limit_ratio

S_CHECK = [0.0, 0.05, 0.3, 0.5, 0.62, 0.9, 1.0]


@pytest.fixture(scope="module")
def parabolic():
    return PathDynamics(load_robot("elbow"), load_path("parabolic"))


@pytest.fixture(scope="module")
def line():
    return PathDynamics(load_robot("scorbot"), load_path("line"))


def thesis_sdd_bounds(A, B, Cg, lo, hi, sd):
    """(2.45-2.46) written out directly for one s and any array of sd (every A_i != 0 on these
    paths): the bounds on sdd, shape sd.shape."""
    sd = np.asarray(sd, float)[..., None]
    e1, e2 = (lo - B * sd**2 - Cg) / A, (hi - B * sd**2 - Cg) / A
    return np.minimum(e1, e2).max(axis=-1), np.maximum(e1, e2).min(axis=-1)


@pytest.mark.parametrize("case", ["parabolic", "line"])
def test_vlc_matches_brute_force_search_in_sd(case, request):
    dyn = request.getfixturevalue(case)
    limits = load_limits(dyn.robot.name).torque_only()
    co = dyn.evaluate(S_CHECK)
    vlc = curves.sd_max_T(co, limits)
    for k in range(len(S_CHECK)):
        sds = np.linspace(0.0, 2.0 * vlc[k], 40001)
        lo, hi = thesis_sdd_bounds(
            co.A[k], co.B[k], co.Cg[k], limits.torque_min, limits.torque_max, sds
        )
        brute = sds[lo <= hi].max()
        # the scan resolves sd to one step, 2 vlc / 40000; the exact VLC must sit in that step
        assert brute <= vlc[k] + 1e-12 and vlc[k] - brute <= 2.0 * vlc[k] / 40000 + 1e-12


def test_sdd_bounds_put_a_torque_on_its_limit(parabolic):
    limits = load_limits("elbow").torque_only()
    co = parabolic.evaluate(np.linspace(0.0, 1.0, 101))
    sd = 0.9 * curves.sd_max_T(co, limits) * np.random.default_rng(5).random(101)
    lo, hi = curves.sdd_bounds(co, sd, limits)
    for sdd, outward in ((lo, -1e-6), (hi, 1e-6)):
        r = limit_ratio(co.torque(sd, sdd), limits.torque_min, limits.torque_max)
        np.testing.assert_allclose(r, 1.0, atol=1e-9)  # on the bound: some joint at its limit
        r_out = limit_ratio(co.torque(sd, sdd + outward), limits.torque_min, limits.torque_max)
        assert np.all(r_out > 1.0)  # a hair beyond the bound breaks a limit


def synthetic(A, B, Cg) -> Coefficients:
    """One-point Coefficients with the given torque rows (jerk rows irrelevant here)."""
    arr = [np.atleast_2d(np.asarray(v, float)) for v in (A, B, Cg)]
    z = np.zeros_like(arr[0])
    return Coefficients(np.zeros(1), z, z, z, z, *arr, z, z, z, z)


def test_actuator_with_zero_A_bounds_sd_not_sdd():
    # joint 1: A = 0, |x + 0| <= 1 bounds sd <= 1 only; joint 2: |sdd + x| <= 1
    co, lim = synthetic([0.0, 1.0], [1.0, 1.0], [0.0, 0.0]), Limits.symmetric([1.0, 1.0])
    assert curves.sd_max_T(co, lim)[0] == pytest.approx(1.0, abs=1e-15)
    lo, hi = curves.sdd_bounds(co, 0.5, lim)
    assert (lo[0], hi[0]) == pytest.approx((-1.25, 0.75), abs=1e-15)
    lo, hi = curves.sdd_bounds(co, 1.1, lim)  # joint 1 broken: no admissible sdd at all
    assert lo[0] > hi[0]


def test_parallel_rows_do_not_bound_sd():
    # A_j B_i - A_i B_j = 0: (2.47) has no crossing; both rows allow sdd = -x for any x
    co, lim = synthetic([1.0, 2.0], [1.0, 2.0], [0.0, 0.0]), Limits.symmetric([1.0, 1.0])
    assert np.isinf(curves.sd_max_T(co, lim)[0])


def test_gravity_beyond_limit_leaves_no_rest_state():
    # joint 1 carries Cg = 2 > 1 with A = 0: only sd^2 in [1, 3] holds it (B = -1)
    co, lim = synthetic([0.0, 1.0], [-1.0, 0.0], [2.0, 0.0]), Limits.symmetric([1.0, 1.0])
    x_lo, x_hi = curves.sd2_interval(co, lim)
    assert (x_lo[0], x_hi[0]) == pytest.approx((1.0, 3.0), abs=1e-15)


def witness(co, k, sd, limits, n=20001) -> bool:
    """Brute force: some sdd on a fine grid of the torque interval admits a sddd meeting
    every jerk row (2.48), checked directly. A True is a real witness of feasibility."""
    t_lo, t_hi = thesis_sdd_bounds(
        co.A[k], co.B[k], co.Cg[k], limits.torque_min, limits.torque_max, sd
    )
    if t_lo > t_hi:
        return False
    sdd = np.linspace(t_lo, t_hi, n)[:, None]
    rest = co.b[k] * sd * sdd + co.c[k] * sd**3 + co.d[k] * sd
    e1, e2 = (limits.jerk_min - rest) / co.a[k], (limits.jerk_max - rest) / co.a[k]
    return bool(np.any(np.minimum(e1, e2).max(axis=1) <= np.maximum(e1, e2).min(axis=1)))


def test_jl_vlc_against_brute_force(parabolic):
    limits = load_limits("elbow", "medium")
    co = parabolic.evaluate(S_CHECK)
    sdj = curves.sd_max_J(co, limits)
    for k in range(len(S_CHECK)):
        # 0.1 % below the curve a witness exists on a 20001-point sdd grid, 0.1 % above none
        assert witness(co, k, 0.999 * sdj[k], limits)
        assert not witness(co, k, 1.001 * sdj[k], limits)


def test_smvlc_tends_to_vlc_as_jerk_limits_grow(parabolic):
    co = parabolic.evaluate(np.linspace(0.0, 1.0, 201))
    medium = load_limits("elbow", "medium")
    vlc = curves.sd_max_T(co, medium)
    assert np.all(curves.smvlc(co, medium) <= vlc)
    assert np.max(1 - curves.smvlc(co, medium) / vlc) > 0.3  # medium jerk limits bind (Fig 2.11)
    big = curves.smvlc(co, medium.scale_jerk(1e3))
    # the bisection resolves sd to 2^-50 of the VLC; 1e-9 leaves room for round-off
    np.testing.assert_allclose(big, vlc, rtol=1e-9)


def test_jerk_limits_shape_the_smvlc_as_in_figure_2_11(parabolic):
    """Thesis 2.3.5: low jerk limits determine the SMVLC almost entirely, high ones little."""
    co = parabolic.evaluate(np.linspace(0.0, 1.0, 201))
    gap = {}
    for name in ("high", "medium", "low"):
        lim = load_limits("elbow", name)
        vlc, sm = curves.sd_max_T(co, lim), curves.smvlc(co, lim)
        gap[name] = np.mean(1 - sm / vlc)
        if name == "low":
            assert np.mean(sm < vlc * (1 - 1e-6)) > 0.9  # "almost entirely"
    assert gap["high"] < gap["medium"] < gap["low"]


def test_jl_vlc_without_torque_bounds_is_not_lower(parabolic):
    # dropping the torque rows can only enlarge the feasible (sdd, sddd) set
    co = parabolic.evaluate(np.linspace(0.0, 1.0, 101))
    lim = load_limits("elbow", "medium")
    with_t = curves.sd_max_J(co, lim)
    assert np.all(curves.sd_max_J(co, lim, with_torque=False) >= with_t * (1 - 1e-9))


def _feasible(P, Q, R, lo, hi, z) -> bool:
    """Some w meets lo <= P w + Q z + R <= hi in every row (one point, rows written out)."""
    w_lo, w_hi = -np.inf, np.inf
    for p, q, r, a, b in zip(P, Q, R, lo, hi, strict=True):
        rest = q * z + r
        if p == 0:
            if not a <= rest <= b:
                return False
            continue
        e1, e2 = (a - rest) / p, (b - rest) / p
        w_lo, w_hi = max(w_lo, min(e1, e2)), min(w_hi, max(e1, e2))
    return w_lo <= w_hi


def test_rows_z_with_rows_that_vanish_somewhere_against_direct_feasibility():
    """rows_z pairs only the rows that bound w at some point; a row with P = 0 at some points
    only (an actuator whose A_i crosses zero along the path) must still be paired where it
    bounds w. Each interval end is checked by direct feasibility just inside and outside."""
    rng = np.random.default_rng(21)
    m, r = 300, 6
    P, Q, R = rng.normal(size=(m, r)), rng.normal(size=(m, r)), rng.normal(0, 0.3, (m, r))
    P[:, 5] = 0.0  # a joint velocity row: P = 0 throughout
    Q[:, 5] = np.abs(Q[:, 5])
    P[rng.random(m) < 0.5, 0] = 0.0  # this row bounds w at half of the points only
    lo, hi = -np.ones(r), np.ones(r)
    z_lo, z_hi = curves.rows_z(P, Q, R, lo, hi)
    checked = 0
    for k in range(m):
        if not (np.isfinite(z_lo[k]) and np.isfinite(z_hi[k]) and z_lo[k] < z_hi[k]):
            continue
        # 1e-7 of the interval's width (or of 1): far above roundoff in the ends (~1e-15),
        # far below the interval itself, so a wrong end is seen on one side or the other
        d = 1e-7 * max(z_hi[k] - z_lo[k], 1.0)
        row = (P[k], Q[k], R[k], lo, hi)
        assert _feasible(*row, z_lo[k] + d) and _feasible(*row, z_hi[k] - d), k
        assert not _feasible(*row, z_lo[k] - d) and not _feasible(*row, z_hi[k] + d), k
        checked += 1
    assert checked > m // 3  # enough non-empty intervals for the check to mean something
