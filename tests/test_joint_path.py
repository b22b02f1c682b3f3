"""Joint-space paths (issue 8): natural splines through joint waypoints, and numerical IK.

The spline is checked against the waypoints at independently computed chord-length knots,
against SciPy's B-spline interpolant with the same end conditions, against finite differences,
for C^3 (C^4) continuity and for exact reproduction of low-degree polynomials. The numerical
IK is checked against the elbow's closed-form IK (docs/method.md#elbow-manipulator) on the parabolic
path (2.1), against forward kinematics between the nodes, and on redundant arms against the
resolved-rate law q' = J^+ r' it claims to follow.
"""

from __future__ import annotations

import math
import re
from pathlib import Path as FsPath

import casadi as ca
import numpy as np
import pytest

from spctom_casadi import Path, PathDynamics, PathError, Robot
from spctom_casadi.model.joint_path import hermite_path, numerical_ik_path, waypoint_path

EPS = np.finfo(float).eps
FIELDS = ("q", "dq", "ddq", "dddq")
WAYPOINTS = np.random.default_rng(8).uniform(-1.0, 1.0, (7, 3))  # 7 waypoints of a 3-joint arm


def _derivatives(joint_path, order: int) -> ca.Function:
    """s -> (q, q', ..., q^(order)) by CasADi AD of the joint path, built here in the test."""
    s = ca.SX.sym("s")
    out = [joint_path.q(s)]
    for _ in range(order):
        out.append(ca.jacobian(out[-1], s))
    return ca.Function("derivs", [s], out)


def _on(fun: ca.Function, x) -> list[np.ndarray]:
    """Every output of the one-input ``fun`` at each point (row) of x, as arrays (N, n)."""
    x = np.atleast_1d(np.asarray(x, float))
    out = fun.map(x.shape[0])(x.T)
    return [np.asarray(v).T for v in (out if isinstance(out, tuple | list) else [out])]


# ----------------------------------------------------------------------------------------------
# Waypoint splines


@pytest.fixture(scope="module")
def quintic():
    return waypoint_path("quintic", WAYPOINTS)


def test_passes_through_waypoints_at_chord_length_knots(elbow, quintic):
    """q(s_i) = waypoint i at the chord-length knots computed here independently."""
    chord = np.linalg.norm(np.diff(WAYPOINTS, axis=0), axis=1)
    knots = np.concatenate([[0.0], np.cumsum(chord) / chord.sum()])
    # The knots are a cumulative sum divided by the total: a few ulps apart at most.
    assert np.allclose(quintic.knots, knots, rtol=0, atol=4 * EPS)
    q = PathDynamics(elbow, quintic).evaluate(knots).q
    # At s_i the interval polynomial is at t = 0 (its constant term) except at s = 1, where its
    # 6 terms are summed: a few ulps of max |q| (< 1). Uniform knots would miss by ~0.1.
    assert np.max(np.abs(q - WAYPOINTS)) <= 8 * EPS, np.max(np.abs(q - WAYPOINTS))


@pytest.mark.parametrize("degree", [5, 7])
def test_matches_scipy_natural_spline(degree):
    """The same interpolation problem solved by SciPy's B-splines (an independent code)."""
    interpolate = pytest.importorskip("scipy.interpolate")
    path = waypoint_path("w", WAYPOINTS, degree=degree)
    k = (degree + 1) // 2
    ends = [(r, np.zeros(3)) for r in range(k, 2 * k - 1)]  # q^(k) .. q^(2k-2) = 0 at both ends
    ref = interpolate.make_interp_spline(path.knots, WAYPOINTS, k=degree, bc_type=(ends, ends))
    grid = np.linspace(0.0, 1.0, 997)
    ours = _on(_derivatives(path, 3), grid)
    for r in range(4):
        exact = ref(grid, r)
        # Two linear solves of the same well-posed problem differ by roundoff amplified by
        # their conditioning (our equilibrated system: cond ~1e2 quintic, ~3e4 septic, on
        # these knots): 1e-11 relative covers 3e4 eps with a margin.
        tol = 1e-11 * np.max(np.abs(exact))
        assert np.max(np.abs(ours[r] - exact)) <= tol, (degree, r)


