"""The Ipopt transcription (issue 4): thesis times beaten, limits certified, re-solves,
guess independence, derivatives, failures."""

import casadi as ca
import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.solvers.quintic import quintic_trajectory
from spctom_casadi.solvers.transcription import (
    SAME_OPTIMUM,
    Transcription,
    coefficient_function,
    solve_ipopt,
)


@pytest.fixture(scope="module")
def parabolic():
    return sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("parabolic"))


@pytest.fixture(scope="module")
def line():
    return sc.PathDynamics(sc.load_robot("scorbot"), sc.load_path("line"))


@pytest.fixture(scope="module")
def circular():
    return sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("circular"))


# Thesis SPCTOM times (Tables 4.4-4.7, 4.11) and PCTOM times (docs/method.md#thesis-numbers).
# The transcription optimizes over a far larger set of motions than a few cubic pieces, so
# its time must be at or below the thesis's; and no motion is faster than the PCTOM (the
# thesis's PCTOM times carry 2 digits: 2% is their rounding plus grid error).
CASES = [
    ("parabolic", "elbow", "medium", 2.74, 1.72),
    ("circular", "elbow", "high", 1.29, 1.07),
    ("line", "scorbot", "low", 1.5, 0.59),
]


@pytest.mark.parametrize("path, robot, limits, thesis, pctom", CASES)
def test_thesis_time_beaten_and_certified(request, path, robot, limits, thesis, pctom):
    dyn = request.getfixturevalue(path)
    traj = solve_ipopt(dyn, sc.load_limits(robot, limits), intervals=100)
    assert traj.motion_time <= thesis
    assert traj.motion_time >= 0.98 * pctom
    # the requirement: within 0.1% of every limit on the dense resampling
    check = traj.check(per_interval=20)
    assert check.max_torque_ratio <= 1.001 and check.max_jerk_ratio <= 1.001
    assert traj.info.ipopt_status == "Solve_Succeeded"


def test_resolve_with_new_limits_reuses_the_solver(parabolic):
    medium, high = sc.load_limits("elbow", "medium"), sc.load_limits("elbow", "high")
    guess = quintic_trajectory(parabolic, medium, 6.0)
    tr = Transcription(parabolic, 60)
    t_medium = tr.solve(medium, guess).motion_time
    t_high = tr.solve(high, guess).motion_time
    fresh = Transcription(parabolic, 60).solve(high, guess).motion_time
    # same NLP, same start, a cold solve each: at most Ipopt's tol separates them
    assert t_high == pytest.approx(fresh, rel=SAME_OPTIMUM)
    assert t_high < t_medium  # looser jerk limits, faster motion
    # a warm re-plan (no guess: from the last solution) reaches the same optimum
    assert tr.solve(medium).motion_time == pytest.approx(t_medium, rel=SAME_OPTIMUM)


def test_answer_does_not_depend_on_the_guess(line):
    limits = sc.load_limits("scorbot", "medium")
    times = [
        Transcription(line, 60).solve(limits, quintic_trajectory(line, limits, T)).motion_time
        for T in (2.0, 5.0)
    ]
    times.append(solve_ipopt(line, limits, intervals=60, guess="pctom").motion_time)
    # Ipopt's tol leaves the starts ~1e-6 apart (SAME_OPTIMUM: 1e-5); distinct local optima
    # would differ by percent
    assert max(times) - min(times) <= SAME_OPTIMUM * min(times)


def test_spline_coefficients_match_the_exact_functions(circular):
    lim = sc.load_limits("elbow", "high")
    exact = coefficient_function(circular, lim, "exact")
    spline = coefficient_function(circular, lim)
    s = np.r_[0.0, np.random.default_rng(1).uniform(0, 1, 300), 0.4985, 1.0]
    for si in s:
        for e, p in zip(exact(si), spline(si), strict=True):
            e, p = np.asarray(e), np.asarray(p)
            # cubic spline on 2001 knots: h^4 |K4| / 384 ~ 1e-8 relative near the ends
            assert np.abs(e - p).max() <= 1e-7 * np.abs(e).max()


def test_exact_and_spline_coefficients_give_the_same_time(line):
    limits = sc.load_limits("scorbot", "high")
    guess = quintic_trajectory(line, limits, 3.0)
    t_exact = Transcription(line, 30, coefficients="exact").solve(limits, guess).motion_time
    t_spline = Transcription(line, 30).solve(limits, guess).motion_time
    # the coefficient mismatch (~1e-8) moves T by the same order
    assert t_exact == pytest.approx(t_spline, rel=1e-6)


def test_nlp_jacobian_matches_finite_differences(line):
    tr = Transcription(line, 6)
    p = tr.parameters(sc.load_limits("scorbot", "medium"), 0.0)
    w = tr.initial_point(quintic_trajectory(line, sc.load_limits("scorbot", "medium"), 2.0))
    w = w + 1e-3 * np.random.default_rng(0).standard_normal(w.size)
    g = tr.constraints
    J = np.asarray(
        ca.Function("J", [tr.symbols.w, tr.symbols.p], [ca.jacobian(tr.symbols.g, tr.symbols.w)])(
            w, p
        )
    )
    h = 1e-6
    fd = np.column_stack(
        [
            (np.asarray(g(w + h * e, p)) - np.asarray(g(w - h * e, p))).ravel() / (2 * h)
            for e in np.eye(w.size)
        ]
    )
    # central differences: truncation h^2 |g'''| and round-off eps |g| / h, both < 1e-5
    assert np.abs(J - fd).max() <= 1e-5 * max(1.0, np.abs(J).max())


