"""What a robot model says about its joints' limits: effort, velocity and position (issue 14).

A URDF gives, per moving joint, ``<limit effort velocity lower upper>``; a robot file may give
``[limits] position``. These are properties of the arm, carried by the loaded model as
``robot.limits``; the planning limits (:class:`~spctom_casadi.problem.limits.Limits`: torque,
torque rate, joint velocity, acceleration, jerk) are made from them by
:meth:`JointLimits.planning_limits` or by a joint-name limits file
(:func:`spctom_casadi.model.files.load_joint_limits`).

Position limits are not rows of the time law (q(s) is fixed by the path before any timing):
they are checked on the path itself, :func:`check_positions`, before planning.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from spctom_casadi.errors import PathError
from spctom_casadi.problem.limits import Limits


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits of a robot model, in joint order.

    ``effort`` [N m or N] and ``velocity`` [rad/s or m/s]: NaN where the model gives none;
    ``lower``/``upper`` [rad or m]: -inf/+inf where the joint is unbounded (a URDF
    ``continuous`` joint, or a model without position limits).
    """

    names: tuple[str, ...]
    effort: np.ndarray
    velocity: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    source: str = "<python>"

    @classmethod
    def create(
        cls,
        names: Sequence[str],
        effort=None,
        velocity=None,
        lower=None,
        upper=None,
        source: str = "<python>",
    ) -> JointLimits:
        """Limits from optional per-joint sequences (None entries: not given)."""
        n = len(names)

        def arr(values, missing: float) -> np.ndarray:
            if values is None:
                return np.full(n, missing)
            out = np.array([missing if v is None else float(v) for v in values], float)
            if out.size != n:
                raise ValueError(f"{source}: {out.size} limit entries for {n} joints")
            return out

        limits = cls(
            tuple(names),
            arr(effort, np.nan),
            arr(velocity, np.nan),
            arr(lower, -np.inf),
            arr(upper, np.inf),
            source,
        )
        bad = np.flatnonzero(~(limits.lower < limits.upper))
        if bad.size:
            j = int(bad[0])
            raise ValueError(
                f"{source}: joint {names[j]!r}: position limit lower {limits.lower[j]:g} is not "
                f"below upper {limits.upper[j]:g}"
            )
        return limits

    @property
    def n(self) -> int:
        return len(self.names)

    @property
    def has_position(self) -> bool:
        """Any finite position limit."""
        return bool(np.any(np.isfinite(self.lower)) or np.any(np.isfinite(self.upper)))

    def planning_limits(self, jerk=None, name: str = "model limits") -> Limits:
        """Torque limits +-effort, joint velocity limits when every joint gives one, and
        the torque-rate limits ``jerk`` if given (the model files carry none)."""
        missing = [nm for nm, e in zip(self.names, self.effort, strict=True) if not e > 0]
        if missing:
            raise ValueError(
                f"{self.source}: joint {missing[0]!r} has no positive effort limit: give the "
                "torque limits in a limits file"
            )
        limits = Limits.symmetric(self.effort, jerk, name=name, source=self.source)
        given = self.velocity > 0
        if np.all(given):
            return limits.with_joint_limits(velocity=self.velocity)
        if np.any(given):
            # Decision: one joint without a velocity limit (absent, or a URDF's velocity="0")
            # does not drop the others'; the plan is refused instead, naming the joint
            j = int(np.flatnonzero(~given)[0])
            raise ValueError(
                f"{self.source}: joint {self.names[j]!r} has no positive velocity limit "
                f"({self.velocity[j]:g}) while other joints have one: give every joint's "
                "velocity limit in a limits file keyed by joint name (docs/own_robot.md)"
            )
        return limits


POSITION_GRID = 10001  # s samples 1e-4 apart: finer than any waypoint spacing we accept
POSITION_TOL = 1e-12  # [rad or m]: a path touching its limit may cross it by roundoff only


def check_positions(limits: JointLimits, s: np.ndarray, q: np.ndarray, where: str) -> None:
    """Raise PathError if q(s) (samples (m, n) at ``s``) leaves the position limits.

    The message names the joint with the largest excess, the s where it is largest, and the
    excess; ``where`` names the path and robot.
    """
    q = np.atleast_2d(q)
    over = np.maximum(q - limits.upper, limits.lower - q)  # > 0 outside, per sample and joint
    if not np.any(over > POSITION_TOL):
        return
    i, j = np.unravel_index(np.argmax(over), over.shape)
    above = q[i, j] > limits.upper[j]
    side, bound = ("upper", limits.upper[j]) if above else ("lower", limits.lower[j])
    raise PathError(
        f"{where}: joint {limits.names[j]!r} leaves its position limits: q = {q[i, j]:.4f} at "
        f"s = {s[i]:.4f}, past the {side} limit {bound:.4f} by {over[i, j]:.4g} (the largest "
        f"excess on the path; {limits.source}). Change the path (a path file's [joints] "
        "within_limits = true, or waypoint_path(..., position_limits=robot.limits), keeps a "
        "waypoint spline inside), or plan without the check (CLI --no-position-limits, "
        "check_position_limits=False)"
    )