def test_derivatives_match_finite_differences(elbow, quintic):
    """q', q'', q''' from PathDynamics.evaluate against central differences of q, q', q''."""
    pd = PathDynamics(elbow, quintic)
    H = 1e-5
    grid = np.linspace(0.002, 0.998, 499)
    grid = grid[np.min(np.abs(grid[:, None] - quintic.knots[None, :]), axis=1) > 2 * H]
    mid, plus, minus = pd.evaluate(grid), pd.evaluate(grid + H), pd.evaluate(grid - H)
    # max |F'''| for F = q, q', q'': q''' .. q^(5) by AD of the spline (piecewise polynomial).
    higher = _on(_derivatives(quintic, 5), np.linspace(0, 1, 4001))
    for i, (F, D) in enumerate(zip(FIELDS[:-1], FIELDS[1:], strict=True)):
        fd = (getattr(plus, F) - getattr(minus, F)) / (2 * H)
        # Central FD error: truncation H^2/6 max|F'''|, roundoff ~4 eps max|F| / H; x2 margin.
        f_scale = np.max(np.abs(getattr(mid, F)))
        tol = 2 * (H**2 / 6 * np.max(np.abs(higher[i + 3])) + 4 * EPS * f_scale / H)
        err = np.max(np.abs(fd - getattr(mid, D)))
        assert err <= tol, (D, err, tol)


def test_q3_and_q4_continuous_across_knots(elbow, quintic):
    """The quintic is C^4: q''' (PathDynamics) and q'''' (AD here) do not jump at the knots,
    while q^(5) does (so the check would see a jump, and the spline is truly piecewise)."""
    delta = 1e-9
    inner = quintic.knots[1:-1]
    pd = PathDynamics(elbow, quintic)
    d3 = pd.evaluate(inner + delta).dddq - pd.evaluate(inner - delta).dddq
    at = _on(_derivatives(quintic, 5), np.concatenate([inner - delta, inner, inner + delta]))
    m = len(inner)
    d4, d5 = (h[2 * m :] - h[:m] for h in at[4:6])
    q4_knot = at[4][m : 2 * m]
    higher = _on(_derivatives(quintic, 5), np.linspace(0, 1, 4001))
    q3max, q4max, q5max = (np.max(np.abs(h)) for h in higher[3:6])
    # Across a knot a C^4 spline has q'''(+delta) - q'''(-delta) = 2 delta q''''(knot) +
    # delta^2 (jump of q^(5)) / 2, and q''''(+delta) - q''''(-delta) <= 2 delta max|q^(5)|.
    # Roundoff of q''' or q'''' itself: a few hundred ulps of its largest value (the Horner
    # sums have terms up to ~100 times the result).
    assert np.max(np.abs(d3 - 2 * delta * q4_knot)) <= delta**2 * q5max + 1e-12 * q3max
    assert np.max(np.abs(d4)) <= 2 * delta * q5max + 1e-12 * q4max
    assert np.max(np.abs(d5)) > 1e-3 * q5max  # the fifth derivative jumps: C^4, not C^5


@pytest.mark.parametrize("degree", [5, 7])
def test_natural_spline_reproduces_low_degree_polynomials(degree):
    """A polynomial of degree < k (k = (degree + 1) / 2) meets every spline condition, and the
    natural spline is unique: it must come back exactly, derivatives included. Also the
    natural end conditions q^(k) = 0 at s = 0, 1 on general waypoints."""
    k = (degree + 1) // 2
    knots = np.array([0.0, 0.07, 0.3, 0.36, 0.71, 0.9, 1.0])  # uneven on purpose
    coef = np.random.default_rng(1).uniform(-2, 2, (k, 3))  # degree k - 1, 3 joints
    poly = [np.polynomial.Polynomial(coef[:, j]) for j in range(3)]
    path = waypoint_path(
        "poly", np.stack([p(knots) for p in poly], 1), s_knots=knots, degree=degree
    )
    grid = np.random.default_rng(2).uniform(0, 1, 300)
    ours = _on(_derivatives(path, 3), grid)
    h_min, scale = np.min(np.diff(knots)), np.sum(np.abs(coef))
    for r in range(4):
        exact = np.stack([p.deriv(r)(grid) if r else p(grid) for p in poly], 1)
        # Exact in exact arithmetic. Roundoff: the solved knot data carry ~1e-15 relative
        # (a well-conditioned small system), moved by the Hermite basis whose r-th derivative
        # reaches ~50 / h^r (H0_MAX below): 1e-13 scale / h_min^r (measured 1e-10 at r = 3).
        tol = 1e-13 * scale / h_min**r
        assert np.max(np.abs(ours[r] - exact)) <= tol, (r, np.max(np.abs(ours[r] - exact)), tol)
    general = waypoint_path("w", WAYPOINTS, degree=degree)
    qk = _on(_derivatives(general, k), np.linspace(0, 1, 1001))[k]
    ends = _on(_derivatives(general, k), [0.0, 1.0])[k]
    h_min = np.min(np.diff(general.knots))
    # q^(k)(end) = 0 up to the same roundoff, now relative to the waypoints (|q| < 1).
    assert np.max(np.abs(ends)) <= 1e-13 / h_min**k, (np.max(np.abs(ends)), np.max(np.abs(qk)))