def test_no_motion_below_max_time_is_reported_infeasible(parabolic):
    limits = sc.load_limits("elbow", "medium")
    guess = quintic_trajectory(parabolic, limits, 6.0)
    with pytest.raises(PlanningError) as err:
        # half the PCTOM time: no motion exists (PCTOM 1.72 s is the lower bound)
        Transcription(parabolic, 40, ipopt_options={"ipopt.max_iter": 150}).solve(
            limits, guess, max_time=0.86
        )
    assert err.value.status in (Status.INFEASIBLE, Status.NOT_CONVERGED)
    assert "Ipopt" in err.value.message


def test_torque_only_limits_are_rejected(parabolic):
    with pytest.raises(ValueError, match="jerk limits"):
        solve_ipopt(parabolic, sc.load_limits("elbow"))


def test_mesh_refinement_reports_each_grid(line):
    # measured T(N): 50: 0.60733, 100: 0.60468, 200: 0.60405 (changes 4e-3, 1e-3)
    traj = solve_ipopt(line, sc.load_limits("scorbot", "high"), intervals=25, refine_tol=5e-3)
    mesh = traj.info.mesh
    assert len(mesh) >= 2
    assert [n for n, _ in mesh] == [25 * 2**k for k in range(len(mesh))]
    assert abs(mesh[-1][1] - mesh[-2][1]) <= 5e-3 * mesh[-1][1]
    assert all(abs(b[1] - a[1]) > 5e-3 * b[1] for a, b in zip(mesh[:-2], mesh[1:-1], strict=True))


def test_tends_to_the_pctom_and_never_beats_it(parabolic):
    from spctom_casadi.solvers.pctom import solve_pctom

    high = sc.load_limits("elbow", "high")
    # The PCTOM time converges first order in ds, from above (benchmarks/bench_pctom.py):
    # Richardson-extrapolate 2000 and 4000 intervals for the lower bound.
    t2, t4 = (
        solve_pctom(parabolic, high.torque_only(), intervals=n).motion_time for n in (2000, 4000)
    )
    t_pctom = 2 * t4 - t2
    tr = Transcription(parabolic, 400)
    guess = solve_pctom(parabolic, high.torque_only(), intervals=400)
    times = [tr.solve(high.scale_jerk(k), guess).motion_time for k in (1, 1000)]
    # never below the lower bound beyond the extrapolation's error (~1e-4 relative)
    assert min(times) >= t_pctom * (1 - 1e-3)
    # the target: within 0.5% of the PCTOM at the largest scale
    assert times[1] <= 1.005 * t_pctom
    assert times[0] > times[1]  # the unscaled high set still costs time


def test_nlp_hessian_matches_finite_differences(line):
    tr = Transcription(line, 6)
    limits = sc.load_limits("scorbot", "medium")
    p = tr.parameters(limits, 0.0)
    w = tr.initial_point(quintic_trajectory(line, limits, 2.0))
    w = w + 1e-3 * np.random.default_rng(1).standard_normal(w.size)
    lam = np.random.default_rng(2).standard_normal(tr.symbols.g.numel())
    L = ca.dot(ca.DM(lam), tr.symbols.g)  # the objective sum(h) is linear: no Hessian of its own
    grad = ca.Function("dL", [tr.symbols.w, tr.symbols.p], [ca.gradient(L, tr.symbols.w)])
    H = np.asarray(
        ca.Function("H", [tr.symbols.w, tr.symbols.p], [ca.hessian(L, tr.symbols.w)[0]])(w, p)
    )
    h = 1e-6
    fd = np.column_stack(
        [
            (np.asarray(grad(w + h * e, p)) - np.asarray(grad(w - h * e, p))).ravel() / (2 * h)
            for e in np.eye(w.size)
        ]
    )
    # central differences of the exact gradient: truncation and round-off both < 1e-5
    assert np.abs(H - fd).max() <= 1e-5 * max(1.0, np.abs(H).max())
    assert np.allclose(H, H.T)


def test_a_path_s_coefficients_are_fitted_once_per_kinds_of_limit(parabolic):
    """The coefficient spline is fitted once per path and kinds of limit (the rows' forms
    depend on which limits there are, not on their values): other values share it, other
    kinds get their own, equal to a fresh fit of theirs (exactly: the same computation)."""
    from spctom_casadi.solvers.transcription import coefficient_data, path_coefficients

    medium, high = sc.load_limits("elbow", "medium"), sc.load_limits("elbow", "high")
    assert path_coefficients(parabolic, medium)[1] is path_coefficients(parabolic, high)[1]
    fast = medium.with_joint_limits(velocity=np.full(parabolic.n, 2.0))
    (grid, values, live, rows), spline = path_coefficients(parabolic, fast)
    assert spline is not path_coefficients(parabolic, medium)[1]
    assert rows != path_coefficients(parabolic, medium)[0][3]  # the velocity rows
    fresh = coefficient_data(parabolic, fast)
    assert rows == fresh[3] and np.array_equal(values, fresh[1]) and np.array_equal(live, fresh[2])
