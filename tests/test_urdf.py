"""Robots from URDF files (spctom_casadi.model.urdf), checked against independent computations.

- the planar 2-link arm (tests/data/planar2.urdf) against the textbook M and G written here;
- the UR5-like arm (tests/data/ur5.urdf): FK against the standard-DH product of the UR5 DH
  table, and inverse dynamics against a plain numpy recursive Newton-Euler (RNEA) written
  here over the parsed chain (joint origins, axes, link inertias), which shares nothing with
  the Jacobian sums + Christoffel-by-AD of the module;
- fixed-joint merging against a hand merge and against the same payload on a revolute joint
  held at 0; defaults and rejections; PathDynamics and both solvers on a UR5 joint path.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path as FsPath

import casadi as ca
import numpy as np
import pytest

from spctom_casadi import PathDynamics, load_robot
from spctom_casadi.model.joint_path import JointPath
from spctom_casadi.model.urdf import URDFError, URDFWarning, load_urdf, parse_urdf, urdf_limits
from spctom_casadi.problem.limits import Limits
from spctom_casadi.solvers.pctom import solve_pctom
from spctom_casadi.solvers.transcription import solve_ipopt

DATA = FsPath(__file__).parent / "data"
UR5, PLANAR = DATA / "ur5.urdf", DATA / "planar2.urdf"
# planar2.urdf's numbers (its header comment)
L1, LC1, LC2, M1, M2, I1, I2 = 1.0, 0.45, 0.35, 2.0, 1.5, 0.2, 0.1
# Double-precision sums of O(1) terms agree to ~1e-15 relative; 1e-12 leaves room for the
# different orders of summation (hand formula vs Jacobian sums).
TIGHT = 1e-12


def _num(x) -> np.ndarray:
    return np.asarray(x, float).squeeze()


def _variant(tmp_path, source: FsPath, edit, name: str = "variant.urdf") -> FsPath:
    """A copy of ``source`` changed by ``edit(root_element)``."""
    tree = ET.parse(source)
    edit(tree.getroot())
    out = tmp_path / name
    tree.write(out)
    return out


def _joint(root, name: str):
    return next(j for j in root.findall("joint") if j.get("name") == name)


def _link(root, name: str):
    return next(j for j in root.findall("link") if j.get("name") == name)


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    """Rz(y) Ry(p) Rx(r), the URDF convention, from elementary rotations (not the module's)."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _axis_rot(a: np.ndarray, t: float) -> np.ndarray:
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def rnea(chain, q, qd, qdd, gravity=(0.0, 0.0, -9.81)) -> np.ndarray:
    """Inverse dynamics by recursive Newton-Euler in link frames (Craig, ch. 6; Featherstone).

    Gravity enters as an upward acceleration of the base. Uses only the parsed chain data.
    """
    n = len(chain.joints)
    w, dw, a = np.zeros(3), np.zeros(3), -np.asarray(gravity, float)
    Rs, ps, F, N = [], [], [], []
    for i, j in enumerate(chain.joints):
        R0, p0, z = j.origin[:3, :3], j.origin[:3, 3], j.axis
        prism = j.kind == "prismatic"
        R = R0 if prism else R0 @ _axis_rot(z, q[i])
        p = p0 + R0 @ z * q[i] if prism else p0
        Rt = R.T
        a = Rt @ (a + np.cross(dw, p) + np.cross(w, np.cross(w, p)))
        w_in, dw_in = Rt @ w, Rt @ dw
        if prism:
            w, dw = w_in, dw_in
            a = a + 2 * np.cross(w, z * qd[i]) + z * qdd[i]
        else:
            w, dw = w_in + z * qd[i], dw_in + np.cross(w_in, z * qd[i]) + z * qdd[i]
        b = j.body
        ac = a + np.cross(dw, b.com) + np.cross(w, np.cross(w, b.com))
        F.append(b.mass * ac)
        N.append(b.inertia @ dw + np.cross(w, b.inertia @ w))
        Rs.append(R), ps.append(p)
    tau, f, nn = np.zeros(n), np.zeros(3), np.zeros(3)
    for i in range(n - 1, -1, -1):
        c = chain.joints[i].body.com
        if i + 1 < n:
            f_next = Rs[i + 1] @ f
            nn = N[i] + Rs[i + 1] @ nn + np.cross(c, F[i]) + np.cross(ps[i + 1], f_next)
            f = f_next + F[i]
        else:
            f, nn = F[i], N[i] + np.cross(c, F[i])
        tau[i] = (f if chain.joints[i].kind == "prismatic" else nn) @ chain.joints[i].axis
    return tau


@pytest.fixture(scope="module")
def ur5():
    return load_urdf(UR5)


@pytest.fixture(scope="module")
def ur5_chain():
    return parse_urdf(UR5)


# --- the planar arm: the textbook formulas --------------------------------------------------


def test_planar_matches_textbook():
    rob = load_urdf(PLANAR, gravity=(0.0, -9.81, 0.0))
    g = 9.81
    for q1, q2 in np.random.default_rng(1).uniform(-np.pi, np.pi, (10, 2)):
        c2 = np.cos(q2)
        m11 = M1 * LC1**2 + M2 * (L1**2 + LC2**2 + 2 * L1 * LC2 * c2) + I1 + I2
        m12 = M2 * (LC2**2 + L1 * LC2 * c2) + I2
        M = np.array([[m11, m12], [m12, M2 * LC2**2 + I2]])
        G = np.array(
            [
                (M1 * LC1 + M2 * L1) * g * np.cos(q1) + M2 * LC2 * g * np.cos(q1 + q2),
                M2 * LC2 * g * np.cos(q1 + q2),
            ]
        )
        tool = [
            L1 * np.cos(q1) + 0.8 * np.cos(q1 + q2),
            L1 * np.sin(q1) + 0.8 * np.sin(q1 + q2),
            0.1,
        ]  # l2 = 0.8, base height 0.1 (the file)
        np.testing.assert_allclose(_num(rob.M([q1, q2])), M, rtol=TIGHT, atol=TIGHT)
        np.testing.assert_allclose(_num(rob.G([q1, q2])), G, rtol=TIGHT, atol=TIGHT)
        np.testing.assert_allclose(_num(rob.position([q1, q2])), tool, atol=TIGHT)
    assert tuple(rob.joint_names) == ("j1", "j2") and rob.ik is None


def test_load_robot_hook_and_limits():
    rob = load_robot(str(PLANAR))  # default gravity -z is normal to the arm's plane: G = 0
    assert rob.n == 2
    np.testing.assert_array_equal(_num(rob.G([0.4, -1.1])), 0.0)
    lim = urdf_limits(PLANAR)  # <limit effort="60"> and "25" in the file
    np.testing.assert_array_equal(lim.torque_max, [60.0, 25.0])
    np.testing.assert_array_equal(lim.torque_min, [-60.0, -25.0])
    assert not lim.has_jerk
    np.testing.assert_array_equal(rob.limits.planning_limits().torque_max, lim.torque_max)


# --- the UR5: DH kinematics, RNEA dynamics ---------------------------------------------------


def test_ur5_fk_matches_dh(ur5):
    """Tool point = origin of standard-DH frame 6 of the UR5 table (ur5.urdf's header)."""
    a = [0, -0.425, -0.39225, 0, 0, 0]
    d = [0.089159, 0, 0, 0.10915, 0.09465, 0.0823]
    alpha = [np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0]
    for q in np.random.default_rng(2).uniform(-np.pi, np.pi, (10, 6)):
        T = np.eye(4)
        for i in range(6):
            ct, st, ca_, sa = np.cos(q[i]), np.sin(q[i]), np.cos(alpha[i]), np.sin(alpha[i])
            T = T @ np.array(
                [
                    [ct, -st * ca_, st * sa, a[i] * ct],
                    [st, ct * ca_, -ct * sa, a[i] * st],
                    [0, sa, ca_, d[i]],
                    [0, 0, 0, 1],
                ]
            )
        # 1e-12 m: products of six O(1) rotations, each exact to ~1e-16
        np.testing.assert_allclose(_num(ur5.position(q)), T[:3, 3], atol=TIGHT)
    assert parse_urdf(UR5).tip == "tool0"  # the 'base' leaf hangs off the chain, fixed


def test_ur5_inverse_dynamics_matches_rnea(ur5, ur5_chain):
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, qd, qdd = rng.uniform(-np.pi, np.pi, 6), rng.uniform(-3, 3, 6), rng.uniform(-10, 10, 6)
        ours = _num(ur5.inverse_dynamics(q, qd, qdd))
        ref = rnea(ur5_chain, q, qd, qdd)
        # 1e-10 relative (the brief's): both are double-precision evaluations of the same
        # physics by different algorithms; observed differences are ~1e-15.
        assert np.linalg.norm(ours - ref) <= 1e-10 * np.linalg.norm(ref)


def test_ur5_gravity_matches_rnea(ur5, ur5_chain):
    zero = np.zeros(6)
    for q in np.random.default_rng(4).uniform(-np.pi, np.pi, (10, 6)):
        ref = rnea(ur5_chain, q, zero, zero)
        assert np.linalg.norm(ref) > 1.0  # N m: a real gravity load, not a vacuous 0 = 0
        np.testing.assert_allclose(_num(ur5.G(q)), ref, rtol=1e-10, atol=1e-10 * 150)


def test_ur5_mass_matrix_spd_and_rnea_columns(ur5, ur5_chain):
    zero = np.zeros(6)
    for q in np.random.default_rng(5).uniform(-np.pi, np.pi, (10, 6)):
        M = _num(ur5.M(q))
        np.testing.assert_allclose(M, M.T, rtol=0, atol=TIGHT)
        assert np.linalg.eigvalsh(M)[0] > 0
        g = rnea(ur5_chain, q, zero, zero)
        cols = np.column_stack([rnea(ur5_chain, q, zero, e) - g for e in np.eye(6)])
        np.testing.assert_allclose(M, cols, rtol=0, atol=1e-10 * np.abs(M).max())


def test_prismatic_joint_matches_rnea(tmp_path):
    """A slider on a tilted axis under the planar arm, in 3D gravity."""

    def add_slider(root):
        _joint(root, "j1").find("parent").set("link", "carriage")
        root.append(
            ET.fromstring(
                '<link name="carriage"><inertial><origin xyz="0.02 0.01 0.03" rpy="0.2 0.1 0.3"/>'
                '<mass value="3.0"/><inertia ixx="0.03" ixy="0.001" ixz="0" iyy="0.02" iyz="0.002"'
                ' izz="0.04"/></inertial></link>'
            )
        )
        root.append(
            ET.fromstring(
                '<joint name="slide" type="prismatic"><parent link="world"/>'
                '<child link="carriage"/><origin xyz="0.1 0.2 0.3" rpy="0.4 -0.3 0.2"/>'
                '<axis xyz="0.3 0.4 0.866"/><limit effort="200" velocity="1" lower="0" upper="1"/>'
                "</joint>"
            )
        )

    path = _variant(tmp_path, PLANAR, add_slider)
    grav = (0.5, -2.0, -9.6)
    rob, chain = load_urdf(path, gravity=grav), parse_urdf(path)
    assert [j.kind for j in chain.joints] == ["prismatic", "revolute", "continuous"]
    rng = np.random.default_rng(6)
    for _ in range(10):
        q, qd, qdd = rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3), rng.uniform(-5, 5, 3)
        ref = rnea(chain, q, qd, qdd, grav)
        ours = _num(rob.inverse_dynamics(q, qd, qdd))
        assert np.linalg.norm(ours - ref) <= 1e-10 * np.linalg.norm(ref)  # as for the UR5


