"""Actuator limits: torque (2.6) and torque rate, "jerk" (2.7), min and max per joint; and
the one table of limit kinds (:data:`KINDS`) every other module reads.

Adding a kind of limit: one row in :data:`KINDS`, its field in :class:`Limits`, and its row
formula in :mod:`spctom_casadi.problem.constraints` (``ROW_FORMULAS``). The rows, the dense
check, the model files, the spline problem and the plots take it from there.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np


@dataclass(frozen=True)
class LimitKind:
    """One kind of limit: how it is named, stored, sampled, drawn and read from files.

    ``order``: 2 for a row in (sdd, sd^2) (the PCTOM can take it), 3 for a row in sddd.
    ``fields``: the :class:`Limits` fields, (min, max) or (max,) for a symmetric bound.
    ``sampled``: the :class:`~spctom_casadi.trajectory.Samples` attribute the dense check
    compares. ``label``, ``units``: for plots and messages. ``file_key``: the key of a limits
    file (None: read by the file's own rules, as torque and the jerk sets are). ``size``:
    None for one row per joint (a vector field); else the fixed number of rows of a scalar
    field (the tool speed: 1 row; the tool acceleration: one per Cartesian axis, 3).
    """

    name: str
    order: int
    fields: tuple[str, ...]
    sampled: str
    label: str
    units: str
    file_key: str | None = None
    size: int | None = None

    @property
    def per_joint(self) -> bool:
        return self.size is None

    def rows(self, n: int) -> int:
        """How many rows (and ratios per sample) the kind has on an n-joint robot."""
        return n if self.size is None else self.size

    def present(self, limits: Limits) -> bool:
        return getattr(limits, self.fields[-1]) is not None

    def bounds(self, limits: Limits) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) per joint."""
        if len(self.fields) == 2:
            return getattr(limits, self.fields[0]), getattr(limits, self.fields[1])
        hi = np.atleast_1d(getattr(limits, self.fields[0]))
        return -hi, hi

    @property
    def symmetric(self) -> bool:
        return len(self.fields) == 1


KINDS = (
    LimitKind("torque", 2, ("torque_min", "torque_max"), "torque", "torque", "N m"),
    LimitKind("torque_rate", 3, ("jerk_min", "jerk_max"), "torque_rate", "jerk", "N m/s"),
    LimitKind(
        "joint_acceleration",
        2,
        ("acceleration_max",),
        "qdd",
        "joint acceleration",
        "rad/s²",
        "acceleration",
    ),
    LimitKind("joint_velocity", 2, ("velocity_max",), "qd", "joint velocity", "rad/s", "velocity"),
    LimitKind("joint_jerk", 3, ("joint_jerk_max",), "qddd", "joint jerk", "rad/s³", "joint_jerk"),
    LimitKind(
        "tool_speed",
        2,
        ("tool_speed_max",),
        "tool_speed",
        "tool speed",
        "m/s",
        "tool_speed",
        size=1,
    ),
    LimitKind(
        "tool_acceleration",
        2,
        ("tool_acceleration_max",),
        "tool_acceleration",
        "tool acceleration (per axis)",
        "m/s²",
        "tool_acceleration",
        size=3,
    ),
)
KIND = {k.name: k for k in KINDS}
JOINT_KINDS = tuple(k for k in KINDS if k.symmetric and k.per_joint)  # |x| <= max per joint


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
    velocity_max: np.ndarray | None = None  # |qd| [rad/s], optional (KINDS)
    acceleration_max: np.ndarray | None = None  # |qdd| [rad/s^2], optional
    joint_jerk_max: np.ndarray | None = None  # |qddd| [rad/s^3], optional
    tool_speed_max: float | None = None  # |dr/dt| of the tool point [m/s], optional
    # |d2x/dt2|, |d2y/dt2|, |d2z/dt2| of the tool point, each [m/s^2], optional (a box: the
    # norm may reach sqrt(3) times it; a per-axis bound is linear in (sdd, sd^2), a norm not)
    tool_acceleration_max: float | None = None

    def __post_init__(self) -> None:
        # Only coerced here; the values are validated where they are read (naming the file)
        # and again by check_robot before any solve (Limits built directly in Python).
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "name" or v is None:
                continue
            try:
                value = np.asarray(v, dtype=float)
            except (TypeError, ValueError) as err:
                what = f"limits {self.name!r}: {f.name}"
                raise ValueError(f"{what} must be numbers, got {v!r}") from err
            scalar = f.name.startswith("tool_")
            if scalar and value.size != 1:
                raise ValueError(f"limits {self.name!r}: {f.name} is one number, got {v!r}")
            object.__setattr__(self, f.name, float(value) if scalar else value.ravel())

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
        for what in (k.fields[0] for k in JOINT_KINDS):
            v = getattr(self, what)
            if v is not None and (v.size != n or not np.all(v > 0) or not np.all(np.isfinite(v))):
                raise ValueError(
                    f"{source}: {what} needs {n} positive finite entries, got {v.tolist()}"
                )
        for what in ("tool_speed_max", "tool_acceleration_max"):
            v = getattr(self, what)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ValueError(f"{source}: {what} must be positive and finite, got {v!r}")
        return self

    @property
    def n(self) -> int:
        return self.torque_max.size

    @property
    def has_jerk(self) -> bool:
        return self.jerk_max is not None

    def torque_only(self) -> Limits:
        """The torque limits alone (the thesis's PCTOM)."""
        return self._without(k for k in KINDS if k.name != "torque")

    def without_rates(self) -> Limits:
        """Without the third-order limits (torque rate, joint jerk): what the PCTOM can
        enforce (torque, joint velocity and acceleration are rows in (sdd, sd^2))."""
        return self._without(k for k in KINDS if k.order == 3)

    def _without(self, kinds) -> Limits:
        return replace(self, **{f: None for k in kinds for f in k.fields})

    @property
    def kinds(self) -> tuple[LimitKind, ...]:
        """The kinds these limits bound, in the order of :data:`KINDS`."""
        return tuple(k for k in KINDS if k.present(self))

    @property
    def has_rates(self) -> bool:
        """Any third-order limit (torque rate or joint jerk)."""
        return any(k.order == 3 for k in self.kinds)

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

    def with_tool_acceleration(self, acceleration: float | None) -> Limits:
        """The same limits plus |tool point acceleration| <= acceleration [m/s^2] along each
        axis of the base frame (None: without)."""
        value = None if acceleration is None else float(acceleration)
        return replace(self, tool_acceleration_max=value).validated()

    @property
    def has_tool_limits(self) -> bool:
        """Any limit on the tool point's motion (it needs a path with a tool point)."""
        return self.tool_speed_max is not None or self.tool_acceleration_max is not None

    def shrunk(self, fraction: float) -> Limits:
        """Every range scaled by ``fraction`` about its midpoint (the symmetric ones: their
        max times it): the limits a plan needing ``fraction`` of each range must keep."""
        if not 0 < fraction <= 1:
            raise ValueError(f"the fraction of the limits must lie in (0, 1], got {fraction}")
        out = {}
        for lo, hi in (("torque_min", "torque_max"), ("jerk_min", "jerk_max")):
            a, b = getattr(self, lo), getattr(self, hi)
            if a is not None:
                mid, half = (a + b) / 2, fraction * (b - a) / 2
                out[lo], out[hi] = mid - half, mid + half
        for name in (k.fields[0] for k in JOINT_KINDS):
            if getattr(self, name) is not None:
                out[name] = fraction * getattr(self, name)
        for name in ("tool_speed_max", "tool_acceleration_max"):
            if getattr(self, name) is not None:
                out[name] = fraction * getattr(self, name)
        return replace(self, name=f"{self.name} at {fraction:.4g}", **out)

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
        """ValueError unless these limits are valid (:meth:`validated`) and for ``n``
        joints: every solver calls it, so Limits built directly are checked too."""
        if self.n != n:
            raise ValueError(f"limits {self.name!r} have {self.n} joints, the robot has {n}")
        self.validated(f"limits {self.name!r}")


def _check_pair(lo: np.ndarray, hi: np.ndarray, what: str, source: str, n: int) -> None:
    if lo.size != n or hi.size != n:
        got = lo.size if lo.size != n else hi.size
        raise ValueError(
            f"{source}: {what} min/max need {n} entries each (one per joint, as the torque "
            f"limits have), got {got}"
        )
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):  # NaN passes lo < hi
        raise ValueError(
            f"{source}: {what} limits must be finite, got min {lo.tolist()}, max {hi.tolist()}"
        )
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
