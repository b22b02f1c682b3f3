"""One planning problem, solved and certified: the work of ``spctom solve`` and of every batch
job (one code path for both, so a batch result is the result of the same command).

A :class:`Problem` names its inputs the way the command line and the job files do (a robot, a
URDF tip link, a path file or joint waypoints, a limits file and set, a jerk scale);
:func:`solve_problem` runs the dispatch :func:`spctom_casadi.solvers.solve`, whose every
solver certifies its result by the dense check before returning it, and turns a
:class:`~spctom_casadi.errors.PlanningError` into an :class:`Outcome` with its status.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from spctom_casadi import solvers
from spctom_casadi.errors import ModelFileError, PlanningError
from spctom_casadi.model import files
from spctom_casadi.model.joint_path import waypoint_path
from spctom_casadi.model.robot import Robot
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import Limits
from spctom_casadi.trajectory import Trajectory

DEFAULT_ROBOT, DEFAULT_LIMITS = "elbow", "medium"


@dataclass(frozen=True)
class Problem:
    """What to plan, by name: built-in names or file paths, as ``spctom solve`` takes them.

    ``robot``: a built-in name, a robot .toml or a .urdf (default: the robot the path file
    names, else the elbow); ``tip``: the URDF tip link; ``path`` (a built-in name or a path
    file: Cartesian, joint waypoints, numerical or pose IK,
    :func:`~spctom_casadi.model.files.load_robot_path`) or ``waypoints`` (joint rows, a C^4
    quintic spline through them, :func:`~spctom_casadi.model.joint_path.waypoint_path`);
    ``limits_file`` and its set ``limits`` (a TOML robot: default its built-in file, set
    medium; a URDF robot: a file keyed by joint name, default the URDF's own effort and
    velocity limits, no sets); ``tool_speed`` [m/s] and ``tool_acceleration`` [m/s^2, per
    axis] add limits on the tool point's motion; ``jerk_scale``
    multiplies the torque-rate limits (:meth:`Limits.scale_jerk`);
    ``check_position_limits``: refuse a path that leaves the joint position limits.
    """

    path: str | None = "parabolic"
    robot: str | None = None
    tip: str | None = None
    waypoints: tuple[tuple[float, ...], ...] | None = None
    branch: str | None = None
    plan_friction: bool = False
    limits: str | None = None
    limits_file: str | None = None
    jerk_scale: float = 1.0
    tool_speed: float | None = None
    tool_acceleration: float | None = None
    check_position_limits: bool = True
    name: str = ""  # the joint path's name when built from waypoints

    def __post_init__(self) -> None:
        if (self.path is None) == (self.waypoints is None):
            raise ValueError(f"problem {self.name!r}: give a path or waypoints (exactly one)")
        if self.tip is not None and not self.is_urdf:
            raise ValueError(f"problem {self.name!r}: tip applies to URDF robots only")
        if not self.jerk_scale > 0:
            raise ValueError(f"problem {self.name!r}: jerk_scale must be > 0")

    @property
    def robot_name(self) -> str:
        if self.robot:
            return self.robot
        return (files.path_robot(self.path) if self.path else None) or DEFAULT_ROBOT

    @property
    def waypoints_name(self) -> str:
        """The name of the path through ``waypoints``: by its content, not the job's, since
        jobs with the same waypoints share one built model (and so its path's name)."""
        try:
            rows = np.asarray(self.waypoints, float)
        except (TypeError, ValueError):  # ragged or not numbers: waypoint_path says which
            return "waypoints"
        if rows.ndim != 2:
            return "waypoints"
        digest = hashlib.sha256(rows.tobytes()).hexdigest()[:8]
        return f"waypoints {rows.shape[0]}x{rows.shape[1]} #{digest}"

    @property
    def is_urdf(self) -> bool:
        return FsPath(self.robot or "").suffix == ".urdf"

    def model_key(self) -> tuple:
        """What the built PathDynamics depends on (jobs with one key can share it); the
        fields as given, so that no file is read."""
        return (self.robot, self.tip, self.path, self.waypoints, self.branch,
                self.plan_friction, self.check_position_limits)  # fmt: skip

    def load_robot(self) -> Robot:
        return files.load_robot(self.robot_name, tip_link=self.tip)

    def dynamics(self, robot: Robot | None = None, compile="auto") -> PathDynamics:
        robot = robot or self.load_robot()
        if self.waypoints is not None:
            path = waypoint_path(self.waypoints_name, self.waypoints)
        else:
            path = files.load_robot_path(self.path, robot)
        return PathDynamics(
            robot,
            path,
            branch=self.branch,
            plan_friction=self.plan_friction,
            check_position_limits=self.check_position_limits,
            compile=compile,
        )

    def limits_for(self, robot: Robot | PathDynamics) -> Limits:
        """The limits, read and checked against the robot (a PathDynamics: its robot), with
        the tool-speed limit and the jerk scale applied."""
        robot = getattr(robot, "robot", robot)
        limits = self._urdf_limits(robot) if self.is_urdf else self._file_limits(robot)
        if self.tool_speed is not None:
            limits = limits.with_tool_speed(self.tool_speed)
        if self.tool_acceleration is not None:
            limits = limits.with_tool_acceleration(self.tool_acceleration)
        return limits.scale_jerk(self.jerk_scale) if self.jerk_scale != 1.0 else limits

    def _urdf_limits(self, robot: Robot) -> Limits:
        """A joint-name limits file, else the URDF's own effort and velocity limits."""
        if self.limits:
            raise ModelFileError(
                f"limits {self.limits!r}: limit sets are for TOML robots; a URDF robot takes "
                "a limits file keyed by joint name (docs/own_robot.md)"
            )
        if self.limits_file:
            return files.load_joint_limits(self.limits_file, robot)
        return robot.limits.planning_limits(name="urdf")

    def _file_limits(self, robot: Robot) -> Limits:
        """The limits file (default the built-in robot's; a robot file holds none)."""
        source = self.limits_file
        if source is None:
            name = self.robot_name
            if FsPath(name).suffix == ".toml" or FsPath(name).exists():
                raise ModelFileError(
                    f"{name}: a robot file holds no limits; give them with --limits-file "
                    "(a batch job: limits_file; a copy of models/limits/elbow.toml)"
                )
            source = name
        limits = files.load_limits(source, self.limits or DEFAULT_LIMITS)
        try:
            limits.check_robot(robot.n)
        except ValueError as err:
            raise ModelFileError(f"{files.model_file('limits', source)}: {err}") from err
        return limits

    def sources(self) -> dict[str, str]:
        """The text of every file the problem reads (what a changed input changes)."""
        out = {"robot": _text("robots", self.robot_name)}
        if self.path is not None:
            out["path"] = _text("paths", self.path)
        if self.limits_file is not None or not self.is_urdf:
            out["limits"] = _text("limits", self.limits_file or self.robot_name)
        return out


def _text(kind: str, name_or_path: str) -> str:
    if FsPath(name_or_path).suffix == ".urdf":
        if not FsPath(name_or_path).is_file():
            raise ModelFileError(f"no such URDF file: {name_or_path}")
        return files.read_text(name_or_path, "URDF file")
    return files.model_file(kind, name_or_path).read_text()  # the loaders' own lookup


@dataclass
class Outcome:
    """A certified trajectory, or the status and message of a solve that gave none."""

    status: str
    message: str
    seconds: float
    trajectory: Trajectory | None = None

    @property
    def ok(self) -> bool:
        return self.trajectory is not None


def solve_problem(
    dyn: PathDynamics, limits: Limits, method: str, options: dict | None = None
) -> Outcome:
    """The one solve of ``spctom solve`` and of a batch job: the dispatch
    :func:`spctom_casadi.solvers.solve` (certified result or PlanningError), timed."""
    t0 = time.perf_counter()
    try:
        traj = solvers.solve(method, dyn, limits, **(options or {}))
    except PlanningError as err:
        return Outcome(str(err.status), err.message, time.perf_counter() - t0)
    seconds = time.perf_counter() - t0
    traj.info.wall_seconds = seconds
    return Outcome(str(traj.status), "", seconds, traj)


def failure_report(dyn: PathDynamics, limits: Limits, method: str, outcome: Outcome) -> dict:
    """The JSON report of a solve that gave no plan (``spctom solve --json``)."""
    return {
        "robot": dyn.robot.name,
        "path": dyn.path.name,
        "limits": limits.name,
        "method": method,
        "status": outcome.status,
        "message": outcome.message,
    }
