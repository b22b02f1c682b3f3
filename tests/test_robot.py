"""The robot models: Christoffel symbols by AD against Appendix B, M, gravity.

The printed symbols of Appendix B (B-9..B-18 for the elbow, B-30..B-43 for the SCORBOT) are
written out below as numpy, exactly as printed; the misprints found are recorded with their
corrections (docs/method.md#misprints) and tested as such.
"""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest
from conftest import CASES, DENSE

from spctom_casadi.model.kinematics import DHRow, dh_forward

sin, cos = np.sin, np.cos
RNG = np.random.default_rng(20240611)
Q_RANDOM = RNG.uniform(-np.pi, np.pi, size=(40, 3))

# Every printed coefficient is exactly half a coefficient of M times the integer k from
# differentiating cos(k q2 + ...) (0.945 = 1.89 / 2; 0.896 = 2 * 0.896 / 2; 0.0165 = 0.033 / 2),
# so AD and the printed formulas agree up to floating-point roundoff only: |C| <= 10 and a
# few dozen operations give errors ~1e-14; 1e-12 leaves margin and still catches any digit.
ATOL_C = 1e-12


def _e_c112(q):
    return -1.89 * sin(2 * q[1] + q[2]) - 0.896 * sin(2 * q[1] + 2 * q[2]) - 2.4295 * sin(2 * q[1])


def _e_c113(q):
    return -0.945 * sin(2 * q[1] + q[2]) - 0.896 * sin(2 * q[1] + 2 * q[2]) - 0.945 * sin(q[2])


def _e_c211(q):
    q2, q3 = q[1], q[2]
    return 1.89 * sin(2 * q2 + q3) + 0.896 * sin(2 * q2 + 2 * q3) + 2.4295 * sin(2 * q2)


def _e_c311(q):
    q2, q3 = q[1], q[2]
    return 0.945 * sin(2 * q2 + q3) + 0.896 * sin(2 * q2 + 2 * q3) + 0.945 * sin(q3)


# (equation, label as printed, value as printed). B-11 is printed without its equation number.
ELBOW_PRINTED = [
    ("B-9", "112", _e_c112),
    ("B-10", "113", _e_c113),
    ("B-11", "121", _e_c112),
    ("B-12", "113", _e_c113),
    ("B-13", "211", _e_c211),
    ("B-14", "223", lambda q: -1.89 * sin(q[2])),
    ("B-15", "232", lambda q: -1.89 * sin(q[2])),
    ("B-16", "233", lambda q: -1.89 * sin(q[2])),
    ("B-17", "311", _e_c311),
    ("B-18", "322", lambda q: -1.89 * sin(q[2])),
]

# The misprints found: equation -> (kind, what is wrong, corrected label, corrected value).
# A "number" misprint leaves the symbol right; "label" and "sign" ones make it wrong.
ELBOW_MISPRINTS = {
    "B-11": ("number", "equation number missing (label and value right)", "121", _e_c112),
    "B-12": ("label", "label C113 printed twice; the second is C131", "131", _e_c113),
    "B-18": ("sign", "sign: C322 = +1.89 sin q3", "322", lambda q: 1.89 * sin(q[2])),
}


def _s_c112(q):
    q2, q3 = q[1], q[2]
    return (
        -0.1575 * sin(2 * q2 + q3)
        - 0.0478 * sin(2 * q2 + 2 * q3)
        - 0.0165 * sin(q2)
        - 0.02625 * sin(q2 + q3)
        - 0.27725 * sin(2 * q2)
    )


def _s_c113(q):
    q2, q3 = q[1], q[2]
    return (
        -0.07875 * sin(2 * q2 + q3)
        - 0.0478 * sin(2 * q2 + 2 * q3)
        - 0.07875 * sin(q3)
        - 0.02625 * sin(q2 + q3)
    )


