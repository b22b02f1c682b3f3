"""Plain retiming (issue 14): a joint path through waypoints, joint velocity / acceleration /
jerk limits, no robot model; the same solvers and the same certificate as every plan.

Decision: the time law of a kinematic problem is the one of a robot with identity dynamics,
M(q) = I and G = 0. Then the path coefficients (2.37-2.41) are A = q', B = q'', Cg = 0 and
a = q', b = 3 q'', c = q''', d = 0, so that the "torque" ``A sdd + B sd^2`` *is* the joint
acceleration ``q' sdd + q'' sd^2`` and the "torque rate" is the joint jerk (the corrected
2.25) exactly. The acceleration limits are therefore given as the torque rows and the jerk
limits as the torque-rate rows: no inert rows, no duplicated ones, and the certificate's
``torque`` / ``torque_rate`` ratios are the acceleration / jerk ratios (the Trajectory's
``info.kinematic`` says so; the CLI prints them under those names).

Fixed duration: for kinematic limits, time scaling is exact: if s(t) keeps |qd| <= v,
|qdd| <= a, |qddd| <= j, then s(alpha t) keeps alpha v, alpha^2 a, alpha^3 j. So the motion of
duration D >= T_min is the time-optimal one slowed by alpha = T_min / D: of all motions along
the path lasting D, it needs the smallest uniform fraction of the limits (velocity alpha,
acceleration alpha^2, jerk alpha^3; any motion needing less would, sped up, beat T_min).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np

from spctom_casadi import solvers
from spctom_casadi.errors import PlanningError
from spctom_casadi.model import files
from spctom_casadi.model.joint_path import JointPath, waypoint_path
from spctom_casadi.model.robot import Robot
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import Limits
from spctom_casadi.trajectory import Trajectory

KINEMATIC = "kinematic: torque = joint acceleration, torque rate = joint jerk (M = I, G = 0)"


@dataclass
class RetimeInfo:
    """The diagnostics of a retiming: the solver's own (``solver``), what the ratios mean
    (``kinematic``), and the time scale of a fixed duration (1: the time-optimal law)."""

    solver: Any
    optimal_time: float
    kinematic: str = KINEMATIC
    time_scale: float = 1.0


def kinematic_robot(n: int, joint_names: Sequence[str] = ()) -> Robot:
    """The identity-dynamics robot of n joints: M = I, G = 0 (the module docstring)."""
    return Robot(
        name="kinematic",
        n=n,
        mass_matrix=lambda q: ca.SX.eye(n),
        gravity=lambda q: ca.SX.zeros(n),
        joint_names=tuple(joint_names),
        description="identity dynamics for plain retiming",
    )


def kinematic_words(message: str) -> str:
    """A solver's message about the kinematic robot with its rows' real names: its "torque"
    is the joint acceleration, its "torque rate" the joint jerk."""
    message = re.sub(r"\btorque[_ ]rate\b", "joint jerk", message)
    return re.sub(r"\btorque\b", "joint acceleration", message)


def kinematic_limits(n: int, velocity=None, acceleration=None, jerk=None) -> Limits:
    """Symmetric joint limits (scalars or n-vectors) as the kinematic robot's rows."""
    if acceleration is None:
        raise ValueError("retiming needs joint acceleration limits (--acceleration)")
    acc = _per_joint(acceleration, n, "acceleration")
    jrk = None if jerk is None else _per_joint(jerk, n, "jerk")
    name = "kinematic v/a" + ("/j" if jerk is not None else "")
    limits = Limits.symmetric(acc, jrk, name=name, source="retime limits")
    if velocity is None:
        return limits
    return limits.with_joint_limits(velocity=_per_joint(velocity, n, "velocity"))


def _per_joint(value, n: int, what: str) -> np.ndarray:
    """One limit for every joint or one per joint, each positive and finite; ValueError
    naming the limit (the kinematic robot's rows call acceleration "torque")."""
    try:
        v = np.asarray(value, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"retime: the {what} limit must be numbers, got {value!r}") from None
    if v.size not in (1, n):
        raise ValueError(
            f"retime: the {what} limit has {v.size} values: give one for every joint or one "
            f"per joint ({n})"
        )
    if not np.all(np.isfinite(v) & (v > 0)):
        raise ValueError(f"retime: the {what} limit must be positive and finite, got {v.tolist()}")
    return np.broadcast_to(v, (n,)).copy()


