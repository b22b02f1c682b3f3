"""Tests for the quintic baseline (thesis 4.3, eqs. 4.7-4.11) in spctom_casadi.solvers.quintic."""

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

if importlib.util.find_spec("spctom_casadi") is None:  # running from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spctom_casadi import load_limits  # noqa: E402
from spctom_casadi.errors import PlanningError, Status  # noqa: E402
from spctom_casadi.solvers.quintic import (  # noqa: E402
    quintic_profile,
    solve_quintic,
    stretch_to_limits,
)

LINE_LENGTH = math.hypot(0.3, 0.2)  # the line (4.5) moves 0.3 m in y and 0.2 m in z


@pytest.fixture(scope="module")
def dyn(pd_line):
    return pd_line  # the SCORBOT on the line (4.5), shared by conftest.py


@pytest.fixture(scope="module")
def medium():
    return load_limits("scorbot", "medium")


def exact(t, tq):
    """The closed-form quintic s = 10u^3 - 15u^4 + 6u^5 and its t-derivatives, u = t / tq."""
    u = t / tq
    return (
        10 * u**3 - 15 * u**4 + 6 * u**5,
        (30 * u**2 - 60 * u**3 + 30 * u**4) / tq,
        (60 * u - 180 * u**2 + 120 * u**3) / tq**2,
        (60 - 360 * u + 360 * u**2) / tq**3,
    )


def test_profile_peaks_give_the_constants_of_4_8_and_4_9():
    u = np.linspace(0, 1, 200001)
    _, ds, dds, _ = quintic_profile(u)
    # 15/8 and 10/sqrt(3) are the exact peaks; a 2e-5 u grid resolves them to ~1e-9
    assert ds.max() == pytest.approx(15 / 8, rel=1e-8)
    assert np.abs(dds).max() == pytest.approx(10 / math.sqrt(3), rel=1e-8)
    assert 10 / math.sqrt(3) == pytest.approx(5.77, abs=5e-3)  # (4.9) rounds it to 5.77


def test_trajectory_matches_the_closed_form(dyn, medium):
    tq, N = 2.0, 400
    traj = solve_quintic(dyn, medium, duration=tq, intervals=N)
    t = np.random.default_rng(7).uniform(0, tq, 2000)
    s, sd, sdd, sddd = traj.state(t)
    es, esd, esdd, esddd = exact(t, tq)
    h, S4, S5 = tq / N, 360 / tq**4, 720 / tq**5  # max |d^4 s/dt^4|, |d^5 s/dt^5|
    # Taylor bounds of the mean-jerk cubic against the quintic on one interval (module doc):
    # s: S4 h^4/24 + S5 h^5/36, sd: S4 h^3/12 + S5 h^4/24, sdd: S4 h^2/8 + 0.07 S5 h^3,
    # sddd (a staircase): S4 h/2 + S5 h^2/3; 1 % slack for rounding.
    assert np.abs(s - es).max() <= 1.01 * (S4 * h**4 / 24 + S5 * h**5 / 36)
    assert np.abs(sd - esd).max() <= 1.01 * (S4 * h**3 / 12 + S5 * h**4 / 24)
    assert np.abs(sdd - esdd).max() <= 1.01 * (S4 * h**2 / 8 + 0.07 * S5 * h**3)
    assert np.abs(sddd - esddd).max() <= 1.01 * (S4 * h / 2 + S5 * h**2 / 3)
    # "negligible": relative to the peaks 1, 15/(8 tq), 5.77/tq^2
    assert np.abs(sd - esd).max() < 1e-6 * 15 / (8 * tq)
    assert np.abs(sdd - esdd).max() < 1e-4 * 5.77 / tq**2


def test_sdd_is_continuous_across_nodes(dyn, medium):
    traj = solve_quintic(dyn, medium, duration=2.0, intervals=50)
    h = np.diff(traj.t)
    end_sdd = traj.sdd + traj.sddd * h  # each cubic's sdd at its interval's end
    np.testing.assert_allclose(end_sdd[:-1], traj.sdd[1:], atol=1e-12)
    assert end_sdd[-1] == pytest.approx(0.0, abs=1e-12)  # at rest at the end (4.11)


