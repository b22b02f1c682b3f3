"""Actuator limits: torque (2.6) and torque rate, "jerk" (2.7), min and max per joint."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


def _vector(values, n: int | None, what: str, source: str) -> np.ndarray:
    v = np.asarray(values, dtype=float).ravel()
    if n is not None and v.size != n:
        raise ValueError(f"{source}: {what} has {v.size} entries, the robot has {n} joints")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{source}: {what} must be finite, got {v.tolist()}")
    return v


@dataclass(frozen=True)
class Limits:
    """``torque_min <= T <= torque_max`` and, when given, ``jerk_min <= dT/dt <= jerk_max``.

    Every min must lie strictly below its max and the max/min must bracket zero from the
    right sides (a rest-to-rest motion must be able to hold still with zero torque rate).
    """

    torque_min: np.ndarray
    torque_max: np.ndarray
    jerk_min: np.ndarray | None = None
    jerk_max: np.ndarray | None = None
    name: str = "custom"
    velocity_max: np.ndarray | None = None  # |qd| [rad/s], optional
    acceleration_max: np.ndarray | None = None  # |qdd| [rad/s^2], optional
    joint_jerk_max: np.ndarray | None = None  # |qddd| [rad/s^3], optional
    tool_speed_max: float | None = None  # |dr/dt| of the tool point [m/s], optional

    @classmethod
    def symmetric(
        cls, torque, jerk=None, name: str = "custom", n: int | None = None, source: str = "limits"
    ) -> Limits:
        """Limits with min = -max (the thesis's sets)."""
        t = _vector(torque, n, "torque", source)
        j = None if jerk is None else _vector(jerk, t.size, "jerk", source)
        return cls(-t, t, None if j is None else -j, j, name).validated(source)

    def validated(self, source: str = "limits") -> Limits:
        n = self.torque_max.size
        _check_pair(self.torque_min, self.torque_max, "torque", source, n)
        if (self.jerk_min is None) != (self.jerk_max is None):
            raise ValueError(f"{source}: give both jerk_min and jerk_max, or neither")
        if self.jerk_max is not None:
            _check_pair(self.jerk_min, self.jerk_max, "jerk", source, n)
            if np.any(self.jerk_max <= 0) or np.any(self.jerk_min >= 0):
                raise ValueError(f"{source}: jerk limits must bracket 0 (min < 0 < max)")
        for what in ("velocity_max", "acceleration_max", "joint_jerk_max"):
            v = getattr(self, what)
            if v is not None and (v.size != n or not np.all(v > 0) or not np.all(np.isfinite(v))):
                raise ValueError(
                    f"{source}: {what} needs {n} positive finite entries, got {v.tolist()}"
                )
        v = self.tool_speed_max
        if v is not None and not (np.isfinite(v) and v > 0):
            raise ValueError(f"{source}: tool_speed_max must be positive and finite, got {v!r}")
        return self

    @property
    def n(self) -> int:
        return self.torque_max.size

    @property
    def has_jerk(self) -> bool:
        return self.jerk_max is not None

    def torque_only(self) -> Limits:
        """The torque limits alone (the thesis's PCTOM)."""
        return replace(
            self,
            jerk_min=None,
            jerk_max=None,
            velocity_max=None,
            acceleration_max=None,
            joint_jerk_max=None,
            tool_speed_max=None,
        )

    def without_rates(self) -> Limits:
        """Without the third-order limits (torque rate, joint jerk): what the PCTOM can
        enforce (torque, joint velocity and acceleration are rows in (sdd, sd^2))."""
        return replace(self, jerk_min=None, jerk_max=None, joint_jerk_max=None)

    @property
    def has_rates(self) -> bool:
        """Any third-order limit (torque rate or joint jerk)."""
        return self.has_jerk or self.joint_jerk_max is not None

    def with_joint_limits(self, velocity=None, acceleration=None, jerk=None) -> Limits:
        """The same limits plus joint velocity / acceleration / jerk bounds (symmetric)."""

        def arr(v):
            return (
                None
                if v is None
                else np.broadcast_to(np.asarray(v, float), self.torque_max.shape).copy()
            )

        return replace(
            self,
            velocity_max=arr(velocity),
            acceleration_max=arr(acceleration),
            joint_jerk_max=arr(jerk),
        ).validated()

    def with_tool_speed(self, speed: float | None) -> Limits:
        """The same limits plus |tool point velocity| <= speed [m/s] (None: without)."""
        return replace(self, tool_speed_max=None if speed is None else float(speed)).validated()

    def scale_jerk(self, factor: float) -> Limits:
        """Jerk limits multiplied by ``factor`` (the convergence study)."""
        if not self.has_jerk or factor <= 0:
            raise ValueError("scale_jerk needs jerk limits and a positive factor")
        return replace(
            self,
            jerk_min=self.jerk_min * factor,
            jerk_max=self.jerk_max * factor,
            name=f"{self.name}x{factor:g}",
        )

    def check_robot(self, n: int) -> None:
        if self.n != n:
            raise ValueError(f"limits {self.name!r} have {self.n} joints, the robot has {n}")


def _check_pair(lo: np.ndarray, hi: np.ndarray, what: str, source: str, n: int) -> None:
    if lo.size != n or hi.size != n:
        raise ValueError(f"{source}: {what} min/max need {n} entries each")
    bad = np.flatnonzero(lo >= hi)
    if bad.size:
        j = int(bad[0])
        raise ValueError(f"{source}: {what} limit of joint {j + 1}: min {lo[j]:g} >= max {hi[j]:g}")


def limit_ratio(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Worst ratio per sample of values (shape (m, n)) against [lo, hi] per joint.

    ``|2 v - (hi + lo)| / (hi - lo)``: 1 on either limit, 0 at mid-range; for the symmetric
    sets of the thesis it is ``|v| / max``, the ratio of (A-11..A-14).
    """
    v = np.atleast_2d(values)
    return np.max(np.abs(2 * v - (hi + lo)) / (hi - lo), axis=1)