def _s_c211(q):
    q2, q3 = q[1], q[2]
    return (
        0.1575 * sin(2 * q2 + q3)
        + 0.0478 * sin(2 * q2 + 2 * q3)
        + 0.0165 * sin(q2)
        + 0.02625 * sin(q2 + q3)
        + 0.27725 * sin(2 * q2)
    )


def _s_c311(q):
    q2, q3 = q[1], q[2]
    return (
        0.07875 * sin(2 * q2 + q3)
        + 0.0478 * sin(2 * q2 + 2 * q3)
        + 0.07875 * sin(q3)
        + 0.02625 * sin(q2 + q3)
    )


SCORBOT_PRINTED = [
    ("B-30", "112", _s_c112),
    ("B-31", "113", _s_c113),
    ("B-32", "121", _s_c112),
    ("B-33", "122", lambda q: -0.012 * cos(q[1]) - 0.019 * cos(q[1] + q[2])),
    ("B-34", "123", lambda q: -0.019 * cos(q[1] + q[2])),
    ("B-35", "131", _s_c113),
    ("B-36", "132", lambda q: -0.019 * cos(q[1] + q[2])),
    ("B-37", "133", lambda q: -0.019 * cos(q[1] + q[2])),
    ("B-38", "211", _s_c211),
    ("B-39", "223", lambda q: -0.1575 * sin(q[2])),
    ("B-40", "232", lambda q: -0.1575 * sin(q[2])),
    ("B-41", "233", lambda q: -0.1575 * sin(q[2])),
    ("B-42", "311", _s_c311),
    ("B-43", "322", lambda q: 0.1575 * sin(q[2])),
]
SCORBOT_MISPRINTS: dict = {}  # checked: all fourteen are right

TABLES = {
    "elbow": (ELBOW_PRINTED, ELBOW_MISPRINTS),
    "scorbot": (SCORBOT_PRINTED, SCORBOT_MISPRINTS),
}


def _ad_symbols(robot) -> np.ndarray:
    """C[m, i, j, k] = C_ijk at Q_RANDOM[m], from the robot's AD symbols (B-8)."""
    return np.array([[np.asarray(Ci) for Ci in robot.christoffel(q)] for q in Q_RANDOM])


def _index(label: str) -> tuple[int, int, int]:
    return tuple(int(ch) - 1 for ch in label)


def _corrected(name: str) -> dict:
    printed, misprints = TABLES[name]
    table = {}
    for eq, label, value in printed:
        if eq in misprints:
            _, _, label, value = misprints[eq]
        table[label] = value
    return table


@pytest.fixture(scope="module")
def ad_symbols(robots):
    return {name: _ad_symbols(robot) for name, robot in robots.items()}


@pytest.mark.parametrize("name", ["elbow", "scorbot"])
def test_printed_christoffel_symbols_that_are_right(name, ad_symbols):
    printed, misprints = TABLES[name]
    C = ad_symbols[name]
    checked = 0
    for eq, label, value in printed:
        if eq in misprints and misprints[eq][0] != "number":
            continue  # a wrong label or sign: tested in test_elbow_misprints
        i, j, k = _index(label)
        expected = np.array([value(q) for q in Q_RANDOM])
        np.testing.assert_allclose(C[:, i, j, k], expected, rtol=0, atol=ATOL_C, err_msg=eq)
        checked += 1
    assert checked == len(printed) - (2 if name == "elbow" else 0)


