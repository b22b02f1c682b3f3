"""PathDynamics: every coefficient against a finite difference of what it differentiates, the
torque and jerk equations (2.31-2.41) against an independent route through time, a robot
written in Python, and the two-stage numeric evaluation (path stage, robot stage) against the
one symbolic Function of s."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from spctom_casadi import Friction, Path, PathDynamics, Robot
from spctom_casadi.model.joint_path import PiecewisePath, hermite_path, waypoint_path
from spctom_casadi.problem.dynamics import FIELDS, RATE_FIELDS, _clearly_definite

EPS = np.finfo(float).eps
H = 1e-5  # FD step: truncation ~1e-11 |f'''|, roundoff ~1e-11 |f|: both well below the signal
GRID = np.concatenate(
    [
        np.linspace(0.001, 0.999, 999),
        (np.pi - 0.4) / 5.5 + np.array([-1e-3, -1e-6, -1e-9, 0, 1e-9, 1e-6, 1e-3]),
    ]
)

# (quantity F, its derivative D as the package gives it): dF/ds must equal D (section 2).
PAIRS = (("q", "dq"), ("dq", "ddq"), ("ddq", "dddq"), ("A", "b - 2B"), ("B", "c"), ("Cg", "d"))


def _field(co, name: str) -> np.ndarray:
    return co.b - 2 * co.B if name == "b - 2B" else getattr(co, name)


def _third_derivative_bound(pd: PathDynamics, name: str) -> np.ndarray:
    """max |F'''| per joint, by third differences on a 1e-3 grid (only to size tolerances)."""
    grid = np.linspace(0.0, 1.0, 1001)
    f = _field(pd.evaluate(grid), name)
    return np.max(np.abs(np.diff(f, 3, axis=0)), axis=0) / (grid[1] - grid[0]) ** 3


def test_coefficients_against_finite_differences(case):
    """dq, ddq, dddq, b - 2B (= dA/ds), c (= dB/ds), d (= dG/ds) by central differences."""
    _, path_name, pd = case
    _assert_derivatives_match_differences(path_name, pd)


def test_arm_coefficients_against_finite_differences(arm_dynamics):
    """The same on the URDF arms, whose A, B, G come from the recursive Newton-Euler and
    their s-derivatives from one forward sweep along s (spctom_casadi.model.rnea)."""
    _assert_derivatives_match_differences(*arm_dynamics)


def _assert_derivatives_match_differences(path_name: str, pd: PathDynamics) -> None:
    mid, plus, minus = pd.evaluate(GRID), pd.evaluate(GRID + H), pd.evaluate(GRID - H)
    lines = []
    for F, D in PAIRS:
        fd = (_field(plus, F) - _field(minus, F)) / (2 * H)
        err = np.max(np.abs(fd - _field(mid, D)), axis=0)
        # Central FD error: truncation H^2/6 |F'''| plus roundoff ~4 eps |F| / H (each of the
        # two evaluations carries a few eps |F|); x2 since F''' is only estimated by sampling.
        # |F| is the field's largest over all joints: a joint's entry is a sum of terms of
        # that size that may cancel (a URDF base yaw's G_1 = 0 is ~1e-15 of roundoff left by
        # the recursion's moments of ~50 N m), and its roundoff is that of the terms.
        f_scale = np.max(np.abs(_field(mid, F)))
        tol = 2 * (H**2 / 6 * _third_derivative_bound(pd, F) + 4 * EPS * f_scale / H) + 1e-14
        j = int(np.argmax(err / tol))  # the joint closest to its tolerance
        rel = err[j] / np.max(np.abs(_field(mid, D)[:, j]))
        lines.append(
            f"  {D:>6} vs FD of {F:<3}: joint {j + 1} |err| {err[j]:.2e} "
            f"(rel {rel:.1e}), tol {tol[j]:.1e}, err/tol {err[j] / tol[j]:.2f}; "
            f"all joints max |err| {err.max():.2e}"
        )
        assert np.all(err <= tol), (F, D, err, tol)
    print(f"\n{path_name}, h = {H:g}:\n" + "\n".join(lines))


T_END = 2.0


def _quintic_route(pd: PathDynamics) -> ca.Function:
    """t -> (s, sd, sdd, sddd, T, dT/dt) along a rest-to-rest quintic s(t) over T_END, with
    q(t) = q(s(t)) differentiated in t by AD and T from the robot's inverse dynamics (B-1)."""
    t = ca.SX.sym("t")
    tau = t / T_END
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    q = pd.function(s=s)["q"]
    qd = ca.jacobian(q, t)
    qdd = ca.jacobian(qd, t)
    torque = pd.robot.inverse_dynamics(q, qd, qdd)
    sd = ca.jacobian(s, t)
    sdd = ca.jacobian(sd, t)
    return ca.Function(
        "route", [t], [s, sd, sdd, ca.jacobian(sdd, t), torque, ca.jacobian(torque, t)]
    )


def test_torque_and_jerk_equations_against_time_route(case):
    _, path_name, pd = case
    _assert_equations_match_time_route(path_name, pd)


def test_arm_equations_against_time_route(arm_dynamics):
    """The URDF arms: coefficients by the recursive Newton-Euler, the time route by the
    model's definition (M, Christoffel symbols by AD, G): two routes to the same torques."""
    _assert_equations_match_time_route(*arm_dynamics)


def _assert_equations_match_time_route(path_name: str, pd: PathDynamics) -> None:
    t = np.linspace(0.0, T_END, 401)
    s, sd, sdd, sddd, torque, rate = (np.asarray(v) for v in _quintic_route(pd).map(t.size)(t))
    co = pd.evaluate(s.ravel())
    T_eq = co.torque(sd.ravel(), sdd.ravel())  # A sdd + B sd^2 + Cg (2.37)
    Tdot_eq = co.torque_rate(sd.ravel(), sdd.ravel(), sddd.ravel())  # (2.31)
    # Both routes are exact (AD); they differ by roundoff in sums of terms ~|T| (measured
    # 2e-15 relative), so 1e-12 of the largest value bounds it and catches any wrong term.
    err_T = np.max(np.abs(T_eq - torque.T))
    err_J = np.max(np.abs(Tdot_eq - rate.T))
    print(
        f"\n{path_name}: |T| <= {np.abs(torque).max():.3g}, max diff {err_T:.2e}; "
        f"|dT/dt| <= {np.abs(rate).max():.3g}, max diff {err_J:.2e}"
    )
    assert err_T <= 1e-12 * np.abs(torque).max()
    assert err_J <= 1e-12 * np.abs(rate).max()
    assert np.abs(rate).max() > 1.0  # a real motion: the jerk check is not vacuous


# A planar 2-link arm in the x-z plane, point masses at the link ends (textbook closed form).
L1, L2, M1, M2, GRAV = 0.5, 0.4, 2.0, 1.5, 9.81


def _planar_mass(q):
    c2 = ca.cos(q[1])
    m12 = M2 * L2**2 + M2 * L1 * L2 * c2
    return ca.blockcat(
        [[(M1 + M2) * L1**2 + M2 * L2**2 + 2 * M2 * L1 * L2 * c2, m12], [m12, M2 * L2**2]]
    )


def _planar_gravity(q):
    c1, c12 = ca.cos(q[0]), ca.cos(q[0] + q[1])
    return GRAV * ca.vertcat((M1 + M2) * L1 * c1 + M2 * L2 * c12, M2 * L2 * c12)


def _planar_fk(q):
    return ca.vertcat(
        L1 * ca.cos(q[0]) + L2 * ca.cos(q[0] + q[1]),
        0,
        L1 * ca.sin(q[0]) + L2 * ca.sin(q[0] + q[1]),
    )


def _planar_ik(r, branch):
    x, z = r[0], r[2]
    c2 = (x**2 + z**2 - L1**2 - L2**2) / (2 * L1 * L2)
    q2 = ca.atan2((-1 if branch == "up" else 1) * ca.sqrt(1 - c2**2), c2)
    q1 = ca.atan2(z, x) - ca.atan2(L2 * ca.sin(q2), L1 + L2 * ca.cos(q2))
    return ca.vertcat(q1, q2)


def _textbook_coriolis(q, u):
    """C(u, u) of the 2-link arm: h = m2 l1 l2 sin q2, (-h (2 u1 u2 + u2^2), h u1^2)."""
    h = M2 * L1 * L2 * np.sin(q[1])
    return np.array([-h * (2 * u[0] * u[1] + u[1] ** 2), h * u[0] ** 2])


def test_robot_and_path_written_in_python():
    robot = Robot(
        "planar2",
        2,
        mass_matrix=_planar_mass,
        gravity=_planar_gravity,
        fk=_planar_fk,
        ik=_planar_ik,
    )
    path = Path("slant", lambda s: ca.vertcat(0.3 + 0.4 * s, 0, 0.2 - 0.3 * s))
    pd = PathDynamics(robot, path)
    grid = np.linspace(0, 1, 51)
    co = pd.evaluate(grid)
    assert co.q.shape == (51, 2) and np.all(co.q[:, 1] < 0)  # the "up" branch asked for
    fk = np.asarray(robot.fk_fun.map(51)(co.q.T)).T
    np.testing.assert_allclose(fk, np.asarray(path.r(grid.reshape(1, -1))).T, atol=1e-14)
    for i in range(grid.size):
        q, dq, ddq = co.q[i], co.dq[i], co.ddq[i]
        Mv = np.asarray(_planar_mass(ca.DM(q)))
        c12 = np.cos(q[0] + q[1])
        grad_G = GRAV * np.array(
            [
                [
                    -(M1 + M2) * L1 * np.sin(q[0]) - M2 * L2 * np.sin(q[0] + q[1]),
                    -M2 * L2 * np.sin(q[0] + q[1]),
                ],
                [-M2 * L2 * np.sin(q[0] + q[1])] * 2,
            ]
        )
        # closed forms against AD: roundoff only (|terms| <= 40)
        np.testing.assert_allclose(co.A[i], Mv @ dq, atol=1e-12)
        np.testing.assert_allclose(co.B[i], Mv @ ddq + _textbook_coriolis(q, dq), atol=1e-12)
        np.testing.assert_allclose(
            co.Cg[i],
            GRAV * np.array([(M1 + M2) * L1 * np.cos(q[0]) + M2 * L2 * c12, M2 * L2 * c12]),
            atol=1e-12,
        )
        np.testing.assert_allclose(co.d[i], grad_G @ dq, atol=1e-12)


def test_unknown_branch_is_rejected(elbow, paths):
    with pytest.raises(ValueError, match="unknown IK branch 'sideways'.*'up', 'down'"):
        PathDynamics(elbow, paths["parabolic"], branch="sideways")


def test_cartesian_path_on_a_robot_without_ik_is_a_clear_error():
    import casadi as ca

    from spctom_casadi import Path, PathDynamics, Robot

    arm = Robot("no-ik", 2, lambda q: ca.SX.eye(2), lambda q: ca.SX.zeros(2, 1))
    line = Path("line", lambda s: ca.vertcat(s, 0, 0))
    with pytest.raises(ValueError, match="no inverse kinematics"):
        PathDynamics(arm, line)


def _planar(fk: bool = True) -> Robot:
    return Robot(
        "planar2",
        2,
        mass_matrix=_planar_mass,
        gravity=_planar_gravity,
        fk=_planar_fk if fk else None,
        ik=_planar_ik,
        friction=Friction(np.array([0.3, 0.2]), np.array([0.05, 0.08])),
    )


PLANAR_WAYPOINTS = [[0.2, -0.9], [0.9, -0.4], [0.5, -1.5], [1.3, -1.0]]
SLANT = Path("slant", lambda s: ca.vertcat(0.3 + 0.4 * s, 0, 0.2 - 0.3 * s))
# The numeric routes of PathDynamics.evaluate: which path stage, where the tool point comes
# from (module docstring of spctom_casadi.problem.dynamics); planned friction on one of them.
STAGE_CASES = {
    "cartesian path, its own tool point": lambda: (_planar(), SLANT, False),
    "spline, tool point by fk, friction": lambda: (
        _planar(),
        waypoint_path("wp", PLANAR_WAYPOINTS),
        True,
    ),
    "spline with its own tool point": lambda: (
        _planar(),
        _with_tool_point(waypoint_path("wp", PLANAR_WAYPOINTS, degree=7)),
        False,
    ),
    "spline, no tool point": lambda: (
        _planar(fk=False),
        waypoint_path("wp", PLANAR_WAYPOINTS),
        False,
    ),
}


def _with_tool_point(spline: PiecewisePath) -> PiecewisePath:
    """The same spline with a target point r(s) of its own, as an IK path has."""

    def target(s):
        return ca.vertcat(0.3 + 0.4 * s, 0.1 * s**3, ca.sin(2 * s))

    return hermite_path("wp_tool", spline.knots, spline.derivatives, tool_point=target)


@pytest.mark.parametrize("kind", list(STAGE_CASES))
def test_two_stages_equal_the_one_symbolic_function(kind):
    """evaluate() (a path stage, then the robot stage by the chain rule) against the one
    symbolic Function of s, PathDynamics.function, mapped over the grid here: both exact, by
    different operation orders."""
    robot, path, friction = STAGE_CASES[kind]()
    pd = PathDynamics(robot, path, plan_friction=friction, compile=False)
    grid = np.linspace(0.0, 1.0, 1301)  # two chunks, the second padded
    co = pd.evaluate(grid)
    whole = pd.function.map(grid.size)(grid)
    for name, value in zip((*FIELDS, "dr", "ddr"), whole, strict=True):
        ref, got = np.asarray(value).T, getattr(co, name)
        assert got.shape == ref.shape and not got.flags.writeable, name
        # Round-off in sums of terms of the field's size (numpy's Horner on q^(r) against AD
        # through Horner; F_q q' + F_q' q'' + F_q'' q''' against AD along s): measured 7e-16
        # of the largest value here, 1.3e-15 on the URDF arms; 1e-12 of it catches any wrong
        # or missing term. A zero field (no tool point, no friction) must be exactly zero.
        scale = np.max(np.abs(ref))
        assert np.max(np.abs(got - ref)) <= 1e-12 * scale, (name, scale)
    assert pd.has_tool_point == (kind != "spline, no tool point")
    assert np.max(np.abs(co.dr)) > 0.1 or not pd.has_tool_point  # a tool motion compared
    assert np.max(np.abs(co.Fv)) > 0.01 or not friction
    # M(q(s)) of the robot stage against the model's own M at the same q
    mats = pd.mass_matrix(grid[::100])
    ref_m = np.stack([np.asarray(robot.M_fun(q)) for q in co.q[::100]])
    assert np.max(np.abs(mats - ref_m)) <= 1e-14 * np.max(np.abs(ref_m))


@pytest.mark.parametrize("kind", list(STAGE_CASES))
def test_torque_part_of_the_robot_stage_equals_the_symbolic_function(kind):
    """evaluate(s, rates=False), the robot stage's torque part (what the PCTOM and its
    certificate use), against the one symbolic Function of s: every field it gives equal to
    the same round-off as the whole stage (the test above), the rate terms absent, so that a
    torque rate from them is refused rather than made up."""
    robot, path, friction = STAGE_CASES[kind]()
    pd = PathDynamics(robot, path, plan_friction=friction, compile=False)
    grid = np.linspace(0.0, 1.0, 1301) * 0.999  # not the grid PathDynamics checked itself
    co = pd.evaluate(grid, rates=False)
    whole = pd.function.map(grid.size)(grid)
    for name, value in zip((*FIELDS, "dr", "ddr"), whole, strict=True):
        got = getattr(co, name)
        if name in RATE_FIELDS:
            assert got is None, name
            continue
        ref = np.asarray(value).T
        assert np.max(np.abs(got - ref)) <= 1e-12 * np.max(np.abs(ref)), name
    with pytest.raises(ValueError, match="without the rate terms"):
        co.torque_rate(np.ones(grid.size), np.zeros(grid.size), np.zeros(grid.size))
    full = pd.evaluate(grid)  # the rate terms asked for: evaluated, not the memo's torque part
    assert all(getattr(full, name) is not None for name in RATE_FIELDS)
    assert pd.evaluate(grid, rates=False) is full  # and the full grid serves the torque part


def test_cholesky_screen_of_the_mass_matrix_implies_the_eigenvalue_test():
    """The model check's Cholesky screen (M - 1e-9 ||M||_inf I) may pass only matrices whose
    smallest eigenvalue is above 1e-9 of the largest (the check's definition), and must pass
    the clearly definite ones (ratio 1e-7, 100x above the threshold times sqrt(n), the most
    ||M||_inf can exceed the largest eigenvalue by); in between it may send the matrix on to
    the eigenvalues. Random rotations of 7x7 spectra from 1e-12 to 1e-6."""
    rng = np.random.default_rng(3)
    for ratio in np.logspace(-12, -6, 25):
        Q, _ = np.linalg.qr(rng.normal(size=(7, 7)))
        eig = np.r_[ratio, rng.uniform(ratio, 1.0, 5), 1.0] * rng.uniform(0.1, 10.0)
        M = (Q * eig) @ Q.T
        M = 0.5 * (M + M.T)
        exact = np.linalg.eigvalsh(M)
        if _clearly_definite(M[None]):
            assert exact[0] > 1e-9 * np.abs(exact).max(), ratio
        if ratio >= 1e-7:
            assert _clearly_definite(M[None]), ratio
    assert not _clearly_definite(np.diag([1.0, -1e-3, 2.0])[None])
    assert not _clearly_definite(np.full((1, 2, 2), np.nan))
