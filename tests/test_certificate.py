"""The certificate (Trajectory.check / certified, limit_ratio) against independent
computations, and trajectories with known defects, each of which must be refused.

Independent route (:mod:`spctom_casadi.analysis.recheck`): the joint path q(s) only (the IK
positions), q(t) along each interval's own cubic s(tau), joint velocity, acceleration and jerk
by central differences in time (Richardson-extrapolated), torques by the robot's inverse
dynamics M qdd + C(qd, qd) + G (B-1), torque rates by the chain rule through that function.
No path coefficient (A, B, Cg, a, b, c, d and the derivatives of q(s)) is used.

Defective trajectories are built from two families whose joins are exact by construction:
constant sdd per interval, x = sd^2 linear in s, dt = 2 ds / (sd_i + sd_i+1) (the PCTOM's own
steps, sdd jumping at the nodes: the one-sided cases), and a rest-to-rest motion of four
constant-jerk phases integrated exactly, with nodes placed freely (the interior cases).
The limits are then set from the independent values so that one chosen sample (at the start
or at the end of an interval; inside one: a few around a smooth peak) is the only one beyond.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi.analysis import recheck
from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem.limits import KIND, Limits, limit_ratio
from spctom_casadi.solvers.pctom import solve_pctom
from spctom_casadi.solvers.quintic import solve_quintic
from spctom_casadi.trajectory import DENSE_PER_INTERVAL, TOLERANCE, Check, Trajectory

FRACTIONS = np.linspace(0.0, 1.0, DENSE_PER_INTERVAL + 1)  # the check's samples per interval
KINDS_TESTED = ("torque", "torque_rate", "joint_velocity", "joint_acceleration", "joint_jerk")
EXCESS = 1.005  # the designed ratio of the one violating sample: beyond 1 + TOLERANCE


@pytest.fixture(scope="module")
def dyn():
    return sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("parabolic"))


def sampled(traj: Trajectory, kind: str) -> np.ndarray:
    """The independent values at the dense check's samples, in its order: (N * 9, n)."""
    return recheck.dense_quantities(traj)[kind]


def x_family(dyn, x_inner: np.ndarray, s: np.ndarray | None = None) -> Trajectory:
    """The exact-join family: nodes s (uniform by default), x = sd^2 given inside, 0 at the
    ends; constant sdd = dx / (2 ds) per interval; PCTOM-like, sdd jumps at the nodes."""
    x = np.r_[0.0, x_inner, 0.0]
    s = np.linspace(0.0, 1.0, x.size) if s is None else s
    ds, sd = np.diff(s), np.sqrt(x)
    t = np.r_[0.0, np.cumsum(2 * ds / (sd[:-1] + sd[1:]))]
    limits = Limits.symmetric([1e9] * dyn.n)  # replaced by the test's own limits
    u = np.diff(x) / (2 * ds)
    return Trajectory(dyn, limits, t, s, sd, u, np.zeros(u.size), "x_family", sdd_jumps="nodes")


def limits_for(traj: Trajectory, kind: str, joint: int, bound: float) -> Limits:
    """Limits of ``kind`` with ``bound`` on ``joint`` (twice the largest |value| elsewhere),
    torque (always limited) at twice its largest |value| unless it is the kind tested."""
    values = {k: np.abs(sampled(traj, k)).max(axis=0) for k in ("torque", kind)}
    loose = {k: 2 * v + 1e-6 for k, v in values.items()}
    loose[kind][joint] = bound
    torque = loose["torque"]
    lim = Limits.symmetric(torque)
    if kind == "torque_rate":
        return Limits.symmetric(torque, loose[kind])
    if kind != "torque":
        field = KIND[kind].fields[0]
        lim = replace(lim, **{field: loose[kind]}).validated()
    return lim


SPIKE = np.array([0.5, 0.8, 1.0, 1.1, 1.15, 1.1, 1.0, 0.8, 0.5, 0.3, 0.15])  # x inside


