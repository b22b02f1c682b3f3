"""Declarative model files (TOML): robots, paths and limit sets.

Built-in files ship inside the package (``spctom_casadi.models``, the top-level ``models/``
folder) and are found by name; a user's own file is loaded by path. Expressions are parsed by
the whitelisted grammar of :mod:`spctom_casadi.model.expressions`, never ``eval``; every error names
the file and the line.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path as FsPath

import casadi as ca
import numpy as np

from spctom_casadi.errors import ModelFileError
from spctom_casadi.model.expressions import ExpressionError, parse_expression
from spctom_casadi.model.joint_limits import JointLimits
from spctom_casadi.model.kinematics import DHRow, ElbowIK, dh_forward
from spctom_casadi.model.path import Path
from spctom_casadi.model.robot import Friction, Robot
from spctom_casadi.model.urdf import load_urdf
from spctom_casadi.problem.limits import Limits

KINDS = ("robots", "paths", "limits")


class _File:
    """A TOML file's data and text, to name lines in error messages."""

    def __init__(self, kind: str, name_or_path: str | FsPath) -> None:
        self.path = _locate(kind, name_or_path)
        self.text = self.path.read_text()
        try:
            self.data = tomllib.loads(self.text)
        except tomllib.TOMLDecodeError as err:
            raise ModelFileError(f"{self.path}: {err}") from err

    def line_of(self, snippet: str) -> int | None:
        for i, line in enumerate(self.text.splitlines(), start=1):
            if snippet and snippet in line:
                return i
        return None

    def get(self, *keys: str, default=...):
        node = self.data
        for k in keys:
            if not isinstance(node, dict) or k not in node:
                if default is not ...:
                    return default
                raise ModelFileError(f"{self.path}: missing key {'.'.join(keys)!r}")
            node = node[k]
        return node

    def expr(self, value, symbols: dict):
        if isinstance(value, int | float):
            return ca.SX(float(value))
        if not isinstance(value, str):
            raise ModelFileError(f"{self.path}: expected a number or expression, got {value!r}")
        return parse_expression(value, symbols, source=str(self.path), line=self.line_of(value))


