"""Plain retiming without a robot model (issue 14): toppra's degenerate robustness problems,
random 7-joint paths, fixed durations and the CLI.

Reference times are closed forms of the scalar problem a straight joint-space segment
reduces to (rest to rest over a distance D, every joint alike): with acceleration limit A
alone, T = 2 sqrt(D / A); with jerk limit J alone (A and v not reached), the jerk is
bang-bang +J, -J, -J, +J over four equal quarters and T = 4 (D / (2 J))^(1/3). Limits are
re-measured on the resampled q(t) by finite differences, not read from the certificate.
"""

from __future__ import annotations

import numpy as np
import pytest

from spctom_casadi.cli import main
from spctom_casadi.retime import read_waypoints, retime

Q0 = np.array([0.1, -0.2, 0.3, -0.4, 0.5, 0.6, -0.7])
V, A, J = 1.0, 2.0, 10.0


def _measured(traj, rate: float = 20000.0):
    """max |qd|, |qdd|, |qddd| per joint by central differences of q resampled at ``rate``."""
    q = traj.resample(rate).q
    dt = 1.0 / rate
    d1 = np.gradient(q, dt, axis=0)
    d2 = np.diff(q, 2, axis=0) / dt**2
    return np.abs(d1).max(axis=0), np.abs(d2).max(axis=0), d2


def test_ten_waypoints_5e_4_apart():
    """toppra's robustness problem: ten collinear waypoints 5e-4 apart on all joints."""
    wp = Q0 + np.arange(10)[:, None] * 5e-4
    D = 9 * 5e-4  # each joint's travel along the straight line
    pctom = retime(wp, velocity=V, acceleration=A)
    # the PCTOM's O(ds) grid conservatism: 1000 intervals, ~0.1 % (tests/test_pctom.py)
    assert pctom.motion_time == pytest.approx(2 * np.sqrt(D / A), rel=2e-3)
    smooth = retime(wp, velocity=V, acceleration=A, jerk=J)
    # N = 200 equal steps hold the four jerk quarters exactly; Ipopt's tol (1e-7) and the
    # back-off margin (<= 0.1 %) leave the time within 2e-3
    assert smooth.motion_time == pytest.approx(4 * (D / (2 * J)) ** (1 / 3), rel=2e-3)
    qd, qdd, _ = _measured(smooth)
    assert np.all(qd <= V) and np.all(qdd <= A * 1.001)  # the certificate's 0.1 %


def test_out_and_back_by_1e_5():
    """toppra's other degenerate problem: out by 1e-5 on all joints and back."""
    wp = np.array([Q0, Q0 + 1e-5, Q0])
    pctom = retime(wp, velocity=V, acceleration=A)
    travel = np.abs(pctom.resample(20000.0).q - Q0).max()  # the spline's turn point
    # out and back with |qdd| <= A: +A, -A (through the turn), +A: T = 4 sqrt(travel / A)
    assert pctom.motion_time == pytest.approx(4 * np.sqrt(travel / A), rel=2e-3)
    smooth = retime(wp, velocity=V, acceleration=A, jerk=J)
    one_way = 4 * (travel / (2 * J)) ** (1 / 3)  # rest to rest over the travel
    # slower than without jerk limits, faster than two rest-to-rest moves (it need not stop
    # accelerating at the turn)
    assert pctom.motion_time < smooth.motion_time < 2 * one_way
    assert smooth.check_result.ratios["torque_rate"] <= 1.001  # the joint jerk


@pytest.mark.parametrize("seed", [0, 1])
def test_random_7_joint_paths(seed):
    rng = np.random.default_rng(seed)
    wp = rng.uniform(-2.0, 2.0, (6, 7))
    v, a, j = rng.uniform(1, 3, 7), rng.uniform(2, 6, 7), rng.uniform(20, 60, 7)
    traj = retime(wp, velocity=v, acceleration=a, jerk=j)
    qd, qdd, _ = _measured(traj)
    # 20 kHz differences: O(dt^2 qdddd) below 1e-4 of the limits; the certificate's 0.1 %
    assert np.all(qd <= v * 1.001) and np.all(qdd <= a * 1.002)
    ratios = traj.check_result.ratios
    assert max(ratios.values()) >= 0.99  # time-optimal: some limit is reached
    np.testing.assert_allclose(traj.resample(100.0).q[[0, -1]], wp[[0, -1]], atol=1e-9)