# --- fixed joints, inertial frames, defaults -------------------------------------------------

PAYLOAD_MASS, PAYLOAD_COM, PAYLOAD_RPY = 0.9, np.array([0.01, -0.02, 0.05]), (0.3, -0.2, 0.5)
PAYLOAD_I = np.array([[0.004, 0.0005, -0.0003], [0.0005, 0.003, 0.0002], [-0.0003, 0.0002, 0.002]])
MOUNT_XYZ, MOUNT_RPY = np.array([0.0, 0.01, 0.06]), (0.1, 0.7, -0.4)


def _vec(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def _inertial_xml(mass, com, rpy, inertia) -> str:
    (xx, xy, xz), (_, yy, yz), (_, _, zz) = np.asarray(inertia).tolist()
    return (
        f'<inertial><origin xyz="{_vec(com)}" rpy="{_vec(rpy)}"/>'
        f'<mass value="{float(mass)!r}"/>'
        f'<inertia ixx="{xx!r}" ixy="{xy!r}" ixz="{xz!r}" iyy="{yy!r}" iyz="{yz!r}" '
        f'izz="{zz!r}"/></inertial>'
    )


def _add_payload(kind: str):
    def edit(root):
        inertial = _inertial_xml(PAYLOAD_MASS, PAYLOAD_COM, PAYLOAD_RPY, PAYLOAD_I)
        root.append(ET.fromstring(f'<link name="payload">{inertial}</link>'))
        root.append(
            ET.fromstring(
                f'<joint name="mount" type="{kind}"><parent link="wrist_3_link"/>'
                f'<child link="payload"/><origin xyz="{_vec(MOUNT_XYZ)}" rpy="{_vec(MOUNT_RPY)}"/>'
                '<axis xyz="0.2 0.5 0.8"/><limit effort="5" velocity="1"/></joint>'
            )
        )

    return edit


def _merge_by_hand(root):
    """wrist_3_link's inertial replaced by wrist_3 + payload, merged here (parallel axes)."""
    link = _link(root, "wrist_3_link")
    m3, c3 = 0.1879, np.array([0, 0, -0.001159])  # ur5.urdf's wrist_3 inertial
    I3 = np.diag([8.0624758e-05, 8.0624758e-05, 0.00013211719])
    Rm = _rpy(*MOUNT_RPY)
    Rp = Rm @ _rpy(*PAYLOAD_RPY)
    cp = MOUNT_XYZ + Rm @ PAYLOAD_COM
    m = m3 + PAYLOAD_MASS
    c = (m3 * c3 + PAYLOAD_MASS * cp) / m
    inertia = I3 + Rp @ PAYLOAD_I @ Rp.T
    for mi, ci in ((m3, c3), (PAYLOAD_MASS, cp)):
        dv = ci - c
        inertia += mi * (dv @ dv * np.eye(3) - np.outer(dv, dv))
    link.remove(link.find("inertial"))
    link.append(ET.fromstring(_inertial_xml(m, c, (0, 0, 0), inertia)))


def test_fixed_joint_merging(tmp_path):
    fixed = _variant(tmp_path, UR5, _add_payload("fixed"), "fixed.urdf")
    # leaves tool0 and payload hang off wrist_3 by fixed joints: the same dynamics either way,
    # so no tip is needed and tool0 (the ROS-Industrial flange name) is taken
    assert parse_urdf(fixed).tip == "tool0"
    rob_fixed = load_urdf(fixed)
    rob_hand = load_urdf(_variant(tmp_path, UR5, _merge_by_hand, "hand.urdf"))
    rob_rev = load_urdf(
        _variant(tmp_path, UR5, _add_payload("revolute"), "rev.urdf"), tip_link="payload"
    )
    ur5 = load_urdf(UR5)
    for q in np.random.default_rng(7).uniform(-np.pi, np.pi, (5, 6)):
        M, G = _num(rob_fixed.M(q)), _num(rob_fixed.G(q))
        q7 = np.append(q, 0.0)  # the revolute payload joint held at 0 is the rigid payload
        for other_M, other_G in (
            (_num(rob_hand.M(q)), _num(rob_hand.G(q))),
            (_num(rob_rev.M(q7))[:6, :6], _num(rob_rev.G(q7))[:6]),
        ):
            np.testing.assert_allclose(other_M, M, rtol=0, atol=TIGHT * np.abs(M).max())
            np.testing.assert_allclose(other_G, G, rtol=0, atol=TIGHT * np.abs(G).max())
        assert np.abs(G - _num(ur5.G(q))).max() > 0.1  # the 0.9 kg payload does show
        np.testing.assert_allclose(_num(rob_fixed.position(q)), _num(ur5.position(q)), atol=TIGHT)


EE_XYZ, EE_RPY = np.array([0.01, 0.02, 0.03]), (0.0, 0.0, 0.4)


def _add_ee_link(root):
    """A second fixed leaf on wrist_3 beside tool0, as ee_link in example-robot-data's UR5."""
    root.append(ET.fromstring('<link name="ee_link"/>'))
    root.append(
        ET.fromstring(
            '<joint name="ee_fixed_joint" type="fixed"><parent link="wrist_3_link"/>'
            f'<child link="ee_link"/><origin xyz="{_vec(EE_XYZ)}" rpy="{_vec(EE_RPY)}"/></joint>'
        )
    )


def _pose(xyz, rpy) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = _rpy(*rpy), xyz
    return T


def test_fixed_only_branches_need_no_tip(tmp_path, ur5):
    path = _variant(tmp_path, UR5, _add_ee_link, "ee.urdf")
    auto, ee = load_urdf(path), load_robot(str(path), tip_link="ee_link")
    assert auto.description.endswith("-> tool0") and ee.description.endswith("-> ee_link")
    # wrist_3 -> tool0 in ur5.urdf: flange rpy (0, -pi/2, -pi/2), then tool0 (pi/2, 0, pi/2)
    w3_tool0 = _pose(0, (0, -np.pi / 2, -np.pi / 2)) @ _pose(0, (np.pi / 2, 0, np.pi / 2))
    w3_ee = _pose(EE_XYZ, EE_RPY)
    for q in np.random.default_rng(3).uniform(-np.pi, np.pi, (3, 6)):
        for rob in (auto, ee):  # ee_link is massless: the dynamics are the plain UR5's
            np.testing.assert_allclose(_num(rob.M(q)), _num(ur5.M(q)), rtol=0, atol=TIGHT)
        np.testing.assert_allclose(_num(auto.pose(q)), _num(ur5.pose(q)), atol=TIGHT)
        expected = _num(ur5.pose(q)) @ np.linalg.inv(w3_tool0) @ w3_ee
        np.testing.assert_allclose(_num(ee.pose(q)), expected, atol=TIGHT)
        np.testing.assert_allclose(_num(ee.position(q)), expected[:3, 3], atol=TIGHT)


def test_equivalent_leaves_without_tool0_warn(tmp_path):
    def rename(root):
        _add_ee_link(root)
        _link(root, "tool0").set("name", "tcp")
        _joint(root, "flange-tool0").find("child").set("link", "tcp")

    path = _variant(tmp_path, UR5, rename, "tcp.urdf")
    with pytest.warns(URDFWarning, match="tip link 'tcp' chosen; ee_link"):
        rob = load_urdf(path)  # tcp comes first in the file
    assert rob.description.endswith("-> tcp")


def test_joint_limits_from_urdf(ur5, tmp_path):
    lim = ur5.limits  # the <limit> tags of tests/data/ur5.urdf
    assert lim.names == tuple(ur5.joint_names)
    two_pi = 6.283185307179586
    np.testing.assert_array_equal(lim.lower, [-two_pi, -two_pi, -np.pi, -two_pi, -two_pi, -two_pi])
    np.testing.assert_array_equal(lim.upper, -lim.lower)
    np.testing.assert_array_equal(lim.effort, [150, 150, 150, 28, 28, 28])
    np.testing.assert_array_equal(lim.velocity, [3.15, 3.15, 3.15, 3.2, 3.2, 3.2])
    plan = lim.planning_limits()
    np.testing.assert_array_equal(plan.torque_max, lim.effort)
    np.testing.assert_array_equal(plan.velocity_max, lim.velocity)

    def continuous(root):
        _joint(root, "wrist_3_joint").set("type", "continuous")

    cont = load_urdf(_variant(tmp_path, UR5, continuous, "cont.urdf")).limits
    assert cont.lower[5] == -np.inf and cont.upper[5] == np.inf  # URDF: no position limits
    assert cont.upper[4] == two_pi


def test_default_axis_is_x(tmp_path):
    def set_axis(xyz):
        def edit(root):
            j2 = _joint(root, "j2")
            j2.remove(j2.find("axis"))
            if xyz is not None:
                j2.append(ET.fromstring(f'<axis xyz="{xyz}"/>'))

        return edit

    none = load_urdf(_variant(tmp_path, PLANAR, set_axis(None), "none.urdf"))
    x = load_urdf(_variant(tmp_path, PLANAR, set_axis("1 0 0"), "x.urdf"))
    z = load_urdf(PLANAR)
    q = [0.7, -0.4]
    np.testing.assert_array_equal(_num(none.M(q)), _num(x.M(q)))
    np.testing.assert_array_equal(_num(none.G(q)), _num(x.G(q)))
    assert np.abs(_num(none.M(q)) - _num(z.M(q))).max() > 1e-3  # the axis does matter


def test_inertial_rpy_rotates_the_tensor(tmp_path):
    """Pitch pi/2 turns the inertial frame's z into the link's x: ixx and izz swap places."""

    def pitched(root):
        el = _link(root, "link1").find("inertial")
        el.find("origin").set("rpy", "0 1.5707963267948966 0")
        el.find("inertia").attrib.update(ixx="0.2", izz="0.01")  # the file: ixx 0.01, izz 0.2

    rob, ref = load_urdf(_variant(tmp_path, PLANAR, pitched)), load_urdf(PLANAR)
    q = [0.3, 1.2]
    # only link izz enters this planar M: equal only if the tensor was rotated (I1 = 0.2)
    np.testing.assert_allclose(_num(rob.M(q)), _num(ref.M(q)), rtol=TIGHT)


# --- rejections and warnings -----------------------------------------------------------------


def test_rejects_mimic_joint(tmp_path):
    path = _variant(
        tmp_path,
        PLANAR,
        lambda r: _joint(r, "j2").append(ET.fromstring('<mimic joint="j1" multiplier="1"/>')),
    )
    with pytest.raises(URDFError, match=r"variant\.urdf.*'j2'.*mimic"):
        load_urdf(path)


def test_rejects_floating_joint_on_chain(tmp_path):
    path = _variant(tmp_path, PLANAR, lambda r: _joint(r, "j1").set("type", "floating"))
    with pytest.raises(URDFError, match=r"'j1'.*floating"):
        load_urdf(path)


def test_rejects_missing_file(tmp_path):
    with pytest.raises(URDFError, match="no such URDF file.*nothing.urdf"):
        load_urdf(tmp_path / "nothing.urdf")
    with pytest.raises(URDFError):  # the load_robot hook goes through the same loader
        load_robot(str(tmp_path / "nothing.urdf"))


def _add_side_branch(root):
    root.append(
        ET.fromstring(
            '<link name="side"><inertial><mass value="0.5"/>'
            '<inertia ixx="0.01" iyy="0.01" izz="0.01"/></inertial></link>'
        )
    )
    root.append(
        ET.fromstring(
            '<joint name="side_joint" type="revolute"><parent link="link1"/>'
            '<child link="side"/><origin xyz="0.5 0 0"/>'
            '<axis xyz="0 0 1"/></joint>'
        )
    )


def test_branching_tree_needs_a_tip(tmp_path):
    path = _variant(tmp_path, PLANAR, _add_side_branch)
    with pytest.raises(URDFError, match="branches.*tip_link"):
        load_urdf(path)
    with pytest.warns(URDFWarning, match="side_joint.*held at zero"):
        rob = load_urdf(path, tip_link="tool_link", gravity=(0.0, -9.81, 0.0))
    # the side body (0.5 kg at x = 0.5 m on link 1) is carried rigidly by joint 1 only
    q = [0.4, 0.9]
    dG = _num(rob.G(q)) - _num(load_urdf(PLANAR, gravity=(0.0, -9.81, 0.0)).G(q))
    np.testing.assert_allclose(dG, [0.5 * 9.81 * 0.5 * np.cos(0.4), 0.0], atol=TIGHT)


def test_a_chain_ending_in_a_gripper_joint_needs_a_tip(tmp_path):
    """The Unitree Z1's single jaw joint once became the arm's 7th axis: a chain found without
    a tip that ends in a joint named like an end effector's is refused, naming the joint and
    the link to give; with that tip the arm loads, the jaw held at zero (a rigid body)."""
    text = PLANAR.read_text().replace(
        '<link name="tool_link"/>',
        '<link name="tool_link"/>\n<joint name="gripper" type="revolute"><parent link="tool_link"/>'
        '<child link="jaw"/><axis xyz="0 0 1"/><limit lower="0" upper="1" effort="5" '
        'velocity="1"/></joint>\n<link name="jaw"><inertial><mass value="0.1"/><inertia '
        'ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>',
    )
    path = tmp_path / "gripper.urdf"
    path.write_text(text)
    with pytest.raises(URDFError, match=r"'gripper' \(link 'jaw'\).*tip_link='tool_link'"):
        load_urdf(path)
    with pytest.warns(URDFWarning, match="gripper.*held at zero"):
        assert load_urdf(path, tip_link="tool_link").n == 2
    assert load_urdf(path, tip_link="jaw").n == 3  # the jaw as an axis, when asked for


def test_massless_links(tmp_path):
    def strip(link_name):
        return lambda r: _link(r, link_name).remove(_link(r, link_name).find("inertial"))

    with pytest.warns(URDFWarning, match="'link1'.*massless"):
        rob = load_urdf(_variant(tmp_path, PLANAR, strip("link1"), "l1.urdf"))
    q2 = 0.8  # the textbook M with m1 = I1 = 0: still positive definite
    m12 = M2 * (LC2**2 + L1 * LC2 * np.cos(q2)) + I2
    M = [[M2 * (L1**2 + LC2**2 + 2 * L1 * LC2 * np.cos(q2)) + I2, m12], [m12, M2 * LC2**2 + I2]]
    np.testing.assert_allclose(_num(rob.M([0.0, q2])), M, rtol=TIGHT)
    with pytest.warns(URDFWarning), pytest.raises(URDFError, match="singular.*j2"):
        load_urdf(_variant(tmp_path, PLANAR, strip("link2"), "l2.urdf"))  # j2 moves nothing


# --- the UR5 on a joint-space path: PathDynamics and the solvers ----------------------------

Q_A = np.array([0.0, -1.6, 1.2, -1.2, -1.5, 0.0])
Q_B = np.array([1.4, -1.0, 0.6, -1.9, -0.8, 1.2])
BUMP = 0.15 * np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0])


