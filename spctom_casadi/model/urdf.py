"""Robots from URDF files: a serial chain's M(q), G(q) and tool point as CasADi SX (issue 8).

Decision: the chain dynamics are written here rather than taken from ``adam-robotics``, which
pulls scipy, urdfdom-py, liecasadi, prettytable and array-api-compat and fails on some URDFs
with fixed or mimic joints, while the mass matrix and gravity of a serial chain take ~150
lines. The file is parsed with the standard library's ``xml.etree.ElementTree``.

Dynamics, the terms of (B-1) (the Christoffel symbols (B-8) then come from M by AD in
:class:`~spctom_casadi.model.robot.Robot`; the robot also carries the chain's recursive
Newton-Euler, :mod:`spctom_casadi.model.rnea`, the O(n) route to the same torques that
:class:`~spctom_casadi.problem.dynamics.PathDynamics` uses)::

    M(q) = sum_k  m_k J_vk^T J_vk + J_wk^T R_k I_k R_k^T J_wk,     G(q) = -sum_k m_k J_vk^T g

with J_vk, J_wk the world-frame (base-frame) Jacobians of link k's centre of mass, built
symbolically from the forward kinematics; R_k the link's orientation and I_k its inertia about
its centre of mass in link axes. ``fk(q)`` is the tip link's origin (the tool point); there is
no closed-form IK (``robot.ik = None``): give joint-space paths (:class:`~.path.JointPath`).

What is read and decided:
- joint types revolute, continuous and prismatic move; fixed joints are merged: the child's
  inertia joins its parent's, moved by the joint origin (parallel-axis theorem). A joint
  without ``<axis>`` turns about (1, 0, 0), the URDF default; origin xyz/rpy (rpy = fixed-axis
  roll about x, pitch about y, yaw about z) of joints and of inertials.
- the chain runs from ``base_link`` (default: the tree's root) to ``tip_link`` (default: the
  leaf whose moving joints include every other leaf's; a branching tree needs ``tip_link``).
  Leaves that hang off the same last moving link by fixed joints only (the UR5's ``ee_link``
  and ``tool0``) give the same dynamics whichever is the tip: then ``tool0`` is taken if it is
  one of them (the ROS-Industrial name of the tool flange), else the first in the file, with
  a URDFWarning naming the others when their frames differ; ``tip_link`` picks any of them.
  Gravity is given in the base link's frame. Anything above the base is the
  world; subtrees off the chain are rigid bodies carried by their chain link, held at zero
  joint position (a warning names any moving joint so held, e.g. gripper fingers).
- rejected (URDFError naming the file and the joint): mimic, floating and planar joints on the
  chain, unknown joint types, a tree that branches without ``tip_link``, a missing file, and
  a chain found without ``tip_link`` whose last moving joint is named like an end
  effector's (grip, finger, jaw, hand, claw in the joint's or its link's name: the Z1's and
  the SO-100's jaw), which would otherwise plan the gripper as the arm's last axis.
- a moving link without ``<inertial>`` is massless, as the URDF spec says, with a warning; if
  M(q) is then singular, loading fails naming the joints.
- limits: ``<limit effort velocity lower upper>`` of the chain joints become
  ``robot.limits`` (:class:`~spctom_casadi.model.joint_limits.JointLimits`; continuous joints
  have no position limits); :func:`urdf_limits` makes the planning limits from them: torque
  +-effort and joint velocity. URDF has no torque-rate limits: give them in a joint-name
  limits file (:func:`spctom_casadi.model.files.load_joint_limits`).
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path as FsPath

import casadi as ca
import numpy as np

from spctom_casadi.errors import ModelFileError
from spctom_casadi.model.joint_limits import JointLimits
from spctom_casadi.model.kinematics import axis_rotation
from spctom_casadi.model.rnea import rnea
from spctom_casadi.model.robot import Robot
from spctom_casadi.problem.limits import Limits

MOVING = ("revolute", "continuous", "prismatic")
KNOWN = (*MOVING, "fixed", "floating", "planar")


class URDFError(ModelFileError):
    """A URDF file this loader cannot turn into a serial robot."""


class URDFWarning(UserWarning):
    """A URDF feature read with a stated simplification (massless link, locked joint)."""


@dataclass(frozen=True)
class Body:
    """Mass [kg], centre of mass (3,) [m] and inertia about it (3, 3) [kg m^2], in one frame."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    @staticmethod
    def zero() -> Body:
        return Body(0.0, np.zeros(3), np.zeros((3, 3)))

    def moved(self, T: np.ndarray) -> Body:
        """The same body seen from a frame in which this body's frame has pose T (4x4)."""
        R = T[:3, :3]
        return Body(self.mass, R @ self.com + T[:3, 3], R @ self.inertia @ R.T)

    def __add__(self, other: Body) -> Body:
        """Two rigidly joined bodies (parallel-axis theorem about the joint centre of mass)."""
        m = self.mass + other.mass
        com = (self.mass * self.com + other.mass * other.com) / m if m > 0 else np.zeros(3)
        inertia = self.inertia + other.inertia
        for b in (self, other):
            d = b.com - com
            inertia = inertia + b.mass * (d @ d * np.eye(3) - np.outer(d, d))
        return Body(m, com, inertia)