def test_fixed_duration_is_the_optimum_slowed():
    wp = np.array([[0.0, 0.0, 0.0], [0.5, 0.2, -0.3], [1.0, 0.1, 0.2]])
    fast = retime(wp, velocity=2.0, acceleration=5.0)
    slow = retime(wp, velocity=2.0, acceleration=5.0, duration=3.0)
    alpha = fast.motion_time / 3.0
    assert slow.motion_time == pytest.approx(3.0, rel=1e-12)
    # velocity scales with alpha, acceleration with alpha^2 (exact time scaling)
    r_fast, r_slow = fast.check_result.ratios, slow.check_result.ratios
    assert r_slow["joint_velocity"] == pytest.approx(alpha * r_fast["joint_velocity"], rel=1e-3)
    assert r_slow["torque"] == pytest.approx(alpha**2 * r_fast["torque"], rel=1e-3)
    with pytest.raises(ValueError, match="shorter than the time-optimal motion"):
        retime(wp, velocity=2.0, acceleration=5.0, duration=0.5 * fast.motion_time)


def test_retime_needs_acceleration_limits():
    with pytest.raises(ValueError, match="needs joint acceleration limits"):
        retime(np.array([[0.0], [1.0]]), velocity=1.0)


def test_read_waypoints_errors(tmp_path):
    good = tmp_path / "wp.csv"
    good.write_text("a,b\n0,0\n1,2\n")
    q, names = read_waypoints(good)
    assert names == ("a", "b") and q.shape == (2, 2)
    bad = tmp_path / "bad.csv"
    bad.write_text("0,0\n1,x\n")
    with pytest.raises(ValueError, match="bad.csv, line 2: not a row of numbers"):
        read_waypoints(bad)


def test_cli_retime(tmp_path, capsys):
    wp = tmp_path / "wp.csv"
    wp.write_text("j1,j2\n0,0\n0.5,0.2\n1.0,0.1\n")
    out = tmp_path / "plan.csv"
    argv = ["retime", str(wp), "--velocity", "2", "--acceleration", "5,4"]
    assert main([*argv, "--csv", str(out), "--rate", "100"]) == 0
    assert "worst ratios velocity" in capsys.readouterr().out and out.exists()
    assert main([*argv, "--duration", "0.01"]) == 2
    assert "shorter than the time-optimal" in capsys.readouterr().err


def test_cli_retime_keeps_position_limits(tmp_path):
    """--position-min/--position-max keep the spline through the waypoints inside them: the
    natural spline through 0, 1, 1, 0 overshoots 1 between the two 1s (the check's
    independent reason), the kept one stays below 1 at 2 kHz (up to the spline's own 1e-9
    position tolerance)."""
    wp = tmp_path / "wp.csv"
    wp.write_text("0,0\n1,0.2\n1,0.4\n0,0.6\n")

    def highest(*extra) -> float:
        out = tmp_path / "plan.csv"
        argv = ["retime", str(wp), "--acceleration", "5", "--csv", str(out), "--rate", "2000"]
        assert main([*argv, *extra]) == 0
        data = np.genfromtxt(out, delimiter=",", names=True)
        return float(data["q1"].max())

    assert highest() > 1.005  # 1.008 on the quintic spline: the overshoot is real
    assert highest("--position-min=-2", "--position-max", "1") <= 1.0 + 1e-9


def test_retime_failures_speak_of_accelerations_not_torques():
    """The kinematic robot's rows are its joint accelerations ("torque") and jerks ("torque
    rate"): a failure is reported in those words, the status kept."""
    from spctom_casadi.errors import PlanningError, Status
    from spctom_casadi.retime import kinematic_words

    assert kinematic_words("torque 1.2 at t = 0.1 s, torque_rate 1.3") == (
        "joint acceleration 1.2 at t = 0.1 s, joint jerk 1.3"
    )
    with pytest.raises(PlanningError) as err:  # no motion within 1e-3 s
        retime([[0.0, 0.0], [1.0, 0.5]], acceleration=5.0, jerk=50.0, max_time=1e-3)
    assert err.value.status in (Status.INFEASIBLE, Status.NOT_CONVERGED)
    assert "torque" not in str(err.value)