def test_two_waypoints_give_the_straight_line():
    q0, q1 = np.array([0.1, -0.4, 2.0]), np.array([0.5, 0.3, -1.0])
    path = waypoint_path("line", [q0, q1])
    grid = np.linspace(0, 1, 11)
    q, dq, ddq, dddq = _on(_derivatives(path, 3), grid)
    # A few ulps of |q| <= 2 (q) and of |q1 - q0| <= 3 (q'); q'' and q''' are sums of
    # roundoff-sized terms (h = 1).
    assert np.allclose(q, q0 + grid[:, None] * (q1 - q0), rtol=0, atol=8 * EPS)
    assert np.allclose(dq, q1 - q0, rtol=0, atol=1e-14)
    assert np.max(np.abs(ddq)) <= 1e-13 and np.max(np.abs(dddq)) <= 1e-12


@pytest.mark.parametrize(
    "make",
    [
        lambda: waypoint_path("quintic", WAYPOINTS),
        lambda: waypoint_path("septic", WAYPOINTS, degree=7),
        # cubic Hermite (k = 2): q''' is one constant per interval, q'''' would be zero
        lambda: hermite_path(
            "cubic", [0.0, 0.2, 0.25, 1.0], np.random.default_rng(9).normal(size=(4, 2, 3))
        ),
    ],
    ids=["quintic", "septic", "cubic"],
)
def test_numpy_derivatives_equal_casadi_ad(make):
    """PiecewisePath.derivatives_on (PathDynamics' numpy path stage) against CasADi AD of
    the spline's own expression q(s), on a grid through every knot exactly (where the
    interval changes) and beyond both ends (the end polynomials extended, as q(s) does)."""
    path = make()
    grid = np.concatenate([np.linspace(-0.05, 1.05, 1201), path.knots])
    ours, ref = path.derivatives_on(grid), _on(_derivatives(path, 3), grid)
    for r in range(4):
        scale = np.max(np.abs(ref[r]))
        # The same polynomial by two operation orders (Horner on the r-th derivative here,
        # AD through Horner there): a few eps per term of up to 2k = 8 terms (measured 6e-16
        # relative); a wrong interval or a missing factor 1/h is O(1).
        assert ours[r].shape == ref[r].shape and scale > 0.1, r
        assert np.max(np.abs(ours[r] - ref[r])) <= 1e-12 * scale, r
    # q itself: the same operations as q(s) (the t and the Horner steps), so the same bits
    assert np.array_equal(ours[0], ref[0])


@pytest.mark.parametrize(
    ("waypoints", "kwargs", "match"),
    [
        ([[0.0, 1.0, 2.0]], {}, "at least 2 waypoints"),
        ([0.0, 1.0, 2.0], {}, r"\(m, n\) array"),
        (np.zeros((3, 2, 2)), {}, r"\(m, n\) array"),
        ([[0.0, 0.0], [1.0, np.nan]], {}, "waypoint 1 is not finite"),
        ([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [2.0, 0.0]], {}, "waypoints 1 and 2 coincide"),
        ([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]], {"s_knots": [0, 1]}, "needs 3 finite"),
        ([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]], {"s_knots": [0, 0.6, 0.5]}, "increase strictly"),
        ([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]], {"s_knots": [0.1, 0.5, 1]}, "from 0 to 1"),
        ([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]], {"degree": 3}, "degree must be 5 or 7"),
        ([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]], {"degree": 6}, "degree must be 5 or 7"),
    ],
)
def test_bad_waypoints_raise(waypoints, kwargs, match):
    with pytest.raises(ValueError, match=match):
        waypoint_path("bad", waypoints, **kwargs)