@dataclass(frozen=True)
class ChainJoint:
    """One moving joint of the chain and the rigid segment it drives.

    ``origin``: pose (4x4) of the child frame at q = 0 in the previous segment's frame (fixed
    joints between folded in); ``axis``: unit vector in the child frame; ``body``: the child
    link with everything rigidly attached to it, in the child frame.
    """

    name: str
    kind: str
    origin: np.ndarray
    axis: np.ndarray
    body: Body
    effort: float | None
    velocity: float | None
    lower: float | None = None
    upper: float | None = None


@dataclass(frozen=True)
class Chain:
    """A URDF reduced to a serial chain; ``tip_frame``: tip link pose in the last segment."""

    source: str
    name: str
    base: str
    tip: str
    joints: tuple[ChainJoint, ...]
    tip_frame: np.ndarray


@dataclass(frozen=True)
class _Joint:
    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    effort: float | None
    velocity: float | None
    mimic: bool
    lower: float | None
    upper: float | None


def _floats(text: str | None, count: int, where: str, default: tuple) -> np.ndarray:
    if text is None:
        return np.array(default, float)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        values = np.array([])
    if values.size != count or not np.all(np.isfinite(values)):
        noun = "number" if count == 1 else "numbers"
        raise URDFError(f"{where}: expected {count} finite {noun}, got {text!r}")
    return values


def _scalar(el, key: str, where: str) -> float | None:
    v = None if el is None else el.get(key)
    return None if v is None else float(_floats(v, 1, f"{where} {key}", (0,))[0])


def _warn(message: str) -> None:
    warnings.warn(message, URDFWarning, stacklevel=5)  # points at the caller of load_urdf


def rpy_matrix(rpy) -> np.ndarray:
    """URDF rotation Rz(yaw) Ry(pitch) Rx(roll); round-off entries (|x| < 1e-15) set to 0."""
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy), np.sin(rpy)
    R = np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
    return np.where(np.abs(R) < 1e-15, 0.0, R)  # cos(pi/2) = 6e-17 would bloat the SX graph


def _origin(el, where: str) -> np.ndarray:
    T = np.eye(4)
    if el is not None:
        T[:3, 3] = _floats(el.get("xyz"), 3, f"{where} origin xyz", (0, 0, 0))
        T[:3, :3] = rpy_matrix(_floats(el.get("rpy"), 3, f"{where} origin rpy", (0, 0, 0)))
    return T