def test_elbow_misprints(ad_symbols):
    C = ad_symbols["elbow"]
    printed_labels = [label for _, label, _ in ELBOW_PRINTED]
    values = {label: np.array([f(q) for q in Q_RANDOM]) for _, label, f in ELBOW_PRINTED}
    # B-12: "113" is printed twice and "131" never, yet C131 is nonzero; its value is B-12's.
    assert printed_labels.count("113") == 2 and "131" not in printed_labels
    b12 = np.array([ELBOW_PRINTED[3][2](q) for q in Q_RANDOM])
    assert np.max(np.abs(C[:, 0, 2, 0])) > 0.5
    np.testing.assert_allclose(C[:, 0, 2, 0], b12, rtol=0, atol=ATOL_C)
    # B-18: the printed sign is wrong. By (B-8), C322 = dM32/dq2 - 1/2 dM22/dq3
    # = 0 + 1/2 * 3.78 sin q3 = +1.89 sin q3; the printed value misses it by 3.78 |sin q3|.
    np.testing.assert_allclose(C[:, 2, 1, 1], 1.89 * sin(Q_RANDOM[:, 2]), rtol=0, atol=ATOL_C)
    assert np.max(np.abs(C[:, 2, 1, 1] - values["322"])) > 1.0
    # B-11 (printed without its number): label and value are right.
    np.testing.assert_allclose(C[:, 0, 1, 0], values["121"], rtol=0, atol=ATOL_C)
    for eq, (_, _, label, value) in ELBOW_MISPRINTS.items():
        i, j, k = _index(label)
        expected = np.array([value(q) for q in Q_RANDOM])
        np.testing.assert_allclose(C[:, i, j, k], expected, rtol=0, atol=ATOL_C, err_msg=eq)


@pytest.mark.parametrize("name", ["elbow", "scorbot"])
def test_no_symbol_missing_from_appendix_b(name, ad_symbols):
    """Every AD symbol that is not printed (after the corrections) vanishes identically."""
    C = ad_symbols[name]
    table = _corrected(name)
    for i, j, k in itertools.product(range(3), repeat=3):
        label = f"{i + 1}{j + 1}{k + 1}"
        if label not in table:
            np.testing.assert_allclose(C[:, i, j, k], 0, rtol=0, atol=ATOL_C, err_msg=label)
        else:  # a printed symbol is not identically zero (else it would not be printed)
            assert np.max(np.abs(C[:, i, j, k])) > 1e-3, label
    # Without the B-12 correction, C131 would be a nonzero symbol missing from the print.
    printed_labels = {label for _, label, _ in TABLES[name][0]}
    missing = {
        f"{i + 1}{j + 1}{k + 1}"
        for i, j, k in itertools.product(range(3), repeat=3)
        if np.max(np.abs(C[:, i, j, k])) > ATOL_C
    } - printed_labels
    assert missing == ({"131"} if name == "elbow" else set())


@pytest.mark.parametrize("robot_name,path_name", CASES)
def test_mass_matrix_spd_along_path(robot_name, path_name, robots, dense_coefficients):
    robot, q = robots[robot_name], dense_coefficients[path_name].q
    M = np.asarray(robot.M_fun.map(q.shape[0])(q.T)).reshape(3, q.shape[0], 3).transpose(1, 0, 2)
    # M23 and M32 are the same expression text, evaluated identically: symmetric to roundoff.
    np.testing.assert_allclose(M, M.transpose(0, 2, 1), rtol=0, atol=1e-12)
    eig = np.linalg.eigvalsh(M)
    print(f"\n{robot_name}/{path_name}: eig(M) in [{eig.min():.4g}, {eig.max():.4g}]")
    # eigvalsh is backward stable: errors ~eps |M| ~ 1e-15, far below the margin asked here.
    assert eig.min() > 1e-6 * eig.max()
    assert q.shape[0] == DENSE.size


@pytest.mark.parametrize("name", ["elbow", "scorbot"])
def test_mass_matrix_spd_at_random_poses(name, robots):
    robot = robots[name]
    for q in Q_RANDOM:
        M = np.asarray(robot.M(q))
        assert np.linalg.eigvalsh(M).min() > 1e-3  # elbow: M11 >= 1.34, SCORBOT: M33 = 0.1656


