"""Boundary states: where along the path a motion starts and ends, and how it moves there.

Every plan used to run from rest at s = 0 to rest at s = 1. A :class:`State` is a point of
the motion in the phase space of the path parameter: s in [0, 1], the pseudo-velocity
sd >= 0 and the pseudo-acceleration sdd (1/s^2). With the path's q'(s), q''(s) it fixes the
joint motion there: qd = q' sd, qdd = q' sdd + q'' sd^2 (2.23-2.24), so two plans that meet in
one State join with q, qd and qdd continuous, the torque (2.42) continuous too.

Decisions (the thesis has only rest to rest):

- A plan's end state fixes s, sd and sdd; a *stop* (:func:`stop_at`) leaves its s free in
  [its start, s_max]: the solver stops wherever the limits let it stop soonest.
- A start state must be moving forward (sd >= 0) and lie below the end: s_start < s_end.
- The PCTOM's sdd is bang-bang and jumps at its nodes: it follows s and sd of a state only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class State:
    """A motion state along the path: ``s`` in [0, 1], ``sd`` >= 0 [1/s], ``sdd`` [1/s^2].

    ``free_s``: for an end state, s may lie anywhere in [start s, ``s``] (a stop before
    ``s``); the solver chooses it."""

    s: float
    sd: float = 0.0
    sdd: float = 0.0
    free_s: bool = False

    def __post_init__(self) -> None:
        for name in ("s", "sd", "sdd"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise ValueError(f"state {name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"state {name} must be finite, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not 0.0 <= self.s <= 1.0:
            raise ValueError(f"state s must lie in [0, 1] (the path's parameter), got {self.s}")
        if self.sd < 0.0:
            raise ValueError(f"state sd must be >= 0 (the motion runs forward), got {self.sd}")

    @property
    def at_rest(self) -> bool:
        return self.sd == 0.0 and self.sdd == 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.s, self.sd, self.sdd, float(self.free_s)])

    @classmethod
    def from_array(cls, values) -> State:
        s, sd, sdd, free = (float(v) for v in np.asarray(values, float).ravel())
        return cls(s, sd, sdd, bool(free))

    def __str__(self) -> str:
        where = f"s <= {self.s:.6g}" if self.free_s else f"s = {self.s:.6g}"
        return f"({where}, sd = {self.sd:.6g}, sdd = {self.sdd:.6g})"


REST_START = State(0.0)
REST_END = State(1.0)


def stop_at(s_max: float = 1.0) -> State:
    """The end state of a stop: at rest, anywhere up to ``s_max``."""
    return State(s_max, 0.0, 0.0, free_s=True)


def check_states(start: State, end: State) -> None:
    """ValueError unless ``end`` lies after ``start`` along the path."""
    for name, state in (("start", start), ("end", end)):
        if not isinstance(state, State):
            raise ValueError(f"the {name} state must be a State, got {state!r}")
    if start.free_s:
        raise ValueError("a start state has a given s (free_s is for end states)")
    if not start.s < end.s:
        raise ValueError(
            f"the end state {end} must lie after the start state {start} along the path"
        )