def designed_defect(dyn, kind: str, where: str) -> tuple[Trajectory, int]:
    """A trajectory of the exact-join family and limits under which exactly one dense sample
    breaks ``kind``: 'start' (the first sample of an interval), 'end' (its last sample, the
    one-sided limit at the next node), 'inside'. Returns (trajectory, sample index).

    Search: spikes of x at each interior node (sdd jumps from +U to -U there, so the two
    one-sided values at that node differ), every joint; the first whose largest |value|
    over all samples sits at a sample of the wanted place, 2 % clear of every other sample,
    wins (asserted, so the construction itself is checked).
    """
    if where == "inside":
        return _inside_defect(dyn, kind)
    fr = np.tile(FRACTIONS, SPIKE.size + 1)
    place = {"start": fr == 0, "end": fr == 1}[where]
    for k in range(2, SPIKE.size - 1):
        x = SPIKE.copy()
        x[k] *= 3.0
        traj = x_family(dyn, x)
        v = np.abs(sampled(traj, kind))
        for j in range(dyn.n):
            d = int(np.argmax(v[:, j]))
            others = np.delete(v[:, j], d)
            if place[d] and v[d, j] > 1.02 * others.max():
                bound = v[d, j] / EXCESS
                return replace(traj, limits=limits_for(traj, kind, j, bound)), d
    raise AssertionError(f"no {where} defect of {kind} found by the search")


def jerk_phases(dyn, duration: float, splits=()) -> Trajectory:
    """Rest to rest in ``duration``: pseudo-jerk +J, -J, -J, +J for tau = duration / 4 each,
    with J = 1 / (2 tau^3) so that s(duration) = 2 J tau^3 = 1; sdd continuous, 0 at both
    ends. Nodes at the jerk's jumps (tau, 3 tau) and at ``splits``; the states integrated
    exactly (the joins hold to round-off)."""
    tau = duration / 4
    t = np.unique(np.r_[0.0, tau, 3 * tau, duration, splits])
    h = np.diff(t)
    jerk = np.where((t[:-1] + h / 2 > tau) & (t[:-1] + h / 2 < 3 * tau), -1.0, 1.0)
    jerk = jerk / (2 * tau**3)
    x = np.zeros((t.size, 3))  # s, sd, sdd
    for i, (hi, j) in enumerate(zip(h, jerk, strict=True)):
        s0, v, a = x[i]
        x[i + 1] = (
            s0 + v * hi + a * hi**2 / 2 + j * hi**3 / 6,
            v + a * hi + j * hi**2 / 2,
            a + j * hi,
        )
    lim = Limits.symmetric([1e9] * dyn.n)
    return Trajectory(dyn, lim, t, x[:, 0], x[:, 1], x[:-1, 2], jerk, "jerk_phases")


def _inside_defect(dyn, kind: str) -> tuple[Trajectory, int]:
    """On the jerk-phase motion every quantity is smooth between the jerk's jumps: find the
    time t* where joint j peaks (on a fine grid), put t* at the middle of an interval as wide
    as the jumps allow, and keep it if the largest sample is inside that interval and every
    node sample stays below the limit. Durations 3 s and 8 s (at 8 s the gravity term d sd
    of the torque rate dominates the jerk's own a sddd)."""
    for duration in (3.0, 8.0):
        jumps = np.array([0.0, 0.25, 0.75, 1.0]) * duration
        fine = jerk_phases(dyn, duration, np.linspace(0.0, duration, 121))
        t_fine = fine.dense().t
        v = np.abs(sampled(fine, kind))
        for j in np.argsort(-v.max(axis=0)):
            t_star = float(t_fine[np.argmax(v[:, j])])
            room = np.abs(jumps - t_star).min()
            if room < 0.05 * duration:
                continue  # at a jump of the jerk: a node case
            w = min(0.15 * duration, 1.8 * room)
            traj = jerk_phases(dyn, duration, [t_star - w / 2, t_star + w / 2])
            u = np.abs(sampled(traj, kind))[:, j]
            fr = np.tile(FRACTIONS, traj.t.size - 1)
            nodes = (fr == 0) | (fr == 1)
            d = int(np.argmax(u))
            if not nodes[d] and u[nodes].max() * EXCESS * (1 + 2 * TOLERANCE) < u[d]:
                return replace(traj, limits=limits_for(traj, kind, int(j), u[d] / EXCESS)), d
    raise AssertionError(f"no inside defect of {kind} found by the search")