def test_wrong_joint_count_is_refused_by_path_dynamics(elbow):
    with pytest.raises(ValueError, match="has 2 joints"):
        PathDynamics(elbow, waypoint_path("two", [[0.0, 0.0], [1.0, 1.0]]))


# ----------------------------------------------------------------------------------------------
# Numerical IK
#
# Error model of the septic Hermite interpolant between nodes h apart. Truncation (Rolle): the
# error e = q - p has 8 zeros in each interval (4 at each end), so e^(r) has 8 - r and
# |e^(r)| <= max|q^(8)| h^(8-r) / (8-r)!  (r = 0: the sharper h^8 / (8! 4^4)). max|q^(8)| is
# estimated as twice the largest fifth difference of the nodes' q''' / h^5. Roundoff: the node
# values are known to delta = 4 eps max|r| / sigma_min(J) + eps max|q| (the IK's conditioning),
# and a value error delta moves p^(r) by up to delta max|H0^(r)| / h^r, with H0 the septic
# Hermite basis function of the end value; both ends count.
H0 = np.polynomial.Polynomial([1, 0, 0, 0, -35, 84, -70, 20])
H0_MAX = [1.0] + [float(np.max(np.abs(H0.deriv(r)(np.linspace(0, 1, 10001))))) for r in (1, 2, 3)]


def _jacobian(robot: Robot) -> ca.Function:
    q = ca.SX.sym("q", robot.n)
    return ca.Function("J", [q], [ca.jacobian(robot.fk_fun(q), q)])


