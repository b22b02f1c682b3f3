"""The vertex rows between the check points (spctom_casadi/solvers/intervals.py, issue 13's
seventh round): what they promise about the parabola through an interval's samples, and
that a plan with them breaks its limits between the check points far less than one with
plain samples, so that it needs no back-off re-solve."""

import casadi as ca
import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi.solvers import intervals
from spctom_casadi.solvers.certify import TOLERANCE
from spctom_casadi.solvers.quintic import stretch_to_limits
from spctom_casadi.solvers.transcription import Transcription

EPS = intervals.VERTEX_EPSILON
T = np.linspace(0.0, 1.0, 4001)


def _parabolas(count: int):
    """Parabolas z(t) = p - k (t - t_v)^2 of every curvature (either sign), vertex position
    (inside and outside [0, 1]) and peak near a normalized limit of 1."""
    rng = np.random.default_rng(11)
    for _ in range(count):
        k = rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(-4, 0.5)
        p, t_v = rng.uniform(0.9, 1.1), rng.uniform(-0.5, 1.5)
        yield lambda t, p=p, k=k, t_v=t_v: p - k * (t - t_v) ** 2


def _vertex_row(z0: float, zm: float, z1: float) -> float:
    return float(intervals.vertex_rows([ca.DM(z0), ca.DM(zm), ca.DM(z1)])[1])


def test_a_parabola_within_its_rows_stays_within_the_vertex_bound():
    # The promise of intervals.vertex_rows: if the rows at an interval's start and end and its
    # vertex row are within [-1, 1], the parabola through the three samples is within
    # 1 + eps / 4 + c^2 / (1 + c) (c the vertex row's own term) everywhere on the interval.
    # Checked against the parabola's maximum on 4001 points; the plain samples promise
    # nothing of the kind (the second assertion: the bound is not vacuous).
    vertex_worst, sample_worst = 0.0, 0.0
    for z in _parabolas(20000):
        z0, zm, z1 = z(0.0), z(0.5), z(1.0)
        peak = np.abs(z(T)).max()
        c = (np.hypot(z1 - z0, EPS) - EPS) / 4
        if max(abs(z0), abs(_vertex_row(z0, zm, z1)), abs(z1)) <= 1.0:
            vertex_worst = max(vertex_worst, peak - (1 + EPS / 4 + c**2 / (1 + c)))
        if max(abs(z0), abs(zm), abs(z1)) <= 1.0:
            sample_worst = max(sample_worst, peak - (1 + EPS / 4 + c**2 / (1 + c)))
    assert vertex_worst <= 1e-9  # 4001 points resolve a parabola's peak to ~1e-8 of k
    assert sample_worst > 0.02  # a parabola can peak k / 16 above its samples


def test_the_vertex_row_is_the_sample_on_a_flat_row():
    # where a limit is active along an arc the three samples are equal (beta = 0): the row is
    # the sample itself, so the vertex rows cost an active arc nothing
    assert _vertex_row(0.99, 1.0, 0.99) == pytest.approx(1.0, abs=1e-16)
    assert _vertex_row(-0.3, -1.0, -0.3) == -1.0


@pytest.fixture(scope="module")
def first_plans(pd_parabolic):
    """The elbow default's first solve (N = 200) with each form of the rows between the check
    points: a tolerance of 2 % keeps the local back-off from re-solving, so the plan is
    Ipopt's own answer to the NLP."""
    limits = sc.load_limits("elbow", "medium")
    guess = stretch_to_limits(pd_parabolic, limits)
    plans = {}
    for between in intervals.BETWEEN:
        tr = Transcription(pd_parabolic, 200, limits=limits, compile=False, between=between)
        plans[between] = tr.solve(limits, guess, tolerance=0.02)
    return plans


def test_the_vertex_rows_keep_the_plan_within_its_limits_between_the_check_points(first_plans):
    # The samples' plan rides the torque rate's limit at the check points and breaks it in
    # between (1.25 % measured on interval 139: a back-off re-solve follows by default); the
    # vertex rows' plan stays within the parabola bound eps / 4 (the non-parabolic remainder
    # measured at ~1e-3 of the excess), below the certificate's tolerance of 0.1 %.
    worst = {b: plan.check(per_interval=32).worst for b, plan in first_plans.items()}
    assert worst["vertex"] <= 1 + EPS / 4
    assert worst["samples"] > 1 + EPS / 4
    assert worst["vertex"] <= 1 + TOLERANCE


def test_the_vertex_rows_cost_no_motion_time(first_plans):
    # Exact on flat arcs and at a peak on the midpoint, the vertex rows give up less than the
    # back-off the samples' plan needs: the default's certified T at N = 200 is within 0.1 %
    # of the mesh-converged optimum (issue 13's target; T_inf = 2.447116 s, the Richardson
    # limit of N = 400 ... 1600, benchmarks/bench_speed_results.md), as the samples' is.
    assert first_plans["vertex"].motion_time <= 2.447116 * (1 + 1e-3)
    assert first_plans["vertex"].motion_time >= 2.447116 * (1 - 1e-4)  # a coarse grid is not faster


def test_the_vertex_rows_are_the_default_with_one_check_point_only(pd_parabolic):
    # with none there is nothing between the samples to bound; with two or more the denser
    # samples bound the bulges themselves (Transcription's docstring has the measurements)
    limits = sc.load_limits("elbow", "medium")
    forms = {k: Transcription(pd_parabolic, 8, k, limits=limits).between for k in (0, 1, 2, 3)}
    assert forms == {0: "samples", 1: "vertex", 2: "samples", 3: "samples"}


def test_an_unknown_form_of_the_rows_is_refused(pd_parabolic):
    with pytest.raises(ValueError, match="between must be one of"):
        Transcription(pd_parabolic, 20, limits=sc.load_limits("elbow", "medium"), between="max")