# ------------------------------------------------------------------ limit_ratio


def test_limit_ratio_against_the_distance_to_the_nearer_limit():
    """limit_ratio = 1 - 2 (distance inside to the nearer limit) / range, or 1 + 2 (distance
    outside) / range: the same number by another route, on asymmetric limits."""
    rng = np.random.default_rng(3)  # any values: the identity is exact
    lo, hi = np.array([-2.0, -1.0, 0.5]), np.array([3.0, 4.0, 2.0])
    v = rng.uniform(-6, 7, (500, 3))
    inside = np.minimum(v - lo, hi - v)  # < 0 outside: minus the distance to the limit
    expected = (1 - 2 * inside / (hi - lo)).max(axis=1)
    np.testing.assert_allclose(limit_ratio(v, lo, hi), expected, rtol=1e-12)
    np.testing.assert_allclose(limit_ratio(np.vstack([lo, hi]), lo, hi), [1.0, 1.0])
    assert limit_ratio((lo + hi) / 2, lo, hi)[0] == pytest.approx(0.0, abs=1e-15)


def test_limit_ratio_of_symmetric_limits_is_the_thesis_ratio():
    v = np.array([[30.0, -60.0, 10.0]])
    top = np.array([140.0, 140.0, 50.0])
    assert limit_ratio(v, -top, top)[0] == pytest.approx(60 / 140, rel=1e-15)


# ------------------------------------------------------------------ check and certified


@pytest.fixture(scope="module")
def quintic(dyn):
    """A certified quintic with every kind limited (joint limits well above its peaks)."""
    lim = sc.load_limits("elbow", "medium").with_joint_limits(velocity=3.0, acceleration=6.0)
    return solve_quintic(dyn, replace(lim, joint_jerk_max=np.full(3, 40.0)), duration=8.0)


@pytest.mark.parametrize("kind", KINDS_TESTED)
def test_check_ratios_agree_with_the_independent_values(quintic, kind):
    """The worst ratio of every kind and where it is, against the inverse dynamics and finite
    differences on the same samples (to 5e-5: the differences' error is below 1e-5)."""
    c = quintic.check()
    values = sampled(quintic, kind)
    r = limit_ratio(values, *KIND[kind].bounds(quintic.limits))
    assert c.ratios[kind] == pytest.approx(r.max(), rel=5e-5)
    t = np.repeat(quintic.t[:-1], FRACTIONS.size) + np.tile(FRACTIONS, quintic.t.size - 1) * (
        np.repeat(np.diff(quintic.t), FRACTIONS.size)
    )
    assert c.t_worst[kind] == pytest.approx(t[np.argmax(r)], abs=1e-12)
    assert c.samples == t.size and not c.defects


def test_certified_returns_a_good_plan_and_refuses_a_broken_one(quintic):
    assert quintic.certified() is quintic and quintic.status == Status.SUCCESS
    worst = quintic.check().ratios["torque"]
    tight = replace(quintic.limits, torque_max=quintic.limits.torque_max * worst / EXCESS)
    tight = replace(tight, torque_min=-tight.torque_max)
    bad = replace(quintic, limits=tight, status=Status.SUCCESS)
    with pytest.raises(PlanningError) as err:
        bad.certified()
    assert err.value.status == Status.LIMITS_VIOLATED and bad.status == Status.LIMITS_VIOLATED
    assert bad.check_result.ratios["torque"] == pytest.approx(EXCESS, rel=1e-9)


def test_a_pctom_is_certified(dyn):
    """The PCTOM itself passes (sdd jumps at its nodes by design, sdd_jumps='nodes')."""
    traj = solve_pctom(dyn, sc.load_limits("elbow"), intervals=200)
    assert traj.sdd_jumps == "nodes" and not traj.check_result.defects


