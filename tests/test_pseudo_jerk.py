"""The pseudo-jerk's two forms in the Ipopt transcription (issue 13): "linear" (continuous,
linear in each interval: states s, sd, sdd, sddd and a constant pseudo-snap, the default) and
"constant" (the design card's). The quartic pieces against an independent integration, the
joins, the order of convergence on a problem with a closed-form optimum, the old form still
certified, the certificate's new checks, the export round trips, the local back-off (the
compiled code's key: tests/test_compiled.py)."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import spctom_casadi as sc
from spctom_casadi.cli import main
from spctom_casadi.model.joint_path import JointPath
from spctom_casadi.retime import kinematic_limits, kinematic_robot
from spctom_casadi.solvers import transcription
from spctom_casadi.solvers.transcription import Transcription, solve_ipopt
from spctom_casadi.trajectory import Trajectory


@pytest.fixture(scope="module")
def parabolic():
    return sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("parabolic"))


@pytest.fixture(scope="module")
def linear_plan(parabolic):
    return solve_ipopt(parabolic, sc.load_limits("elbow", "medium"), intervals=60)


def test_the_default_is_the_linear_form(linear_plan):
    assert linear_plan.info.control == "linear" and linear_plan.pseudo_jerk == "linear"
    assert linear_plan.sdddd is not None and linear_plan.sdddd.size == 60


def test_quartic_pieces_match_an_independent_integration(linear_plan):
    """s, sd, sdd, sddd of the plan's resampling against scipy's integration of the quadruple
    integrator from rest, driven only by the plan's pseudo-snap and time grid (not by its
    node values): the pieces are the exact solution, and the NLP's defects hold the nodes on
    it. Tolerances: the integrator's rtol 1e-11 (and atol 1e-12) over 60 intervals, and
    the defects Ipopt leaves (its tol 1e-7 on the scaled problem; the equality rows end
    near 1e-12), accumulated over the nodes, are well inside 1e-7 of each quantity's scale."""
    traj = linear_plan
    state0 = [0.0, 0.0, 0.0, traj.sddd[0]]  # from rest; the jerk at t = 0 is free
    t_eval = np.linspace(0.0, traj.motion_time, 2001)
    parts, x0 = [], state0
    for i in range(traj.t.size - 1):  # interval by interval: the snap is piecewise constant
        span = (traj.t[i], traj.t[i + 1])
        inside = t_eval[(t_eval >= span[0]) & (t_eval < span[1])]
        sol = solve_ivp(
            lambda _t, x, v=traj.sdddd[i]: [x[1], x[2], x[3], v],
            span,
            x0,
            t_eval=np.r_[inside, span[1]],
            rtol=1e-11,
            atol=1e-12,
            method="DOP853",
        )
        parts.append(sol.y[:, :-1])
        x0 = sol.y[:, -1]
    reference = np.concatenate(parts, axis=1)
    times = t_eval[: reference.shape[1]]
    ours = np.vstack(traj.state(times))
    for k, name in enumerate(("s", "sd", "sdd", "sddd")):
        scale = np.max(np.abs(reference[k]))
        err = np.max(np.abs(ours[k] - reference[k])) / scale
        assert err <= 1e-7, (name, err)
    # resample (a controller's rate) is the same polynomial evaluation
    smp = traj.resample(500.0)
    assert np.allclose(np.vstack(traj.state(smp.t))[:3], [smp.s, smp.sd, smp.sdd], rtol=0)


def test_the_pieces_join_exactly(linear_plan):
    """Each interval's quartic, evaluated at its end, gives the next node's s, sd, sdd and
    sddd: the defects are Ipopt's equality rows (tol 1e-7 on the scaled problem; they end
    at 1e-12 or below on every plan measured, docs/speed.md "Sixth round"), so 1e-8 of the
    quantity's scale leaves room for the scaling."""
    traj = linear_plan
    ends = traj.node_ends()
    nodes = (traj.s, traj.sd, np.r_[traj.sdd, 0.0], np.r_[traj.sddd, ends[3][-1]])
    for name, end, node in zip(("s", "sd", "sdd", "sddd"), ends, nodes, strict=True):
        scale = max(np.max(np.abs(node)), 1.0 if name == "s" else 1e-300)
        assert np.max(np.abs(end[:-1] - node[1:-1])) <= 1e-8 * scale, name
    assert traj.check_result.ok and traj.motion_defects() == []


