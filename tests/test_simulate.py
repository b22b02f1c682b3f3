"""Tests for the tracking simulation (thesis 4.3, Table 5.1) in spctom_casadi.analysis.simulate."""

import importlib.util
import math
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

if importlib.util.find_spec("spctom_casadi") is None:  # running from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spctom_casadi import Robot, load_limits, load_robot  # noqa: E402
from spctom_casadi.analysis.simulate import (  # noqa: E402
    RISE_FACTOR,
    PIDGains,
    run_loop,
    simulate_tracking,
    tune_pid,
)
from spctom_casadi.solvers.quintic import solve_quintic  # noqa: E402


@pytest.fixture(scope="module")
def dyn(pd_line):
    return pd_line  # the SCORBOT on the line (4.5), shared by conftest.py


@pytest.fixture(scope="module")
def quintic(dyn):
    return solve_quintic(dyn, load_limits("scorbot", "medium"), duration=2.0)


def inertia_robot(J: float) -> Robot:
    return Robot("inertia", 1, lambda q: ca.SX(J), lambda q: ca.SX.zeros(1))


def test_rise_factor_of_a_critically_damped_step():
    """Solve 1 - (1 + x) exp(-x) = 0.1 and 0.9 by bisection, independently of the module."""

    def solve(level):
        lo, hi = 0.0, 20.0
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if 1 - (1 + mid) * math.exp(-mid) < level else (lo, mid)
        return lo

    assert solve(0.9) - solve(0.1) == pytest.approx(RISE_FACTOR, abs=1e-4)  # 4 digits kept


def test_tuning_formulas_on_the_scorbot():
    q0 = np.array([0.1, -0.6, 1.7])
    g = tune_pid(load_robot("scorbot"), q0, rise_time=0.2)
    # M_ii from Appendix B.2 (B-21..B-29) typed in from the thesis, not from the model file
    q2, q3 = q0[1], q0[2]
    M11 = (
        0.1575 * np.cos(2 * q2 + q3)
        + 0.033 * np.cos(q2)
        + 0.1575 * np.cos(q3)
        + 0.0478 * np.cos(2 * q2 + 2 * q3)
        + 0.27725 * np.cos(2 * q2)
        + 0.0525 * np.cos(q2 + q3)
        + 0.9499
    )
    J = np.array([M11, 0.315 * np.cos(q3) + 0.94, 0.1656])
    wn = RISE_FACTOR / 0.2
    np.testing.assert_allclose(g.kp, J * wn**2, rtol=1e-12)
    np.testing.assert_allclose(g.kd, 2 * J * wn, rtol=1e-12)  # zeta = 1: critical damping
    assert np.all(g.ki > 0) and np.all(g.ki < g.kp * g.kd / J)  # Routh: J s^3 + ... stable


@pytest.mark.parametrize("integral", [0.0, 0.01])
def test_rise_time_of_a_pure_inertia(integral):
    """10-90 % rise time of the regulation from a 1 rad offset (module doc) at 200 Hz."""
    J, rate = 0.5, 200
    rob = inertia_robot(J)
    g = tune_pid(rob, [0.0], rise_time=0.2, rate_hz=rate, integral_ratio=integral)
    run = run_loop(
        rob, np.zeros((rate + 1, 1)), np.array([1.0, 0.0]), g, friction=False, saturation=np.inf
    )
    y, t = 1.0 - run.q[:, 0], np.arange(rate + 1) / rate
    first = int(np.argmax(y > 0.95))  # the rise, before any overshoot
    rise = np.interp(0.9, y[:first], t[:first]) - np.interp(0.1, y[:first], t[:first])
    # Within 10 %: the hold and the backward-difference derivative add about half a period
    # of delay (2.5 ms, ~1 %), linear interpolation between 5 ms samples ~1 %, and the
    # integral action (slow pole near -0.01 wn) shortens the rise by about 4 %.
    assert rise == pytest.approx(0.2, rel=0.10)
    if integral == 0:  # the pure PD loop: only the discretization remains
        assert rise == pytest.approx(0.2, rel=0.03)
        assert y.max() < 1.01  # critically damped: no overshoot beyond discretization