def _inertial(link, where: str) -> Body | None:
    el = link.find("inertial")
    if el is None:
        return None
    mass = _scalar(el.find("mass"), "value", f"{where} mass") or 0.0
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    xx, xy, xz, yy, yz, zz = (_scalar(el.find("inertia"), k, where) or 0.0 for k in keys)
    if mass < 0:
        raise URDFError(f"{where}: negative mass {mass}")
    inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    _check_principal_moments(inertia, where)
    return Body(mass, np.zeros(3), inertia).moved(_origin(el.find("origin"), where))


def _check_principal_moments(inertia: np.ndarray, where: str) -> None:
    """A rigid body's inertia tensor is physical: its principal moments are >= 0 (else the
    URDF is refused) and each is at most the sum of the other two (the triangle inequality:
    they are sums of m (y^2 + z^2) and the like over the body; else a warning). Round-off of
    a URDF's printed digits is allowed (1e-9 of the trace); a point mass is physical."""
    moments = np.linalg.eigvalsh(inertia)
    slack = 1e-9 * max(float(np.sum(np.abs(moments))), 1e-300)
    if moments[0] < -slack:
        raise URDFError(
            f"{where}: the inertia tensor is not physical: a principal moment is negative "
            f"({moments[0]:.6g} kg m^2; principal moments {np.round(moments, 9).tolist()})"
        )
    if moments[2] > moments[0] + moments[1] + slack:
        # a warning, not a refusal: CAD exports and hand-made URDFs often break it by a few
        # percent, and the dynamics stay well defined (M stays positive definite)
        _warn(
            f"{where}: the inertia tensor is not physical: its principal moments "
            f"{np.round(moments, 9).tolist()} break the triangle inequality (the largest "
            "exceeds the sum of the other two); planned as given"
        )


def _joint(el, src: str) -> _Joint:
    name, kind = el.get("name", "?"), el.get("type")
    where = f"{src}: joint {name!r}"
    if kind not in KNOWN:
        raise URDFError(f"{where}: unknown joint type {kind!r}")
    parent, child = el.find("parent"), el.find("child")
    if parent is None or child is None:
        raise URDFError(f"{where}: needs <parent link=...> and <child link=...>")
    axis_el, limit = el.find("axis"), el.find("limit")
    xyz = None if axis_el is None else axis_el.get("xyz")
    axis = _floats(xyz, 3, f"{where} axis", (1, 0, 0))  # (1, 0, 0): the URDF default
    norm = np.linalg.norm(axis)
    if kind in MOVING and norm < 1e-12:
        raise URDFError(f"{where}: zero axis")
    effort, velocity, lower, upper = (
        _scalar(limit, k, f"{where} limit") for k in ("effort", "velocity", "lower", "upper")
    )
    if kind == "continuous":  # the URDF spec: a continuous joint has no position limits
        lower = upper = None
    origin, mimic = _origin(el.find("origin"), where), el.find("mimic") is not None
    axis = axis / max(norm, 1e-300)
    return _Joint(
        name,
        kind,
        parent.get("link"),
        child.get("link"),
        origin,
        axis,
        effort,
        velocity,
        mimic,
        lower,
        upper,
    )