def _error_model(robot: Robot, path: Path, jp) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(truncation bound, roundoff bound) for r = 0..3, and the singular values of J at nodes."""
    h, data = jp.knots[1] - jp.knots[0], jp.derivatives
    q8 = 2 * np.max(np.abs(np.diff(data[:, 3], 5, axis=0))) / h**5
    trunc = np.array(
        [q8 * h**8 / (math.factorial(8) * 256)]
        + [q8 * h ** (8 - r) / math.factorial(8 - r) for r in (1, 2, 3)]
    )
    J = _jacobian(robot)
    sv = np.array([np.linalg.svd(np.asarray(J(q)), compute_uv=False) for q in data[:, 0]])
    r_max = np.max(np.abs(_on(ca.Function("r", [s := ca.SX.sym("s")], [path.r(s)]), jp.knots)[0]))
    delta = 4 * EPS * r_max / sv[:, -1].min() + EPS * np.max(np.abs(data[:, 0]))
    roundoff = np.array([2 * delta * H0_MAX[r] / h**r for r in range(4)])
    return trunc, roundoff, sv


def _inside(knots: np.ndarray, per_interval: int = 8) -> np.ndarray:
    """``per_interval`` points strictly inside each interval (none on a node)."""
    frac = (np.arange(per_interval) + 0.5) / per_interval
    return (knots[:-1, None] + np.diff(knots)[:, None] * frac[None, :]).ravel()


@pytest.fixture(scope="module")
def ik_start(pd_parabolic):
    return pd_parabolic.at(0.0).q[0] + 0.05  # 0.05 rad off the closed form on every joint


@pytest.fixture(scope="module")
def ik_parabolic(elbow, paths, ik_start):
    jp = numerical_ik_path(elbow, paths["parabolic"], ik_start)
    return jp, PathDynamics(elbow, jp)


def _arm(n: int) -> Robot:
    """A base yaw then n - 1 parallel pitch joints (links 0.5, 0.4, ... m): redundant for
    position when n > 3. M is diagonal and positive; only the kinematics matter here."""
    links = [0.5, 0.4, 0.3, 0.2, 0.1][: n - 1]

    def fk(q):
        angle, rho, z = 0, 0, 0.2
        for i, length in enumerate(links):
            angle = angle + q[i + 1]
            rho, z = rho + length * ca.cos(angle), z + length * ca.sin(angle)
        return ca.vertcat(rho * ca.cos(q[0]), rho * ca.sin(q[0]), z)

    return Robot(
        f"arm{n}", n, lambda q: ca.diag(1 + 0.1 * ca.cos(q)), lambda q: ca.SX.zeros(n), fk=fk
    )


ARM_START = np.array([0.3, 0.4, -0.9, 0.8])
UR5_START = np.array([0.3, -1.2, 1.5, -1.0, -1.5, 0.2])  # elbow bent, wrist away from singular
UR5 = FsPath(__file__).parent / "data" / "ur5.urdf"


def _arm_line(robot: Robot, start, direction) -> Path:
    """A straight line starting 1 cm off the tool position at ``start``."""
    p0 = np.asarray(robot.fk_fun(start)).ravel() + [0.01, 0, 0]
    d = np.asarray(direction, float)
    return Path("line", lambda s: ca.vertcat(*(p0[i] + d[i] * s for i in range(3))))


def _ur5() -> Robot:
    urdf = pytest.importorskip("spctom_casadi.model.urdf")
    if not UR5.is_file():
        pytest.skip("tests/data/ur5.urdf is missing")
    return urdf.load_urdf(UR5)


@pytest.fixture(scope="module", params=["arm4", "ur5"], ids=["4-joint arm", "UR5"])
def arm_case(request):
    """A redundant robot (position IK: 4 or 6 joints for 3 coordinates) on a short line."""
    if request.param == "arm4":
        robot, start, direction = _arm(4), ARM_START, [-0.15, 0.1, -0.1]  # 0.21 m
    else:
        robot, start, direction = _ur5(), UR5_START, [0.1, -0.05, 0.05]  # 0.12 m
    path = _arm_line(robot, start, direction)
    jp = numerical_ik_path(robot, path, start)
    return robot, path, jp, PathDynamics(robot, jp)


def test_ik_matches_closed_form_at_nodes(ik_parabolic, pd_parabolic, elbow, paths):
    """At the nodes q, q', q'', q''' equal the closed form's (PathDynamics of the elbow)."""
    jp, pd = ik_parabolic
    closed, ours = pd_parabolic.evaluate(jp.knots), pd.evaluate(jp.knots)
    _, _, sv = _error_model(elbow, paths["parabolic"], jp)
    cond = np.max(sv[:, 0] / sv[:, -1])  # ~3.1 on this path
    for f in FIELDS:
        ref = getattr(closed, f)
        # Both sides are exact formulas (Newton polished to roundoff; implicit-function
        # derivatives by AD vs AD of atan2/sqrt): they differ by roundoff, a few ulps amplified
        # by cond(J); 100 eps cond of the largest value leaves a wide margin (measured ~1e-15).
        tol = 100 * EPS * cond * np.max(np.abs(ref))
        err = np.max(np.abs(getattr(ours, f) - ref))
        print(
            f"\nnodes {f:>4}: max |err| {err:.2e} (rel {err / np.max(np.abs(ref)):.1e}), "
            f"tol {tol:.1e}"
        )
        assert err <= tol, f


def test_ik_converges_at_order_8_between_nodes(elbow, paths, ik_start, pd_parabolic, ik_parabolic):
    """Between nodes the error in q^(r) is O(h^(8-r)): measured against the closed form on
    grids of 101 and 201 nodes, then predicted for the default 401."""
    errors = {}
    for grid in (101, 201, 401):
        jp = (
            ik_parabolic[0]
            if grid == 401
            else numerical_ik_path(elbow, paths["parabolic"], ik_start, grid=grid)
        )
        pd = ik_parabolic[1] if grid == 401 else PathDynamics(elbow, jp)
        s = _inside(jp.knots)
        closed, ours = pd_parabolic.evaluate(s), pd.evaluate(s)
        errors[grid] = np.array(
            [np.max(np.abs(getattr(ours, f) - getattr(closed, f))) for f in FIELDS]
        )
    order = np.log2(errors[101] / errors[201])
    scale = np.array([np.max(np.abs(getattr(pd_parabolic.evaluate(s), f))) for f in FIELDS])
    print(
        f"\nmax |err| between nodes (q, q', q'', q'''): 101 nodes {errors[101]}, 201 "
        f"{errors[201]}, 401 {errors[401]} (relative {errors[401] / scale}); "
        f"order 101 -> 201: {order}"
    )
    # Halving h divides the error by 2^(8-r) asymptotically; measured 7.8, 6.8, 5.8, 4.8 (the
    # path (2.1) is stiff: max|q'''| ~ 1.6e4), so 0.5 below the theory is the floor.
    assert np.all(order >= np.array([8, 7, 6, 5]) - 0.5), order
    _, roundoff, _ = _error_model(elbow, paths["parabolic"], ik_parabolic[0])
    predicted = errors[201] / 2.0 ** np.array([8, 7, 6, 5])
    # At 401 nodes: the predicted truncation with a factor 2 for the pre-asymptotic order,
    # plus the roundoff bound (it dominates the median error; truncation the largest).
    assert np.all(errors[401] <= 2 * predicted + roundoff), (errors[401], predicted, roundoff)