def test_open_loop_feedforward_follows_the_plan(dyn, quintic):
    """No friction, no feedback, the planned torques fed forward: the model and integrator
    reproduce the plan. Error sources: the midpoint-sampled zero-order hold (second order in
    T: ~ |M^-1| Tddot T^2 t^2 / 48 ~ 1e-6 rad) and the mean-jerk representation's drift
    (trapezoid rule on sdd: ~ |q'| h^2 |dsddd| t / 24 ~ 4e-6 rad), over t = 0.3 s."""
    run = simulate_tracking(
        quintic, gains=PIDGains.zeros(3), friction=False, feedforward="model", horizon=0.3
    )
    err = np.abs(run.q - run.q_des).max()
    assert err < 1e-5
    # gravity alone fed forward leaves the dynamic torques out: the plan is lost by ~1e-2 rad
    grav = simulate_tracking(
        quintic, gains=PIDGains.zeros(3), friction=False, feedforward="gravity", horizon=0.3
    )
    assert np.abs(grav.q - grav.q_des).max() > 1e3 * err
    # refining the plan (4x intervals) and the hold (4x rate) removes most of the rest
    fine = solve_quintic(dyn, quintic.limits, duration=2.0, intervals=1600)
    run = simulate_tracking(
        fine,
        gains=PIDGains.zeros(3, 800),
        rate_hz=800,
        friction=False,
        feedforward="model",
        horizon=0.3,
    )
    assert np.abs(run.q - run.q_des).max() < err / 5  # second order in both: ~1/16


def test_rk4_converges_at_fourth_order(quintic):
    """Closed loop with friction (the stiffest case), 0.5 s: halving the RK4 step."""
    q = [simulate_tracking(quintic, substeps=m, horizon=0.5).q for m in (4, 8, 16)]
    d1, d2 = np.abs(q[1] - q[0]).max(), np.abs(q[2] - q[1]).max()
    assert d2 < d1 / 8  # fourth order gives 1/16; 1/8 leaves room for the noisy tanh region
    assert d2 < 1e-8  # so the default 10 substeps are accurate far below the errors studied


def test_saturation_is_respected(dyn):
    fast = solve_quintic(dyn, load_limits("scorbot", "medium"), duration=0.4, allow_violation=True)
    for sat in (10.0, 6.0):
        run = simulate_tracking(fast, saturation=sat, settle=0.2)
        assert np.abs(run.torque).max() <= sat  # clipped exactly, never above
        assert run.saturated.any()  # the limit was actually reached (else the test is void)


def test_tracking_measures(quintic):
    run = simulate_tracking(quintic)
    m = run.measures()
    assert m["motion_time"] == 2.0 and run.t[-1] == pytest.approx(2.5)  # settle = 0.5 s
    # the line (4.5): closed-form distance of the tool to x = 0.4, (y, z) on the segment
    u = np.array([0.0, 0.3, 0.2]) / math.hypot(0.3, 0.2)
    rel = run.position - np.array([0.4, -0.1, 0.3])
    dist = np.linalg.norm(rel - np.outer(rel @ u, u), axis=1)
    np.testing.assert_allclose(run.path_error, dist, atol=1e-9)  # the tool stays inside
    assert np.all(run.path_error <= run.cartesian_error + 1e-12)  # a path point is nearer
    assert m["max_cartesian_error_cm"] == pytest.approx(100 * run.cartesian_error.max())
    assert np.abs(run.torque).max() <= 10.0
    # Table 5.1 (experiment, quintic): max error 2.5 cm, RMS 2.3/1.8/1.4 deg. A simulation of
    # the friction-added model is not the real arm; require only the same order of magnitude.
    assert 0.25 < m["max_cartesian_error_cm"] < 10


@pytest.mark.parametrize(
    "kwargs",
    [
        {"rate_hz": 0.0},
        {"rate_hz": -200.0},
        {"rate_hz": float("nan")},
        {"substeps": 2.5},
        {"substeps": 0},
        {"substeps": True},
        {"feedforward": "torque"},
        {"settle": -1.0},
        {"horizon": 0.0},
        {"saturation": 0.0},
    ],
)
def test_bad_inputs_raise(quintic, kwargs):
    kwargs = {"horizon": 0.05, **kwargs}  # a short run where the input is valid
    with pytest.raises(ValueError):
        simulate_tracking(quintic, **kwargs)


def test_gains_for_another_rate_raise(quintic):
    gains = tune_pid(quintic.dynamics.robot, [0.0, -0.6, 1.7], rate_hz=200)
    with pytest.raises(ValueError, match="200"):
        simulate_tracking(quintic, gains=gains, rate_hz=100, horizon=0.05)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -1.0])
def test_bad_gains_raise(bad):
    with pytest.raises(ValueError):
        PIDGains(np.array([1.0, bad]), np.zeros(2), np.zeros(2), 200.0)
    with pytest.raises(ValueError):
        tune_pid(inertia_robot(0.5), [0.0], rise_time=bad)