# ------------------------------------------------------------------ defects refused


# joint velocity is continuous at the nodes (q' sd): it has no one-sided case
CASES = [(k, w) for k in KINDS_TESTED for w in ("inside", "start", "end")]
CASES = [(k, w) for k, w in CASES if k != "joint_velocity" or w == "inside"]


@pytest.mark.parametrize(("kind", "where"), CASES)
def test_one_broken_sample_is_refused(dyn, kind, where):
    """Each limited quantity broken by 0.5 % at one sample only: inside an interval, at an
    interval's start, at its end (the one-sided limit at the next node)."""
    traj, d = designed_defect(dyn, kind, where)
    c = traj.check()
    r = limit_ratio(sampled(traj, kind), *KIND[kind].bounds(traj.limits))
    assert r[d] == pytest.approx(EXCESS, rel=1e-4)  # the construction: this sample beyond
    fr = np.tile(FRACTIONS, traj.t.size - 1)
    beyond = r > 1 + TOLERANCE
    if where == "inside":  # a smooth peak: its neighbours too, but no node sample
        assert not np.any(beyond & ((fr == 0) | (fr == 1)))
    else:
        assert np.sum(beyond) == 1
    assert not c.defects and c.ratios[kind] == pytest.approx(EXCESS, rel=1e-4)
    with pytest.raises(PlanningError) as err:
        traj.certified()
    assert err.value.status == Status.LIMITS_VIOLATED and kind in err.value.message


def test_a_within_limits_family_member_is_certified(dyn):
    """The control: the same construction with the bound 1 % above the peak passes."""
    traj, d = designed_defect(dyn, "torque", "end")
    lim = traj.limits
    ok = replace(traj, limits=replace(lim, torque_max=lim.torque_max * 1.02 * EXCESS))
    ok = replace(ok, limits=replace(ok.limits, torque_min=-ok.limits.torque_max))
    assert ok.certified() is ok


@pytest.fixture(scope="module")
def pctom(dyn):
    return solve_pctom(dyn, sc.load_limits("elbow"), intervals=200)


def refused(traj: Trajectory, what: str) -> PlanningError:
    with pytest.raises(PlanningError) as err:
        traj.certified()
    assert err.value.status == Status.ERROR and what in err.value.message
    return err.value


def test_a_halved_time_grid_is_refused(pctom):
    """Issue 12: the PCTOM with its time grid halved, T below the PCTOM's own lower bound."""
    fast = replace(pctom, t=pctom.t / 2, status=Status.SUCCESS)
    assert fast.motion_time < 0.51 * pctom.motion_time
    refused(fast, "do not join")


@pytest.mark.parametrize("name", ["s", "sd", "sdd"])
def test_a_broken_join_is_refused(dyn, quintic, name):
    """One node moved by 1 % of its quantity's scale (sdd on a plan that promises it
    continuous: the quintic)."""
    k = quintic.t.size // 3
    arrays = {"s": quintic.s.copy(), "sd": quintic.sd.copy(), "sdd": quintic.sdd.copy()}
    arrays[name][k] += 0.01 * np.abs(arrays[name]).max()
    refused(replace(quintic, **arrays), "do not join")


