"""Declarative model files (TOML): robots, paths and limit sets.

Built-in files ship inside the package (``spctom_casadi.models``, the top-level ``models/``
folder) and are found by name; a user's own file is loaded by path. Expressions are parsed by
the whitelisted grammar of :mod:`spctom_casadi.model.expressions`, never ``eval``; every error names
the file and the line.
"""

from __future__ import annotations

import re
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
from spctom_casadi.problem.limits import JOINT_KINDS, Limits

KINDS = ("robots", "paths", "limits")
NONE = "none"  # the explicit "no limit" of an optional limit (TOML has no null)
S_CHECK = np.linspace(0.0, 1.0, 2001)  # where a path's r(s) must be finite (PathDynamics' grid)


def read_text(path: str | FsPath, what: str) -> str:
    """The UTF-8 text of a file; ModelFileError naming the file for one that is not text (a
    binary file given by mistake) or cannot be read."""
    try:
        return FsPath(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise ModelFileError(f"{path}: not a text (UTF-8) {what} (byte {err.start})") from err
    except OSError as err:
        raise ModelFileError(f"{path}: cannot be read ({err.strerror})") from err


class _File:
    """A TOML file's data and text, to name lines in error messages."""

    def __init__(self, kind: str, name_or_path: str | FsPath) -> None:
        self.path = _locate(kind, name_or_path)
        self.text = read_text(self.path, f"TOML {_noun(kind)} file")
        try:
            self.data = tomllib.loads(self.text)
        except tomllib.TOMLDecodeError as err:
            raise ModelFileError(f"{self.path}: {err}") from err

    def line_of(self, snippet: str) -> int | None:
        for i, line in enumerate(self.text.splitlines(), start=1):
            if snippet and snippet in line:
                return i
        return None

    def where(self, key: str) -> str:
        """``file, line k`` of the line that sets ``key`` (``file`` if it is not found)."""
        pattern = re.compile(rf"^\s*{re.escape(key)}\s*=")
        for i, line in enumerate(self.text.splitlines(), start=1):
            if pattern.match(line):
                return f"{self.path}, line {i}"
        return str(self.path)

    def names(self, key: str) -> list[str]:
        """A non-empty list of distinct names (the joints)."""
        value = self.get(key)
        if (
            not isinstance(value, list)
            or not value
            or not all(isinstance(v, str) and v for v in value)
        ):
            raise ModelFileError(
                f"{self.where(key)}: {key} must be a list of names, e.g. "
                f'["waist", "shoulder", "elbow"], got {value!r}'
            )
        if len(set(value)) != len(value):
            raise ModelFileError(f"{self.where(key)}: {key} repeats a name: {value!r}")
        return value

    def table(self, key: str, value, n: int, row: int | None = None) -> list:
        """A list of ``n`` entries (``row``: the row's 4 DH values or n M entries)."""
        if not isinstance(value, list) or len(value) != n:
            what = key if row is None else f"{key} row {row + 1}"
            got = len(value) if isinstance(value, list) else repr(value)
            raise ModelFileError(f"{self.where(key)}: {what} needs {n} entries, got {got}")
        return value

    def numbers(self, key: str, value, n: int | None = None, optional=False) -> np.ndarray:
        """Finite numbers, one per joint: a limit, a friction coefficient."""
        if not isinstance(value, list) or not value:
            raise ModelFileError(
                f"{self.where(key)}: {key} must be a list of numbers, one per joint, got {value!r}"
            )
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ModelFileError(f"{self.where(key)}: {key} entry {v!r} is not a number")
        x = np.asarray(value, float)
        if not np.all(np.isfinite(x)):
            raise ModelFileError(
                f"{self.where(key)}: {key} must be finite, got {value}"
                + (f' (write {key} = "{NONE}" for no limit)' if optional else "")
            )
        if n is not None and x.size != n:
            raise ModelFileError(
                f"{self.where(key)}: {key} has {x.size} entries, the robot has {n} joints"
            )
        return x

    def optional_numbers(self, key: str, value) -> np.ndarray | None:
        """An optional limit: absent or ``"none"`` is no limit."""
        if value is None or (isinstance(value, str) and value.strip().lower() == NONE):
            return None
        return self.numbers(key, value, optional=True)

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
        if isinstance(value, bool):  # TOML true/false are not numbers (Python says 1, 0)
            raise ModelFileError(f"{self.path}: expected a number or expression, got {value!r}")
        if isinstance(value, int | float):
            return ca.SX(float(value))
        if not isinstance(value, str):
            raise ModelFileError(f"{self.path}: expected a number or expression, got {value!r}")
        line = self.line_of(f'"{value}"') or self.line_of(value)  # the quoted text first
        return parse_expression(value, symbols, source=str(self.path), line=line)


def _locate(kind: str, name_or_path: str | FsPath) -> FsPath:
    candidate = FsPath(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        if not candidate.is_file():
            raise ModelFileError(f"no such {_noun(kind)} file: {candidate}")
        return candidate
    builtin = builtin_folder(kind) / f"{name_or_path}.toml"
    if not builtin.is_file():
        raise ModelFileError(
            f"unknown {kind[:-1]} {str(name_or_path)!r}; built-in: {', '.join(builtin_names(kind))}"
            " (or give a path to a .toml file)"
        )
    return FsPath(str(builtin))


def model_file(kind: str, name_or_path: str | FsPath) -> FsPath:
    """The file a built-in name or a path stands for ('robots', 'paths' or 'limits')."""
    return _locate(kind, name_or_path)


def _noun(kind: str) -> str:
    return {"robots": "robot", "paths": "path"}.get(kind, kind)


def builtin_folder(kind: str):
    """The folder of the built-in files of one kind ('robots', 'paths', 'limits').

    Installed, they are the package data ``spctom_casadi.models`` (the top-level ``models/``
    of the repository, shipped inside the package: docs/architecture.md). Imported from a
    source checkout (Python started in the repository's folder, which then shadows an
    installed copy), that package does not exist: the checkout's own ``models/`` is used.
    """
    try:
        return resources.files("spctom_casadi.models") / kind
    except ModuleNotFoundError:
        return FsPath(__file__).resolve().parents[2] / "models" / kind


def builtin_names(kind: str) -> list[str]:
    """Names of the built-in files of one kind ('robots', 'paths', 'limits')."""
    folder = builtin_folder(kind)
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
    _refuse_other_kind(f, "robot", ("torque", "position"))
    joints = f.names("joints")
    n = len(joints)
    q = ca.SX.sym("q", n)
    symbols = {f"q{i + 1}": q[i] for i in range(n)}
    try:
        M = ca.vertcat(
            *[
                ca.horzcat(*[f.expr(e, symbols) for e in f.table("M", row, n, i)])
                for i, row in enumerate(f.table("M", f.get("dynamics", "M"), n))
            ]
        )
        G = ca.vertcat(*[f.expr(e, symbols) for e in f.table("G", f.get("dynamics", "G"), n)])
        dh = [
            DHRow(*[float(f.expr(v, {})) for v in f.table("dh", row, 4, i)])
            for i, row in enumerate(_rows(f, "dh", f.get("kinematics", "dh")))
        ]
    except ExpressionError as err:
        raise ModelFileError(str(err)) from err
    _check_mass_matrix(ca.Function("M", [q], [M]), n, f.path)
    elbow = ElbowIK.from_dh(dh) if f.get("kinematics", "ik", default=None) == "elbow" else None
    return Robot(
        name=f.get("name"),
        n=n,
        mass_matrix=lambda x: ca.substitute(M, q, x),
        gravity=lambda x: ca.substitute(G, q, x),
        fk=lambda x: dh_forward(x, dh),
        elbow=elbow,
        joint_names=joints,
        default_branch=f.get("kinematics", "default_branch", default="up"),
        friction=_friction(f, n),
        limits=_position_limits(f, joints),
        description=f.get("description", default=""),
        source=str(f.path),
    )


def _rows(f: _File, key: str, value) -> list:
    if not isinstance(value, list) or not value:
        raise ModelFileError(f"{f.where(key)}: {key} must be a list of rows, got {value!r}")
    return value


def _friction(f: _File, n: int) -> Friction | None:
    """[friction] coulomb and viscous, n finite non-negative entries each (or no table)."""
    table = f.get("friction", default=None)
    if table is None:
        return None
    if not isinstance(table, dict) or set(table) != {"coulomb", "viscous"}:
        got = sorted(table) if isinstance(table, dict) else repr(table)
        raise ModelFileError(f"{f.path}: [friction] needs coulomb and viscous, got {got}")
    values = {k: f.numbers(k, table[k], n) for k in ("coulomb", "viscous")}
    for k, v in values.items():
        if np.any(v < 0):
            raise ModelFileError(f"{f.where(k)}: friction {k} must be >= 0, got {v.tolist()}")
    return Friction(values["coulomb"], values["viscous"])


def _refuse_other_kind(f: _File, kind: str, foreign: tuple[str, ...]) -> None:
    """A file of another kind (a robot file given as the limits file, ...) said plainly."""
    other = {"joints": "robot", "dynamics": "robot", "torque": "limits", "position": "path"}
    for key in foreign:
        if key in f.data:
            raise ModelFileError(
                f"{f.path}: this is a {other[key]} file (it has {key!r}), not a {kind} file"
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
        # NaN (an expression undefined at this q) is no asymmetry: the path check names it
        if not np.allclose(Mv, Mv.T, atol=1e-12, rtol=0, equal_nan=True):
            i, j = np.unravel_index(np.argmax(np.abs(Mv - Mv.T)), Mv.shape)
            raise ModelFileError(f"{path}: M is not symmetric (M{i + 1}{j + 1} != M{j + 1}{i + 1})")


def load_path(name_or_path: str | FsPath) -> Path:
    """A Cartesian path from a built-in name ('parabolic', 'circular', 'line') or a file."""
    f = _File("paths", name_or_path)
    _refuse_other_kind(f, "path", ("joints", "dynamics", "torque"))
    s = ca.SX.sym("s")
    pos = f.get("position")
    if not isinstance(pos, dict):
        raise ModelFileError(f"{f.where('position')}: [position] must be a table of x, y, z")
    try:
        r = ca.vertcat(
            *[f.expr(pos[k], {"s": s}) if k in pos else _missing(f, k) for k in ("x", "y", "z")]
        )
    except ExpressionError as err:
        raise ModelFileError(str(err)) from err
    _check_finite_path(f, ca.Function("r", [s], [r]))
    return Path(
        f.get("name"),
        lambda x: ca.substitute(r, s, x),
        branch=f.get("branch", default=None),
        description=f.get("description", default=""),
        source=str(f.path),
    )


def _check_finite_path(f: _File, r: ca.Function) -> None:
    """r(s) must be a number on all of [0, 1] (``log(s)`` at s = 0 is not), checked on a grid
    before any IK or dynamics is derived from it."""
    values = np.asarray(r.map(S_CHECK.size)(S_CHECK))
    bad = np.flatnonzero(~np.all(np.isfinite(values), axis=0))
    if bad.size:
        k = int(bad[0])
        axis = "xyz"[int(np.flatnonzero(~np.isfinite(values[:, k]))[0])]
        line = f.line_of(str(f.get("position")[axis]))
        raise ModelFileError(
            f"{f.path}{'' if line is None else f', line {line}'}: {axis}(s) is not a finite "
            f"number at s = {S_CHECK[k]:.4f} ({values[:, k].tolist()}); a path must be "
            "defined on all of [0, 1]"
        )


def _missing(f: _File, key: str):
    raise ModelFileError(f"{f.path}: [position] needs x, y and z (missing {key!r})")


def path_robot(name_or_path: str | FsPath) -> str | None:
    """The robot a path file names as its own (the CLI default), if any."""
    f = _File("paths", name_or_path)
    robot = f.get("robot", default=None)
    if robot is None:
        return None
    if not isinstance(robot, str):
        raise ModelFileError(f"{f.where('robot')}: robot must be a name, got {robot!r}")
    try:
        _locate("robots", robot)
    except ModelFileError as err:
        raise ModelFileError(f"{f.where('robot')}: {err}") from err
    return robot


def load_limits(robot_or_path: str | FsPath, set_name: str | None = None) -> Limits:
    """The named limit set ('medium', 'high', 'low', ...) of a robot's limits file.

    Without ``set_name`` the torque limits alone are returned (what the PCTOM uses). The
    optional top-level keys ``velocity``, ``acceleration`` and ``joint_jerk`` (per joint,
    symmetric; the ``file_key`` of each joint kind in limits.KINDS) apply to every set.
    """
    f = _File("limits", robot_or_path)
    _refuse_other_kind(f, "limits", ("joints", "dynamics", "position"))
    torque = f.numbers("torque", f.get("torque"))
    tmin = _optional_min(f, "torque_min", f.get("torque_min", default=None), torque)
    sets = _limit_sets(f)
    src = str(f.path)
    if set_name is not None and set_name not in sets:
        raise ModelFileError(f"{src}: no limit set {set_name!r}; sets: {', '.join(sets)}")
    joint = {
        k.fields[0]: f.optional_numbers(k.file_key, f.get(k.file_key, default=None))
        for k in JOINT_KINDS
    }
    jmin, jerk = (None, None) if set_name is None else _jerk_set(f, sets, set_name)
    try:
        if jerk is None:
            return Limits(tmin, torque, name=set_name or "torque", **joint).validated(src)
        return Limits(tmin, torque, jmin, jerk, set_name, **joint).validated(
            f"{src}, set {set_name!r}"
        )
    except ValueError as err:  # one error type for every bad file, as for robots and paths
        raise ModelFileError(str(err)) from err


def _jerk_set(f: _File, sets: dict, name: str) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(jerk_min, jerk_max) of one named set; (None, None) for a set = "none"."""
    jerk = f.optional_numbers(name, sets[name])
    if jerk is None:
        return None, None
    mins = f.get("jerk_min", default={})
    if not isinstance(mins, dict):
        raise ModelFileError(f"{f.where('jerk_min')}: jerk_min must be a table of named sets")
    return _optional_min(f, name, mins.get(name), jerk), jerk


def _optional_min(f: _File, key: str, value, maximum: np.ndarray) -> np.ndarray:
    """A min limit: given, or -max (symmetric limits)."""
    return -maximum if value is None else f.numbers(key, value)


def _limit_sets(f: _File) -> dict:
    """[jerk]: named sets, each a list of torque-rate limits or "none" (torque only)."""
    sets = f.get("jerk", default={})
    if not isinstance(sets, dict):
        raise ModelFileError(
            f"{f.where('jerk')}: jerk must be a table of named sets ([jerk] then "
            f"medium = [500, 500, 100]), got {sets!r}"
        )
    return sets


def limit_set_names(robot_or_path: str | FsPath) -> list[str]:
    return list(_limit_sets(_File("limits", robot_or_path)))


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
    [m/s] bounds the speed of the tool point, ``tool_acceleration`` [m/s^2] its acceleration
    along each axis of the base frame. An unknown joint name or key is an error naming
    the file and the line.
    """
    f = _File("limits", path)
    tool = ("tool_speed", "tool_acceleration")
    unknown_top = set(f.data) - {"name", "description", "default", "joints", *tool}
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
    for key in tool:  # Limits.with_tool_speed, with_tool_acceleration
        value = f.get(key, default=None)
        if value is None:
            continue
        try:
            limits = getattr(limits, f"with_{key}")(value)
        except (TypeError, ValueError) as err:
            raise ModelFileError(f"{f.path}, line {f.line_of(key)}: {err}") from err
    return limits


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

    A joint path made from the file names the file as its ``source`` (its errors along s,
    e.g. a joint leaving its position limits, name the file).
    """
    path = _robot_path(name_or_path, robot)
    if getattr(path, "source", None) == "<python>":
        path.source = str(model_file("paths", name_or_path))
    return path


def _robot_path(name_or_path: str | FsPath, robot: Robot):
    from spctom_casadi.model.joint_path import numerical_ik_path, waypoint_path

    f = _File("paths", name_or_path)
    joints = f.get("joints", default=None)
    if isinstance(joints, dict):  # a path's [joints] table; a robot file's joints is a list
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