def test_duration_from_v_max_and_a_max(dyn, medium):
    d = dyn.path.length()
    assert d == pytest.approx(LINE_LENGTH, rel=1e-9)  # trapezoid on a constant |r'|: exact
    v_max, a_max = 0.3, 0.5
    tv, ta = 15 * LINE_LENGTH / (8 * v_max), math.sqrt(5.77 * LINE_LENGTH / a_max)
    traj = solve_quintic(dyn, medium, v_max=v_max, a_max=a_max)
    assert traj.motion_time == pytest.approx(max(tv, ta), rel=1e-12)
    assert solve_quintic(dyn, medium, v_max=v_max).motion_time == pytest.approx(tv, rel=1e-12)
    assert solve_quintic(dyn, medium, a_max=a_max).motion_time == pytest.approx(ta, rel=1e-12)


def test_tool_speed_peaks_at_v_max(dyn, medium):
    """Independent of s: differentiate the tool positions of the sampled joint path."""
    v_max = 0.25  # t_v = 2.70 s dominates t_a = 1.21 s at a_max = 1.4
    traj = solve_quintic(dyn, medium, v_max=v_max, a_max=1.4)
    t = np.linspace(0, traj.motion_time, 4001)
    p = np.asarray(dyn.robot.fk_fun.map(t.size)(traj.sample(t).q.T)).T
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    # the chord speed near the peak underestimates it by ~ (dt/2)^2 |v''| / 6 ~ 1e-7
    assert speed.max() == pytest.approx(v_max, rel=1e-5)


def test_thesis_quintic_is_within_the_limits(dyn, medium):
    traj = solve_quintic(dyn, medium, duration=2.0)
    assert traj.status == Status.SUCCESS and traj.check_result.ok
    peak_rate = np.abs(traj.dense().torque_rate).max()
    # Table 5.1 gives the quintic's actuator jerk as 7 N m/s; we get 6.4; the thesis's figure is
    # printed to one digit, from its own grid and model handling, so allow 15 %
    assert peak_rate == pytest.approx(7.0, rel=0.15)


def test_fast_quintic_breaks_the_limits(dyn, medium):
    with pytest.raises(PlanningError) as err:
        solve_quintic(dyn, medium, duration=0.4)
    assert err.value.status == Status.LIMITS_VIOLATED
    assert err.value.trajectory is not None and err.value.trajectory.check_result.ok is False
    traj = solve_quintic(dyn, medium, duration=0.4, allow_violation=True)
    assert traj.status == Status.LIMITS_VIOLATED and traj.check_result.max_torque_ratio > 1


def test_stretch_to_limits_is_the_fastest_feasible(dyn, medium):
    traj = stretch_to_limits(dyn, medium, intervals=200)
    c = traj.check_result
    assert traj.status == Status.SUCCESS and c.ok
    assert max(c.max_torque_ratio, c.max_jerk_ratio) > 0.98  # a limit is (nearly) binding
    with pytest.raises(PlanningError):  # 1 % faster breaks a limit: minimal to ~1 %
        solve_quintic(dyn, medium, duration=0.99 * traj.motion_time, intervals=200)
    # the PCTOM (0.59 s, docs/method.md#thesis-numbers) bounds every feasible motion from below
    assert traj.motion_time > 0.59


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"duration": 0.0},
        {"duration": -1.0},
        {"duration": float("nan")},
        {"duration": 2.0, "v_max": 0.3},
        {"v_max": -0.3},
        {"a_max": 0.0},
        {"v_max": float("inf")},
        {"duration": 2.0, "intervals": 0},
        {"duration": 2.0, "intervals": 2.5},
    ],
)
def test_bad_inputs_raise(dyn, medium, kwargs):
    with pytest.raises(ValueError):
        solve_quintic(dyn, medium, **kwargs)