def _read(path: str | FsPath):
    src = str(path)
    if not FsPath(path).is_file():
        raise URDFError(f"no such URDF file: {src}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise URDFError(f"{src}: {err}") from err
    if root.tag != "robot":
        raise URDFError(f"{src}: the root element is <{root.tag}>, not <robot>")
    links = {
        el.get("name"): _inertial(el, f"{src}: link {el.get('name')!r}")
        for el in root.findall("link")
    }
    joints = [_joint(el, src) for el in root.findall("joint")]
    return root.get("name") or FsPath(path).stem, links, joints


def _auto_tip(base: str, children: dict, src: str) -> str:
    """The leaf whose moving joints include every other leaf's (else the tree branches).

    Leaves with the same moving joints hang off the last moving link by fixed joints only:
    the dynamics do not depend on which is the tip (the module docstring says which is taken).
    """
    leaves, frames, stack = {}, {}, [(base, frozenset(), np.eye(4))]
    while stack:
        link, moving, T = stack.pop()
        if not children[link]:
            leaves[link], frames[link] = moving, T
        for j in reversed(children[link]):  # popped in file order
            if j.kind == "fixed":  # frames: in the segment of the last moving joint
                stack.append((j.child, moving, T @ j.origin))
            else:
                stack.append((j.child, moving | {j.name}, np.eye(4)))
    longest = max(len(m) for m in leaves.values())
    best = [leaf for leaf, m in leaves.items() if len(m) == longest]
    if len({leaves[b] for b in best}) == 1 and all(m <= leaves[best[0]] for m in leaves.values()):
        return _pick_tip(best, frames, src)
    raise URDFError(
        f"{src}: the tree below {base!r} branches (leaves "
        f"{', '.join(sorted(leaves))}): choose the tool with tip_link=..."
    )


END_EFFECTOR_WORDS = ("grip", "finger", "jaw", "hand", "claw")


def _refuse_end_effector_joint(last: _Joint, src: str) -> None:
    """A chain found without ``tip_link`` must not end in a gripper's own joint (the Unitree
    Z1's single jaw makes a 7th "arm" joint): by its name, or its child link's, refused
    with the link to give as the tip instead."""
    names = f"{last.name} {last.child}".lower()
    if any(word in names for word in END_EFFECTOR_WORDS):
        raise URDFError(
            f"{src}: the chain's last moving joint {last.name!r} (link {last.child!r}) looks "
            f"like an end effector's, not the arm's: give the tip link, e.g. "
            f"tip_link={last.parent!r} (--tip {last.parent}) for the arm without it, or "
            f"tip_link={last.child!r} to plan the joint as an axis"
        )


def _pick_tip(candidates: list[str], frames: dict, src: str) -> str:
    """``tool0`` if among the equivalent leaves, else the first in the file (warned)."""
    if "tool0" in candidates:
        return "tool0"
    tip = candidates[0]
    others = [c for c in candidates[1:] if not np.allclose(frames[c], frames[tip], atol=1e-12)]
    if others:
        _warn(
            f"{src}: tip link {tip!r} chosen; {', '.join(others)} hang off the same link "
            "with other frames (same dynamics): give tip_link=... to use one of them"
        )
    return tip


def _chain_path(base: str, tip: str, by_child: dict, links: dict, src: str) -> list[_Joint]:
    """The joints from base down to tip, checked for kinds this loader can move."""
    for link in (base, tip):
        if link not in links:
            raise URDFError(f"{src}: no link {link!r}")
    path, link = [], tip
    while link != base:
        if link not in by_child:
            raise URDFError(f"{src}: link {tip!r} does not hang below {base!r}")
        path.append(by_child[link])
        link = by_child[link].parent
    for j in path:
        kind = "mimic" if j.mimic else j.kind
        if kind in ("mimic", "floating", "planar"):
            raise URDFError(f"{src}: joint {j.name!r} on the chain is {kind} (not supported)")
    return path[::-1]


def _segments(base: str, on_chain: set, children: dict, links: dict, src: str):
    """Walk the tree below base: each link joins the segment of its nearest chain joint.

    Returns the moving joints' origins in their parent segment, each segment's Body, and
    every link's (segment, pose in the segment frame).
    """
    origins, bodies, frames = {}, defaultdict(Body.zero), {}
    stack = [(base, None, np.eye(4))]
    while stack:
        link, seg, T = stack.pop()
        frames[link] = (seg, T)
        if links[link] is not None:
            bodies[seg] = bodies[seg] + links[link].moved(T)
        for j in children[link]:
            if j.name in on_chain and j.kind != "fixed":
                origins[j.name] = T @ j.origin
                stack.append((j.child, j.name, np.eye(4)))
                if links.get(j.child) is None:
                    _warn(
                        f"{src}: link {j.child!r} (moved by joint {j.name!r}) has no "
                        "<inertial>: massless, the URDF default"
                    )
                continue
            if j.kind != "fixed":
                _warn(f"{src}: joint {j.name!r} ({j.kind}) is off the chain: held at zero")
            stack.append((j.child, seg, T @ j.origin))
    return origins, bodies, frames


def parse_urdf(
    path: str | FsPath, base_link: str | None = None, tip_link: str | None = None
) -> Chain:
    """The serial chain base -> tip of a URDF file, fixed joints merged (numeric data only)."""
    src = str(path)
    name, links, joints = _read(path)
    by_child, children = {}, defaultdict(list)
    for j in joints:
        for link in (j.parent, j.child):
            if link not in links:
                raise URDFError(f"{src}: joint {j.name!r} names an unknown link {link!r}")
        if j.child in by_child:
            raise URDFError(f"{src}: link {j.child!r} is the child of two joints")
        by_child[j.child] = j
        children[j.parent].append(j)
    if base_link is None:
        roots = [link for link in links if link not in by_child]
        if len(roots) != 1:
            raise URDFError(f"{src}: expected one root link, found {roots}")
        base_link = roots[0]
    if base_link not in links:
        raise URDFError(f"{src}: no link {base_link!r}")
    tip = tip_link or _auto_tip(base_link, children, src)
    path_joints = _chain_path(base_link, tip, by_child, links, src)
    moving = [j for j in path_joints if j.kind != "fixed"]
    if not moving:
        raise URDFError(f"{src}: no moving joint between {base_link!r} and {tip!r}")
    if tip_link is None:
        _refuse_end_effector_joint(moving[-1], src)
    origins, bodies, frames = _segments(
        base_link, {j.name for j in path_joints}, children, links, src
    )
    chain = tuple(
        ChainJoint(
            j.name,
            j.kind,
            origins[j.name],
            j.axis,
            bodies[j.name],
            j.effort,
            j.velocity,
            j.lower,
            j.upper,
        )
        for j in moving
    )
    return Chain(src, name, base_link, tip, chain, frames[tip][1])


def chain_kinematics(chain: Chain, q: ca.SX):
    """Per moving joint k: (R_k, p_k) of its child frame and its world axis z_k, in SX."""
    R, p, out = ca.SX.eye(3), ca.SX.zeros(3), []
    for k, j in enumerate(chain.joints):
        p = p + ca.mtimes(R, ca.DM(j.origin[:3, 3]))
        R = ca.mtimes(R, ca.DM(j.origin[:3, :3]))
        z = ca.mtimes(R, ca.DM(j.axis))
        if j.kind == "prismatic":
            p = p + z * q[k]
        else:
            R = ca.mtimes(R, axis_rotation(j.axis, q[k]))
        out.append((R, p, z))
    return out


def chain_dynamics(chain: Chain, q: ca.SX, gravity=(0.0, 0.0, -9.81)):
    """(M(q), G(q), tool frame 4x4) of the chain in SX: the sums of the module docstring."""
    n, g = len(chain.joints), ca.DM(np.asarray(gravity, float))
    frames = chain_kinematics(chain, q)
    M, G = ca.SX.zeros(n, n), ca.SX.zeros(n)
    for k, (R, p, _) in enumerate(frames):
        body = chain.joints[k].body
        if body.mass == 0 and not np.any(body.inertia):
            continue
        pc = p + ca.mtimes(R, ca.DM(body.com))
        cols_v, cols_w = [], []
        for j, (_, o, z) in enumerate(frames[: k + 1]):
            if chain.joints[j].kind == "prismatic":
                cols_v.append(z), cols_w.append(ca.SX.zeros(3))
            else:
                cols_v.append(ca.cross(z, pc - o)), cols_w.append(z)
        Jv = ca.horzcat(*cols_v, ca.SX.zeros(3, n - k - 1))
        Jw_local = ca.mtimes(R.T, ca.horzcat(*cols_w, ca.SX.zeros(3, n - k - 1)))
        M += body.mass * ca.mtimes(Jv.T, Jv) + ca.mtimes(
            [Jw_local.T, ca.DM(body.inertia), Jw_local]
        )
        G -= body.mass * ca.mtimes(Jv.T, g)
    R, p, _ = frames[-1]
    tool = p + ca.mtimes(R, ca.DM(chain.tip_frame[:3, 3]))
    R_tool = ca.mtimes(R, ca.DM(chain.tip_frame[:3, :3]))
    return M, G, ca.vertcat(ca.horzcat(R_tool, tool), ca.DM([[0, 0, 0, 1]]))


def _check_inertia(M: ca.Function, chain: Chain) -> None:
    """M must be positive definite (massless links can leave a joint driving nothing)."""
    rng = np.random.default_rng(0)
    for _ in range(3):
        Mv = np.asarray(M(rng.uniform(-np.pi, np.pi, len(chain.joints))))
        w, V = np.linalg.eigh(Mv)
        if w[0] <= 1e-12 * max(w[-1], 1e-300):
            names = [j.name for j, v in zip(chain.joints, np.abs(V[:, 0]), strict=True) if v > 1e-6]
            raise URDFError(
                f"{chain.source}: M(q) is singular (joints {', '.join(names)} "
                "move no inertia): links without <inertial>?"
            )


def joint_limits(chain: Chain) -> JointLimits:
    """The chain joints' ``<limit effort velocity lower upper>`` (absent: NaN / +-inf)."""
    js = chain.joints
    return JointLimits.create(
        [j.name for j in js],
        effort=[j.effort for j in js],
        velocity=[j.velocity for j in js],
        lower=[j.lower for j in js],
        upper=[j.upper for j in js],
        source=chain.source,
    )


def urdf_limits(
    path: str | FsPath,
    base_link: str | None = None,
    tip_link: str | None = None,
    chain: Chain | None = None,
) -> Limits:
    """Torque limits +-effort from the chain joints' ``<limit effort=...>``, and joint
    velocity limits from ``velocity=...`` when every joint gives one (no jerk limits)."""
    chain = chain or parse_urdf(path, base_link, tip_link)
    try:
        return joint_limits(chain).planning_limits(name="urdf effort")
    except ValueError as err:
        raise URDFError(f"{err} (<limit effort=...>)") from err


def load_urdf(
    path: str | FsPath,
    *,
    base_link: str | None = None,
    tip_link: str | None = None,
    gravity=(0.0, 0.0, -9.81),
) -> Robot:
    """A :class:`Robot` from a URDF file (the module docstring says what is read).

    The robot carries ``robot.limits``, the joints' effort, velocity and position limits
    (:func:`joint_limits`); ``robot.limits.planning_limits()`` gives the torque and velocity
    limits to plan with. ``fk`` is the tip link's origin, ``fk_pose`` its frame; ``rnea`` the
    chain's recursive Newton-Euler inverse dynamics (:mod:`spctom_casadi.model.rnea`).
    """
    chain = parse_urdf(path, base_link, tip_link)
    q = ca.SX.sym("q", len(chain.joints))
    M, G, frame = chain_dynamics(chain, q, gravity)
    M, G, frame = ca.cse(M), ca.cse(G), ca.cse(frame)
    tool = frame[:3, 3]
    _check_inertia(ca.Function("M", [q], [M]), chain)
    return Robot(
        name=chain.name,
        n=len(chain.joints),
        mass_matrix=lambda x: ca.substitute(M, q, x),
        gravity=lambda x: ca.substitute(G, q, x),
        fk=lambda x: ca.substitute(tool, q, x),
        fk_pose=lambda x: ca.substitute(frame, q, x),
        joint_names=tuple(j.name for j in chain.joints),
        limits=joint_limits(chain),
        description=f"URDF chain {chain.base} -> {chain.tip}",
        source=chain.source,
        rnea=lambda q, qd, qdd, with_gravity=True: rnea(chain, q, qd, qdd, gravity, with_gravity),
    )