def ur5_joint_path() -> JointPath:
    """Rest-to-rest quintic blend q_a -> q_b plus a sin(pi s) bump (so q'(0), q'(1) != 0)."""

    def joints(s):
        blend = 10 * s**3 - 15 * s**4 + 6 * s**5
        return ca.DM(Q_A) + ca.DM(Q_B - Q_A) * blend + ca.DM(BUMP) * ca.sin(np.pi * s)

    return JointPath("ur5 quintic + bump", joints)


@pytest.fixture(scope="module")
def ur5_dynamics(ur5):
    return PathDynamics(ur5, ur5_joint_path())


def test_ur5_path_dynamics(ur5_dynamics, ur5):
    co = ur5_dynamics.evaluate(np.linspace(0.0, 1.0, 201))
    for k in ("q", "dq", "ddq", "dddq", "A", "B", "Cg", "a", "b", "c", "d"):
        assert np.all(np.isfinite(getattr(co, k))), k
    np.testing.assert_allclose(co.q[0], Q_A, atol=TIGHT)
    np.testing.assert_allclose(co.q[-1], Q_B, atol=TIGHT)
    # A = M q', Cg = G at a sample, from the robot's own M and G: the path reduction (2.37)
    i = 77
    np.testing.assert_allclose(co.A[i], _num(ur5.M(co.q[i])) @ co.dq[i], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(co.Cg[i], _num(ur5.G(co.q[i])), rtol=1e-12, atol=1e-12)


@pytest.fixture(scope="module")
def ur5_pctom(ur5_dynamics, ur5):
    limits = ur5.limits.planning_limits().torque_only()  # URDF efforts
    return solve_pctom(ur5_dynamics, limits, intervals=1000)


def test_ur5_pctom_certified(ur5_pctom):
    traj = ur5_pctom  # solve_pctom returned, so certified(): dense check within 0.1 %
    chk = traj.check_result  # the dense check certified() ran
    assert 0.99 <= chk.max_torque_ratio <= 1.001  # a time-optimal motion rides a limit
    assert 0.05 < traj.motion_time < 5.0


def test_ur5_ipopt_with_jerk_certified(ur5_dynamics, ur5, ur5_pctom):
    torque = ur5.limits.effort
    limits = Limits.symmetric(torque, 10.0 * torque)  # jerk: 10 x torque per second
    traj = solve_ipopt(ur5_dynamics, limits)
    chk = traj.check_result  # from certified(), run inside solve_ipopt
    assert max(chk.max_torque_ratio, chk.max_jerk_ratio) >= 0.99  # rides a limit
    assert chk.max_torque_ratio <= 1.001 and chk.max_jerk_ratio <= 1.001
    # extra (jerk) limits cannot beat the torque-only optimum; PCTOM's O(ds) conservatism at
    # 1000 intervals (~0.1 %) is far below the gap jerk limits open (tens of %)
    assert traj.motion_time > ur5_pctom.motion_time


def test_an_inertia_breaking_the_triangle_inequality_is_named_in_a_warning(tmp_path):
    # principal moments 0.01, 0.01, 0.2: the largest exceeds the sum of the others (no rigid
    # body has them); planned as given, but the link is named (a negative one is refused:
    # tests/test_bad_inputs.py)
    text = (DATA / "planar2.urdf").read_text()
    old = 'iyy="0.21" iyz="0" izz="0.2"'
    assert old in text
    (tmp_path / "arm.urdf").write_text(text.replace(old, 'iyy="0.01" iyz="0" izz="0.2"'))
    with pytest.warns(URDFWarning, match=r"link 'link1'.*triangle inequality"):
        load_urdf(tmp_path / "arm.urdf")