def _curved_problem():
    """One joint, identity dynamics (retime.py: the "torque rate" is the joint jerk), along
    q(s) = s + s^2 / 2 with a jerk limit J only (the acceleration limit 1e3 is never near).
    The time law in q is the scalar rest-to-rest problem over D = q(1) - q(0) = 1.5, whose
    optimum is bang-bang in the jerk, +J, -J, -J, +J over four equal quarters:
    T* = 4 (D / (2 J))^(1/3) (tests/test_retime.py). In s the jerk row has state terms
    (q' sddd + 3 q'' sd sdd + q''' sd^3), so a pseudo-jerk constant per interval cannot follow
    the optimum: the mesh's first-order loss, and the case for the linear form."""
    J, D = 10.0, 1.5
    dyn = sc.PathDynamics(kinematic_robot(1), JointPath("curved", lambda s: s + 0.5 * s**2))
    return dyn, kinematic_limits(1, acceleration=1e3, jerk=J), 4 * (D / (2 * J)) ** (1 / 3)


@pytest.mark.parametrize("control, order", [("linear", 2.0), ("constant", 1.0)])
def test_order_of_convergence_on_a_closed_form_optimum(control, order):
    """The motion time's gap to T* halves (constant) or quarters (linear) as N doubles.
    N = 40, 80, 160 put the jerk's switches at T/4 and 3T/4 on nodes for both forms, so the
    gap is the representation's alone; measured orders 2.00 / 2.00 and 1.02 / 1.01 (gaps
    1.4e-3 ... 8.6e-5 and 8.4e-3 ... 2.1e-3), the T error Ipopt's tol leaves (~1e-6
    relative at most) far below them: +-0.2 on the order is slack for other machines'
    round-off, not for another order."""
    dyn, limits, T_star = _curved_problem()
    gaps = []
    for N in (40, 80, 160):
        traj = solve_ipopt(dyn, limits, intervals=N, control=control)
        # a plan certified to the ratio w can be at most w^(-1/3) faster than T*
        # (the optimum with the jerk limit w J): never below the true optimum otherwise
        w = traj.check_result.ratios["torque_rate"]
        assert traj.motion_time >= T_star * max(w, 1.0) ** (-1 / 3) * (1 - 1e-9)
        gaps.append(traj.motion_time / T_star - 1)
    observed = np.log2(np.array(gaps[:-1]) / np.array(gaps[1:]))
    assert np.all(np.abs(observed - order) <= 0.2), observed


def test_the_constant_form_is_still_available_and_certified(parabolic):
    limits = sc.load_limits("elbow", "medium")
    traj = solve_ipopt(parabolic, limits, intervals=60, control="constant")
    assert traj.info.control == "constant" and traj.sdddd is None
    assert traj.pseudo_jerk == "constant"
    assert traj.check_result.ok  # certified: every limit within 0.1 %, a motion
    # the dense check asks the jerk of the constant form to join nowhere (it jumps)
    assert np.max(np.abs(np.diff(traj.sddd))) > 0


def test_bad_control_is_refused(parabolic):
    with pytest.raises(ValueError, match="control must be one of"):
        Transcription(parabolic, 20, control="quadratic")


def test_a_jerk_that_does_not_join_is_not_a_motion(linear_plan):
    """The linear form promises a continuous pseudo-jerk: a jump in sddd at a node is a
    defect of the motion (while the constant form may jump)."""
    sddd = linear_plan.sddd.copy()
    k = 30
    sddd[k] += 0.01 * np.max(np.abs(sddd))  # 1 %: ten times the certificate's tolerance
    bad = Trajectory(
        linear_plan.dynamics,
        linear_plan.limits,
        linear_plan.t,
        linear_plan.s,
        linear_plan.sd,
        linear_plan.sdd,
        sddd,
        "tampered",
        sdddd=linear_plan.sdddd,
    )
    defects = bad.motion_defects()
    assert any("sddd jumps" in d and f"node {k}" in d for d in defects), defects
    # the same jump is allowed where the form says the jerk may jump
    bad.jerk_jumps = True
    assert not any("sddd" in d for d in bad.motion_defects())