def retime(
    path,
    *,
    velocity=None,
    acceleration=None,
    jerk=None,
    duration: float | None = None,
    method: str | None = None,
    joint_names: Sequence[str] = (),
    position_limits=None,
    name: str = "retime",
    **options,
) -> Trajectory:
    """A certified time law along a joint path: waypoints (m, n) or a JointPath.

    Waypoints go through :func:`~spctom_casadi.model.joint_path.waypoint_path` (the natural
    quintic spline; ``position_limits`` = (lower, upper) keeps it inside them). Limits are
    symmetric, scalars or per joint: ``acceleration`` is needed, ``velocity`` and ``jerk``
    are optional. ``method``: ``"ipopt"`` (the default with jerk limits: the smooth
    time-optimal law) or ``"pctom"`` (the default without: time-optimal, bang-bang).
    ``duration``: a motion of exactly that time, the time-optimal one slowed uniformly (the
    module docstring); ValueError if it is shorter than the time-optimal motion.
    ``name``: the path's, in its messages (the CLI's: the waypoints file). ``options`` go to
    the solver (e.g. ``intervals=400``).
    """
    if isinstance(path, JointPath):
        joint_path, n = path, int(path.q(ca.SX.sym("s")).numel())
    else:
        q = np.asarray(path, float)
        joint_path = waypoint_path(name, q, position_limits=position_limits)
        n = q.shape[1] if q.ndim == 2 else 0
    dyn = PathDynamics(kinematic_robot(n, joint_names), joint_path)
    limits = kinematic_limits(n, velocity, acceleration, jerk)
    method = method or ("ipopt" if jerk is not None else "pctom")
    if method == "pctom" and jerk is not None:  # a limit given is a limit kept
        raise ValueError(
            "retime: the PCTOM keeps no jerk limit (its acceleration is bang-bang): drop the "
            "jerk limit (--jerk), or plan with method 'ipopt' (--method ipopt, the default "
            "with --jerk)"
        )
    try:
        traj = solvers.solve(method, dyn, limits, **options)
    except PlanningError as err:  # in the kinematic robot's words (the module docstring)
        words = kinematic_words(err.message)
        raise PlanningError(err.status, words, err.info, err.trajectory) from err
    traj.info = RetimeInfo(traj.info, traj.motion_time)
    return traj if duration is None else slowed_to(traj, duration)


def slowed_to(traj: Trajectory, duration: float) -> Trajectory:
    """``traj`` time-scaled to last ``duration`` (kinematic limits only: see the module
    docstring), certified again against the same limits."""
    T = traj.motion_time
    if not duration >= T * (1 - 1e-12):
        raise ValueError(
            f"duration {duration:g} s is shorter than the time-optimal motion, {T:.6g} s, "
            "within these limits"
        )
    alpha = T / duration
    info = (
        replace(traj.info, time_scale=alpha)
        if isinstance(traj.info, RetimeInfo)
        else RetimeInfo(traj.info, T, time_scale=alpha)
    )
    return traj.time_scaled(duration, f"{traj.method} slowed to {duration:g} s", info).certified()


def read_waypoints(path) -> tuple[np.ndarray, tuple[str, ...]]:
    """Waypoints from a CSV file: one row per waypoint, one column per joint, an optional
    header row of joint names; errors name the file and the line."""
    import csv
    import io

    rows, names = [], ()
    text = files.read_text(path, "waypoints CSV file")
    for line, row in enumerate(csv.reader(io.StringIO(text, newline="")), start=1):
        cells = [c.strip() for c in row]
        if not cells or all(not c for c in cells) or cells[0].startswith("#"):
            continue
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            if rows or names:
                raise ValueError(f"{path}, line {line}: not a row of numbers: {row}") from None
            names = tuple(cells)
            continue
        if len(rows[-1]) != len(rows[0]) or (names and len(rows[-1]) != len(names)):
            raise ValueError(
                f"{path}, line {line}: {len(rows[-1])} values, expected "
                f"{len(names) or len(rows[0])}"
            )
    if len(rows) < 2:
        raise ValueError(f"{path}: need at least 2 waypoint rows, found {len(rows)}")
    return np.asarray(rows, float), names