def _locate(kind: str, name_or_path: str | FsPath) -> FsPath:
    candidate = FsPath(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        if not candidate.is_file():
            raise ModelFileError(f"no such {kind[:-1]} file: {candidate}")
        return candidate
    builtin = resources.files("spctom_casadi.models") / kind / f"{name_or_path}.toml"
    if not builtin.is_file():
        raise ModelFileError(
            f"unknown {kind[:-1]} {str(name_or_path)!r}; built-in: {', '.join(builtin_names(kind))}"
            " (or give a path to a .toml file)"
        )
    return FsPath(str(builtin))


def builtin_names(kind: str) -> list[str]:
    """Names of the built-in files of one kind ('robots', 'paths', 'limits')."""
    folder = resources.files("spctom_casadi.models") / kind
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_robot(name_or_path: str | FsPath, tip_link: str | None = None) -> Robot:
    """A robot from a built-in name ('elbow', 'scorbot'), a TOML file or a URDF file.

    ``tip_link``: the URDF link that is the tool (default: see
    :mod:`spctom_casadi.model.urdf`); a TOML robot's tool is its DH chain's end.
    """
    if FsPath(name_or_path).suffix == ".urdf":
        return load_urdf(name_or_path, tip_link=tip_link)
    if tip_link is not None:
        raise ModelFileError(f"{name_or_path}: tip_link is for URDF robots only")
    f = _File("robots", name_or_path)
    joints = list(f.get("joints"))
    n = len(joints)
    q = ca.SX.sym("q", n)
    symbols = {f"q{i + 1}": q[i] for i in range(n)}
    try:
        M = ca.vertcat(
            *[ca.horzcat(*[f.expr(e, symbols) for e in row]) for row in f.get("dynamics", "M")]
        )
        G = ca.vertcat(*[f.expr(e, symbols) for e in f.get("dynamics", "G")])
        dh = [DHRow(*[float(f.expr(v, {})) for v in row]) for row in f.get("kinematics", "dh")]
    except (ExpressionError, TypeError) as err:
        raise ModelFileError(str(err)) from err
    _check_mass_matrix(ca.Function("M", [q], [M]), n, f.path)
    elbow = ElbowIK.from_dh(dh) if f.get("kinematics", "ik", default=None) == "elbow" else None
    fric = f.get("friction", default=None)
    return Robot(
        name=f.get("name"),
        n=n,
        mass_matrix=lambda x: ca.substitute(M, q, x),
        gravity=lambda x: ca.substitute(G, q, x),
        fk=lambda x: dh_forward(x, dh),
        elbow=elbow,
        joint_names=joints,
        default_branch=f.get("kinematics", "default_branch", default="up"),
        friction=None
        if fric is None
        else Friction(np.asarray(fric["coulomb"], float), np.asarray(fric["viscous"], float)),
        limits=_position_limits(f, joints),
        description=f.get("description", default=""),
        source=str(f.path),
    )


def _position_limits(f: _File, joints: list[str]) -> JointLimits | None:
    """``[limits] position = [[lower, upper], ...]`` per joint, optional."""
    rows = f.get("limits", "position", default=None)
    if rows is None:
        return None
    where = f"{f.path}, line {f.line_of('position')}: [limits] position"
    try:
        pairs = np.asarray(rows, float)
    except (TypeError, ValueError) as err:
        raise ModelFileError(f"{where}: expected [[lower, upper], ...] numbers") from err
    if pairs.shape != (len(joints), 2):
        raise ModelFileError(
            f"{where}: needs one [lower, upper] pair per joint ({len(joints)}), got shape "
            f"{pairs.shape}"
        )
    try:
        return JointLimits.create(joints, lower=pairs[:, 0], upper=pairs[:, 1], source=where)
    except ValueError as err:
        raise ModelFileError(str(err)) from err


def _check_mass_matrix(M: ca.Function, n: int, path: FsPath) -> None:
    """M must be symmetric (a misplaced entry is the commonest typo)."""
    rng = np.random.default_rng(0)
    for _ in range(5):
        Mv = np.asarray(M(rng.uniform(-np.pi, np.pi, n)))
        if not np.allclose(Mv, Mv.T, atol=1e-12, rtol=0):
            i, j = np.unravel_index(np.argmax(np.abs(Mv - Mv.T)), Mv.shape)
            raise ModelFileError(f"{path}: M is not symmetric (M{i + 1}{j + 1} != M{j + 1}{i + 1})")


def load_path(name_or_path: str | FsPath) -> Path:
    """A Cartesian path from a built-in name ('parabolic', 'circular', 'line') or a file."""
    f = _File("paths", name_or_path)
    s = ca.SX.sym("s")
    pos = f.get("position")
    try:
        r = ca.vertcat(
            *[f.expr(pos[k], {"s": s}) if k in pos else _missing(f, k) for k in ("x", "y", "z")]
        )
    except ExpressionError as err:
        raise ModelFileError(str(err)) from err
    return Path(
        f.get("name"),
        lambda x: ca.substitute(r, s, x),
        branch=f.get("branch", default=None),
        description=f.get("description", default=""),
        source=str(f.path),
    )


def _missing(f: _File, key: str):
    raise ModelFileError(f"{f.path}: [position] needs x, y and z (missing {key!r})")


def path_robot(name_or_path: str | FsPath) -> str | None:
    """The robot a path file names as its own (the CLI default), if any."""
    return _File("paths", name_or_path).get("robot", default=None)


def load_limits(robot_or_path: str | FsPath, set_name: str | None = None) -> Limits:
    """The named limit set ('medium', 'high', 'low', ...) of a robot's limits file.

    Without ``set_name`` the torque limits alone are returned (what the PCTOM uses). The
    optional top-level keys ``velocity``, ``acceleration`` and ``joint_jerk`` (per joint,
    symmetric) apply to every set.
    """
    f = _File("limits", robot_or_path)
    torque = np.asarray(f.get("torque"), float)
    tmin = np.asarray(f.get("torque_min", default=-torque), float)
    sets = f.get("jerk", default={})
    src = str(f.path)
    if set_name is not None and set_name not in sets:
        raise ModelFileError(f"{src}: no limit set {set_name!r}; sets: {', '.join(sets)}")
    joint = {
        k: None if f.get(key, default=None) is None else np.asarray(f.get(key), float)
        for k, key in (
            ("velocity_max", "velocity"),
            ("acceleration_max", "acceleration"),
            ("joint_jerk_max", "joint_jerk"),
        )
    }
    try:
        if set_name is None:
            return Limits(tmin, torque, name="torque", **joint).validated(src)
        jerk = np.asarray(sets[set_name], float)
        jmin = np.asarray(f.get("jerk_min", set_name, default=-jerk), float)
        return Limits(tmin, torque, jmin, jerk, set_name, **joint).validated(
            f"{src}, set {set_name!r}"
        )
    except ValueError as err:  # one error type for every bad file, as for robots and paths
        raise ModelFileError(str(err)) from err


def limit_set_names(robot_or_path: str | FsPath) -> list[str]:
    return list(_File("limits", robot_or_path).get("jerk", default={}))


# --- limits files keyed by joint name (issue 14) ---------------------------------------------

JOINT_LIMIT_KEYS = {  # key: (Limits field it sets, the model's default or None)
    "torque": ("torque", "effort"),
    "torque_rate": ("jerk", None),
    "velocity": ("velocity", "velocity"),
    "acceleration": ("acceleration", None),
    "jerk": ("joint_jerk", None),
}


def load_joint_limits(path: str | FsPath, robot: Robot) -> Limits:
    """Planning limits from a TOML file keyed by the robot's joint names (docs/own_robot.md).

    ``[joints.NAME]`` tables (and an optional ``[default]`` table for every joint) give
    ``torque`` [N m], ``torque_rate`` [N m/s], ``velocity`` [rad/s], ``acceleration``
    [rad/s^2] and ``jerk`` [rad/s^3], all symmetric (|x| <= value). A missing ``torque`` or
    ``velocity`` is the model's (a URDF's effort and velocity, ``robot.limits``); the others
    have no default: give them for every joint or for none. A top-level ``tool_speed``
    [m/s] bounds the speed of the tool point. An unknown joint name or key is an error naming
    the file and the line.
    """
    f = _File("limits", path)
    unknown_top = set(f.data) - {"name", "description", "default", "joints", "tool_speed"}
    if unknown_top:
        raise ModelFileError(f"{f.path}: unknown key {sorted(unknown_top)[0]!r}")
    default = _joint_limit_table(f, f.get("default", default={}), "[default]")
    tables = f.get("joints", default={})
    names = list(robot.joint_names)
    unknown = [j for j in tables if j not in names]
    if unknown:
        raise ModelFileError(
            f"{f.path}, line {f.line_of(unknown[0])}: no joint {unknown[0]!r} in robot "
            f"{robot.name!r} (joints: {', '.join(names)})"
        )
    per_joint = [
        {**default, **_joint_limit_table(f, tables.get(j, {}), f"[joints.{j}]")} for j in names
    ]
    values = {key: _joint_limit_column(f, key, per_joint, robot) for key in JOINT_LIMIT_KEYS}
    if values["torque"] is None:
        raise ModelFileError(f"{f.path}: torque limits are needed for every joint")
    try:
        limits = Limits.symmetric(
            values["torque"],
            values["torque_rate"],
            name=f.get("name", default=f.path.stem),
            source=str(f.path),
        ).with_joint_limits(values["velocity"], values["acceleration"], values["jerk"])
    except ValueError as err:
        raise ModelFileError(str(err)) from err
    speed = f.get("tool_speed", default=None)
    if speed is None:
        return limits
    try:
        return limits.with_tool_speed(speed)
    except (TypeError, ValueError) as err:
        raise ModelFileError(f"{f.path}, line {f.line_of('tool_speed')}: {err}") from err


def _joint_limit_table(f: _File, table, where: str) -> dict:
    if not isinstance(table, dict):
        raise ModelFileError(f"{f.path}: {where} must be a table")
    bad = [k for k in table if k not in JOINT_LIMIT_KEYS]
    if bad:
        raise ModelFileError(
            f"{f.path}, line {f.line_of(bad[0])}: {where}: unknown key {bad[0]!r} (keys: "
            f"{', '.join(JOINT_LIMIT_KEYS)})"
        )
    for k, v in table.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
            raise ModelFileError(
                f"{f.path}, line {f.line_of(k)}: {where} {k} must be a positive number, got {v!r}"
            )
    return {k: float(v) for k, v in table.items()}


def _joint_limit_column(f: _File, key: str, per_joint: list[dict], robot: Robot):
    """One limit for every joint: the file's, else the model's default, else all absent."""
    model = JOINT_LIMIT_KEYS[key][1]
    fallback = (
        getattr(robot.limits, model) if model and robot.limits is not None else [np.nan] * robot.n
    )
    column = [d.get(key, fb) for d, fb in zip(per_joint, fallback, strict=True)]
    given = [np.isfinite(v) and v > 0 for v in column]
    if not any(given) and not any(key in d for d in per_joint):
        return None
    if not all(given):
        j = robot.joint_names[given.index(False)]
        source = "" if model is None else f" and {robot.source} gives no {model} limit"
        raise ModelFileError(
            f"{f.path}: joint {j!r} has no {key} limit (the file gives it for other joints"
            f"{source}): give it for every joint, or in [default]"
        )
    return np.asarray(column, float)


def load_robot_path(name_or_path: str | FsPath, robot: Robot):
    """The path of a path file for ``robot``: a Path, or a JointPath where the file or the
    robot needs one (docs/own_robot.md).

    - ``[joints] waypoints = [[...], ...]`` (optional ``degree``, ``within_limits = true``
      to keep the spline inside ``robot.limits``): :func:`~.joint_path.waypoint_path`;
    - ``[position]`` for a robot without closed-form IK (a URDF arm): the numerical IK
      (:func:`~.joint_path.numerical_ik_path`) from ``[ik] q_start = [...]``; with
      ``[orientation]`` (and ``[tool]``) a pose path, :func:`~.pose_path.pose_ik_path`;
    - ``[position]`` otherwise: :func:`load_path`.
    """
    from spctom_casadi.model.joint_path import numerical_ik_path, waypoint_path

    f = _File("paths", name_or_path)
    joints = f.get("joints", default=None)
    if joints is not None:
        try:
            return waypoint_path(
                f.get("name"),
                joints["waypoints"],
                degree=joints.get("degree", 5),
                description=f.get("description", default=""),
                position_limits=robot.limits if joints.get("within_limits", False) else None,
            )
        except (KeyError, ValueError) as err:
            raise ModelFileError(f"{f.path}: [joints]: {err}") from err
    path = load_path(name_or_path)
    orientation = f.get("orientation", default=None)
    if robot.has_ik and orientation is None:
        return path
    q_start = f.get("ik", "q_start", default=None)
    if q_start is None:
        raise ModelFileError(
            f"{f.path}: robot {robot.name!r} has no closed-form IK: give [ik] q_start = [...] "
            f"({robot.n} joint values near the start pose) for the numerical IK"
        )
    if orientation is None:
        return numerical_ik_path(robot, path, q_start)
    return _pose_ik(f, path, orientation, robot, q_start)


def _pose_ik(f: _File, position: Path, orientation, robot: Robot, q_start):
    """``[orientation]`` (``rpy`` or ``matrix``, or ``keys = [{s, rpy or matrix}, ...]``)
    and ``[tool]`` (``xyz``, ``rpy``: the tool frame in the tip frame) of a pose path file."""
    from spctom_casadi.model.pose_path import (
        PosePath,
        constant_orientation,
        key_orientations,
        pose_ik_path,
        tool_offset,
    )

    def rotation(table: dict, where: str):
        for key in ("rpy", "matrix"):
            if key in table:
                return table[key]
        raise ModelFileError(f"{f.path}: {where} needs rpy = [r, p, y] or matrix = [[...]]")

    try:
        if "keys" in orientation:
            keys = orientation["keys"]
            R = key_orientations(
                [k.get("s") for k in keys], [rotation(k, "[[orientation.keys]]") for k in keys]
            )
        else:
            R = constant_orientation(rotation(orientation, "[orientation]"))
        tool = f.get("tool", default={})
        offset = tool_offset(tool.get("xyz", (0, 0, 0)), tool.get("rpy", (0, 0, 0)))
    except (TypeError, ValueError, AttributeError) as err:
        raise ModelFileError(f"{f.path}: [orientation]/[tool]: {err}") from err
    pose = PosePath(position.name, position, R, offset, position.description, str(f.path))
    return pose_ik_path(robot, pose, q_start)