def test_sd_below_zero_inside_a_quartic_piece_is_caught(parabolic):
    """sd(tau) of a quartic piece is a cubic: here positive at both ends of the one interval,
    negative between (its minimum where sdd = a + j tau + v tau^2 / 2 = 0), which only the
    roots of that quadratic find (the cubic pieces' vertex -a / j is outside [0, h] here)."""
    # sd(tau) = 1 - 3 tau + tau^3 on [0, 2]: sd(0) = 1, sd(2) = 3, min at tau = 1: -1
    a, j, v = -3.0, 0.0, 6.0
    h, sd0 = 2.0, 1.0
    s1 = sd0 * h + a * h**2 / 2 + j * h**3 / 6 + v * h**4 / 24
    sd1 = sd0 + a * h + j * h**2 / 2 + v * h**3 / 6
    traj = Trajectory(
        parabolic,
        sc.load_limits("elbow", "medium"),
        [0.0, h],
        [0.0, s1],
        [sd0, sd1],
        [a],
        [j],
        "synthetic",
        sdddd=[v],
    )
    assert traj._sd_minima()[0] == pytest.approx(-1.0, abs=1e-12)
    assert any("s runs backwards" in d for d in traj.motion_defects())


def test_save_load_csv_and_json_keep_the_representation(linear_plan, tmp_path):
    buffer = io.BytesIO()
    linear_plan.save(buffer)
    buffer.seek(0)
    back = Trajectory.load(buffer, linear_plan.dynamics, linear_plan.limits)
    assert back.pseudo_jerk == "linear"
    np.testing.assert_array_equal(back.sdddd, linear_plan.sdddd)
    t = np.linspace(0.0, linear_plan.motion_time, 777)
    np.testing.assert_array_equal(np.vstack(back.state(t)), np.vstack(linear_plan.state(t)))
    assert back.certified().check_result.ok
    # the CSV's sddd column is the pseudo-jerk at the nodes, the end included
    linear_plan.to_csv(tmp_path / "plan.csv")
    rows = np.genfromtxt(tmp_path / "plan.csv", delimiter=",", names=True)
    np.testing.assert_allclose(rows["sddd"][:-1], linear_plan.sddd, rtol=1e-12, atol=0)
    assert rows["sddd"][-1] == pytest.approx(linear_plan.node_ends()[3][-1], rel=1e-12)
    linear_plan.to_json(tmp_path / "plan.json")
    report = json.loads((tmp_path / "plan.json").read_text())
    assert report["pseudo_jerk"] == "linear" and report["control"] == "linear"


def test_interval_ratios_agree_with_the_certificate(linear_plan):
    """The local back-off reads each interval's worst ratio from the same dense samples."""
    ratios = linear_plan.interval_ratios()
    assert ratios.shape == (60,)
    assert ratios.max() == pytest.approx(linear_plan.check().worst, rel=1e-12)


def test_the_local_back_off_beats_the_uniform_one(parabolic, monkeypatch):
    """At N = 60 the linear form's first plan breaks a torque rate between check points on a
    few intervals. Backing off only those keeps the motion time; with the local back-off
    switched off, the certificate's uniform back-off shrinks every limit and costs more."""
    limits = sc.load_limits("elbow", "medium")
    local = solve_ipopt(parabolic, limits, intervals=60)
    assert local.info.local_backoffs >= 1 and local.info.backoffs == 0
    monkeypatch.setattr(transcription, "LOCAL_BACKOFFS", 0)
    uniform = solve_ipopt(parabolic, limits, intervals=60)
    assert uniform.info.backoffs >= 1 and uniform.check_result.ok
    assert local.motion_time < uniform.motion_time


@pytest.mark.parametrize("control", ["linear", "constant"])
def test_cli_control_flag(tmp_path, control):
    out = tmp_path / "plan.json"
    args = ["solve", "--intervals", "40", "--control", control, "--json", str(out)]
    assert main(args) == 0
    report = json.loads(out.read_text())
    assert report["control"] == control and report["pseudo_jerk"] == control