def test_fk_of_the_interpolant_between_nodes(elbow, paths, ik_parabolic, arm_case):
    """fk(q(s)) = r(s) at random s: |fk(q) - r| <= sigma_max(J) |q error| + fk roundoff."""
    for robot, path, jp, pd in [(elbow, paths["parabolic"], *ik_parabolic), arm_case]:
        s = np.random.default_rng(3).uniform(0, 1, 2000)
        q = pd.evaluate(s).q
        x = _on(robot.fk_fun, q)[0]
        r = _on(ca.Function("r", [t := ca.SX.sym("t")], [path.r(t)]), s)[0]
        trunc, roundoff, sv = _error_model(robot, path, jp)
        tol = np.max(sv[:, 0]) * (trunc[0] + roundoff[0]) + 4 * EPS * np.max(np.abs(r))
        print(f"\n{robot.name}: max |fk(q(s)) - r(s)| {np.max(np.abs(x - r)):.2e}, tol {tol:.1e}")
        assert np.max(np.abs(x - r)) <= tol, (robot.name, np.max(np.abs(x - r)), tol)


def _flow(robot: Robot, path: Path):
    """The resolved-rate law written here with NumPy: s, q -> J(q)^+ r'(s)."""
    J = _jacobian(robot)
    t = ca.SX.sym("t")
    rate = ca.Function("dr", [t], [ca.jacobian(path.r(t), t)])
    return lambda s, q: np.linalg.pinv(np.asarray(J(q))) @ np.asarray(rate(s)).ravel()


def test_redundant_arm_follows_the_resolved_rate_law(arm_case):
    """Between nodes q' (PathDynamics) = J^+ r' at the interpolated q: the minimum-norm rate."""
    robot, path, jp, pd = arm_case
    s = np.random.default_rng(4).uniform(0, 1, 300)
    co = pd.evaluate(s)
    flow = _flow(robot, path)
    err = max(np.max(np.abs(co.dq[i] - flow(s[i], co.q[i]))) for i in range(s.size))
    trunc, roundoff, sv = _error_model(robot, path, jp)
    # Interpolation error of q' (truncation + roundoff bounds, r = 1) plus the pseudo-inverse's
    # own roundoff, a few eps cond(J) |q'|.
    tol = trunc[1] + roundoff[1] + 8 * EPS * np.max(sv[:, 0] / sv[:, -1]) * np.max(np.abs(co.dq))
    print(
        f"\n{robot.name}: max |q' - J^+ r'| {err:.2e} (max |q'| {np.max(np.abs(co.dq)):.2f}), "
        f"tol {tol:.1e}"
    )
    assert err <= tol, (err, tol)