@pytest.mark.parametrize("name", ["elbow", "scorbot"])
def test_mdot_minus_2c_is_skew_symmetric(name, robots):
    """Mdot - 2 C(qd) is skew with C(qd)_ij = sum_k C_ijk qd_k (the passivity property)."""
    robot = robots[name]
    q, qd = ca.SX.sym("q", 3), ca.SX.sym("qd", 3)
    M = robot.M(q)
    Mdot = ca.reshape(ca.jtimes(ca.vec(M), q, qd), 3, 3)  # dM/dt by AD, independent of C
    Cq = ca.vertcat(*[ca.mtimes(Ci, qd).T for Ci in robot.christoffel(q)])
    N = ca.Function("N", [q, qd], [Mdot - 2 * Cq])
    largest = 0.0
    for qv, qdv in zip(Q_RANDOM, RNG.normal(0, 3, size=Q_RANDOM.shape), strict=True):
        Nv = np.asarray(N(qv, qdv))
        largest = max(largest, np.max(np.abs(Nv)))
        np.testing.assert_allclose(Nv + Nv.T, 0, rtol=0, atol=1e-12)  # roundoff of |N| ~ 10
    assert largest > 0.1  # N itself is not zero, so the check above is not vacuous


@pytest.mark.parametrize("name", ["elbow", "scorbot"])
def test_coriolis_is_the_christoffel_contraction(name, robots):
    robot = robots[name]
    for q in Q_RANDOM[:10]:
        u, v = RNG.normal(size=3), RNG.normal(size=3)
        C = np.array([np.asarray(Ci) for Ci in robot.christoffel(q)])
        expected = np.einsum("ijk,j,k->i", C, u, v)
        np.testing.assert_allclose(
            np.asarray(robot.coriolis(q, u, v)).ravel(), expected, rtol=0, atol=1e-12
        )


ELBOW_DH = [DHRow(0, 0.1, 0.0, np.pi / 2), DHRow(0, 0.0, 0.75, 0), DHRow(0, 0.0, 0.75, 0)]


def test_elbow_gravity_is_the_gradient_of_the_potential(elbow):
    """G = 9.81 dV/dq with m2 = 6.6 at 0.55 m from the shoulder and m3 = 4.2 at 0.6 m from the
    elbow (docs/method.md#models: 66.5118 = 9.81 (6.6*0.55 + 4.2*0.75), 24.7212 = 9.81*4.2*0.6)."""
    q = ca.SX.sym("q", 3)
    # The robot's FK is this DH chain (shoulder at z = 0.1): the centres of mass lie on it.
    tool = ca.Function("tool", [q], [dh_forward(q, ELBOW_DH)])
    for qv in Q_RANDOM[:5]:
        np.testing.assert_allclose(
            np.asarray(elbow.position(qv)), np.asarray(tool(qv)), rtol=0, atol=1e-14
        )
    com2 = dh_forward(q[:2], [ELBOW_DH[0], DHRow(0, 0.0, 0.55, 0)])
    com3 = dh_forward(q, ELBOW_DH[:2] + [DHRow(0, 0.0, 0.6, 0)])
    V = 9.81 * (6.6 * com2[2] + 4.2 * com3[2])
    G_ref = ca.Function("G", [q], [ca.gradient(V, q)])
    for qv in Q_RANDOM:
        # 9.81 * 6.78 and 9.81 * 2.52 are exactly the printed 4-decimal constants: roundoff only
        np.testing.assert_allclose(
            np.asarray(elbow.G(qv)), np.asarray(G_ref(qv)), rtol=0, atol=1e-12
        )
    assert abs(9.81 * (6.6 * 0.55 + 4.2 * 0.75) - 66.5118) < 1e-12
    assert abs(9.81 * 4.2 * 0.6 - 24.7212) < 1e-12


@pytest.mark.parametrize("name", ["elbow", "scorbot"])
def test_gravity_is_conservative(name, robots):
    """A gravity vector dV/dq has a symmetric Jacobian (the Hessian of V)."""
    robot = robots[name]
    q = ca.SX.sym("q", 3)
    J = ca.Function("J", [q], [ca.jacobian(robot.G(q), q)])
    for qv in Q_RANDOM:
        Jv = np.asarray(J(qv))
        np.testing.assert_allclose(Jv, Jv.T, rtol=0, atol=1e-12)