@pytest.mark.parametrize(
    ("change", "what"),
    [
        ({"s0": 0.01}, "s at the start"),
        ({"sd0": 0.05}, "sd at the start"),
        ({"s_end": -0.01}, "s at the end"),
        ({"sdd0": 0.05}, "sdd at the start"),
    ],
)
def test_a_wrong_end_state_is_refused(quintic, change, what):
    """The quintic shifted at one end (every later node moved with it, so the pieces still
    join): the motion does not start or end at rest at s = 0 or s = 1."""
    s, sd, sdd = quintic.s.copy(), quintic.sd.copy(), quintic.sdd.copy()
    if "s0" in change:
        s += change["s0"] * (1 - s)  # starts at 0.01, still ends at 1: joins rescaled
        sd *= 1 - change["s0"]
        sdd *= 1 - change["s0"]
        traj = replace(quintic, s=s, sd=sd, sdd=sdd, sddd=quintic.sddd * (1 - change["s0"]))
    elif "s_end" in change:
        f = 1 + change["s_end"]
        traj = replace(quintic, s=s * f, sd=sd * f, sdd=sdd * f, sddd=quintic.sddd * f)
    elif "sd0" in change:
        sd[0] += change["sd0"] * sd.max()
        traj = replace(quintic, sd=sd)
    else:
        sdd[0] += change["sdd0"] * np.abs(sdd).max()
        traj = replace(quintic, sdd=sdd)
    refused(traj, what)


def test_the_end_state_is_checked_after_a_consistent_stop_short(quintic):
    """Every node scaled by 0.99: the pieces join, the start is at rest, the motion stops at
    s = 0.99 at rest: only the end-state check can see it."""
    f = 0.99
    traj = replace(
        quintic, s=quintic.s * f, sd=quintic.sd * f, sdd=quintic.sdd * f, sddd=quintic.sddd * f
    )
    err = refused(traj, "s at the end")
    assert "join" not in err.message


def test_a_negative_sd_is_refused(dyn):
    """The exact-join family with sd < 0 at one node: s runs backwards there."""
    traj = x_family(dyn, SPIKE)
    sd = traj.sd.copy()
    k = 5
    sd[k] = -sd[k]  # x = sd^2 unchanged: the step times from sd_k + sd_k+1 change
    h = np.diff(traj.s)
    t = np.r_[0.0, np.cumsum(2 * h / np.abs(sd[:-1] + sd[1:]).clip(1e-3))]
    bad = replace(traj, sd=sd, t=t)
    refused(bad, "sd < 0")


def test_a_dip_of_sd_inside_an_interval_is_refused(dyn):
    """sd >= 0 at every node but negative inside one interval (a convex sd(tau) dipping
    below 0): only the interior minimum of sd can see it."""
    h, a, j = 0.2, -2.0, 40.0  # sd(tau) = sd0 + a tau + j tau^2 / 2, minimum at tau = 0.05
    sd0 = 0.04  # minimum sd0 - a^2 / (2 j) = 0.04 - 0.05 = -0.01 < 0; sd(h) = 0.44 > 0
    s1 = sd0 * h + a * h**2 / 2 + j * h**3 / 6
    sd1 = sd0 + a * h + j * h**2 / 2
    traj = Trajectory(
        dyn,
        Limits.symmetric([1e9] * 3),
        [0.0, 1.0, 1.0 + h, 2.0],
        [0.0, 0.3, 0.3 + s1, 1.0],
        [0.0, sd0, sd1, 0.0],
        [0.0, a, 0.0],
        [0.0, j, 0.0],
        "dip",
        sdd_jumps="nodes",
    )
    assert traj.node_ends()[1][1] == pytest.approx(sd1) and sd1 > 0 and sd0 > 0
    defects = traj.motion_defects()
    assert any("sd < 0" in d for d in defects)


def test_a_time_grid_changed_after_construction_is_refused(quintic):
    """The constructor refuses a grid that does not increase; the certificate checks it too
    (a trajectory edited in place)."""
    traj = replace(quintic)
    traj.t = traj.t.copy()
    traj.t[5] = traj.t[4]
    refused(traj, "time grid")


@pytest.mark.parametrize("order", [("torque", "torque_rate"), ("torque_rate", "torque")])
def test_a_nan_ratio_is_never_within_the_limits(order):
    # Python's max() over [0.5, nan] or [nan, 0.5] returns whichever comes first: the check
    # must not depend on the order of the kinds (a NaN torque rate after a sound torque).
    ratios = dict(zip(order, (0.5, float("nan")), strict=True))
    c = Check(ratios, {k: 0.0 for k in ratios}, samples=9, tolerance=1e-3)
    assert c.worst == np.inf and not c.within_limits and not c.ok