def test_redundant_higher_derivatives_are_those_of_the_flow(arm_case):
    """q'' and q''' at the nodes are the s-derivatives of J^+ r' along q(s) (central
    differences here), and not the minimum-norm solutions of the differentiated constraint:
    q'' has a null-space component (I - J^+ J) q'' far above roundoff."""
    robot, path, jp, _ = arm_case
    flow = _flow(robot, path)
    derivs = _derivatives(jp, 5)
    J = _jacobian(robot)
    for i in (60, 200, 340):
        s = jp.knots[i]
        F = {d: flow(s + d, np.asarray(jp.joints(s + d)).ravel()) for d in (-1e-3, 0, 1e-3)}
        Fh = {d: flow(s + d, np.asarray(jp.joints(s + d)).ravel()) for d in (-1e-4, 1e-4)}
        d2 = (Fh[1e-4] - Fh[-1e-4]) / 2e-4
        d3 = (F[1e-3] - 2 * F[0] + F[-1e-3]) / 1e-6
        high = [np.max(np.abs(np.asarray(v))) for v in derivs(s)[3:]]  # |q'''|, |q''''|, |q^(5)|
        # Central differences: H^2/6 |q''''| + 4 eps |q'| / H for q''; H^2/12 |q^(5)| +
        # 8 eps |q'| / H^2 for q'''; x4 since |q''''|, |q^(5)| are sampled at s only.
        tol2 = 4 * (1e-8 / 6 * high[1] + 4 * EPS / 1e-4)
        tol3 = 4 * (1e-6 / 12 * high[2] + 8 * EPS / 1e-6)
        assert np.max(np.abs(d2 - jp.derivatives[i, 2])) <= tol2, (i, d2, jp.derivatives[i, 2])
        assert np.max(np.abs(d3 - jp.derivatives[i, 3])) <= tol3, (i, d3, jp.derivatives[i, 3])
        Jm = np.asarray(J(jp.derivatives[i, 0]))
        null = jp.derivatives[i, 2] - np.linalg.pinv(Jm) @ Jm @ jp.derivatives[i, 2]
        assert np.linalg.norm(null) > 1e3 * tol2, (i, null)


def test_out_of_reach_raises_naming_s(elbow):
    """A line leaving the elbow's reach (1.5 m from the shoulder at z = 0.1) fails at the
    first node past the boundary, s* = (sqrt(1.5^2 - 0.2^2) - 0.5) / 1.5 = 0.6577..."""
    far = Path("far", lambda s: ca.vertcat(0.5 + 1.5 * s, 0.2, 0.1))
    with pytest.raises(PathError, match="out of reach") as err:
        numerical_ik_path(elbow, far, [0.4, 0.5, -1.0])
    s_star = (np.sqrt(1.5**2 - 0.2**2) - 0.5) / 1.5
    assert _failing_s(err.value) == pytest.approx(np.ceil(s_star * 400) / 400, abs=1e-6)


def test_redundant_arm_out_of_reach_raises_naming_s():
    robot = _arm(4)  # reach 1.2 m from the shoulder at z = 0.2
    path = _arm_line(robot, ARM_START, [0.1, 0.15, -0.1])
    p0 = np.asarray(path.r(0.0)).ravel() - [0, 0, 0.2]
    d = np.array([0.1, 0.15, -0.1])
    # |p0 + s d| = 1.2: the root of a quadratic in s, computed here.
    a, b, c = d @ d, 2 * p0 @ d, p0 @ p0 - 1.2**2
    s_star = (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a)
    with pytest.raises(PathError, match="out of reach") as err:
        numerical_ik_path(robot, path, ARM_START)
    assert s_star < _failing_s(err.value) <= s_star + 1 / 400 + 1e-9


def _failing_s(err: PathError) -> float:
    """The s named in a PathError's message."""
    return float(re.search(r"s = ([0-9.]+)", str(err)).group(1))


def test_singular_pose_raises_naming_s(elbow):
    """A line through the base axis at s = 0.5 (a node): there the yaw column of J vanishes."""
    axis = Path("axis", lambda s: ca.vertcat(0.6 * (s - 0.5), 0.0, 0.5))
    with pytest.raises(PathError, match=r"s = 0\.500000: the Jacobian is singular"):
        numerical_ik_path(elbow, axis, [np.pi, 0.5, -1.0])


def test_bad_ik_inputs_raise(elbow, paths):
    no_fk = Robot("nofk", 3, lambda q: ca.SX.eye(3), lambda q: ca.SX.zeros(3))
    with pytest.raises(ValueError, match="no forward kinematics"):
        numerical_ik_path(no_fk, paths["parabolic"], np.zeros(3))
    planar = Robot(
        "planar",
        2,
        lambda q: ca.SX.eye(2),
        lambda q: ca.SX.zeros(2),
        fk=lambda q: ca.vertcat(ca.cos(q[0]), ca.sin(q[1]), 0),
    )
    with pytest.raises(ValueError, match="needs n >= 3"):
        numerical_ik_path(planar, paths["parabolic"], np.zeros(2))
    with pytest.raises(ValueError, match="q_start must be 3 finite"):
        numerical_ik_path(elbow, paths["parabolic"], [0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="at least 2 nodes"):
        numerical_ik_path(elbow, paths["parabolic"], np.zeros(3), grid=1)
