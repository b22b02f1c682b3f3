"""Paths: the tool position ``r(s)`` for s in [0, 1] (Cartesian), as CasADi expressions."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass
class Path:
    """A Cartesian path ``r(s)``, s in [0, 1], written as a function of a CasADi SX scalar.

    ``branch`` names the inverse-kinematics branch the path is meant for (None: the robot's
    default). Example, the parabolic path (2.1)::

        Path("parabolic", lambda s: ca.vertcat(0.5, 20*s**3 - 30*s**2 + 10*s, s - 0.5))
    """

    name: str
    position: Callable[[ca.SX], ca.SX]
    branch: str | None = None
    description: str = ""
    source: str = "<python>"

    def __post_init__(self) -> None:
        s = ca.SX.sym("s")
        r = ca.vec(ca.SX(self.position(s)))
        if r.numel() != 3:
            raise ValueError(f"{self.source}: path {self.name!r} must give 3 coordinates")
        self._fun = ca.Function("r", [s], [r])

    def r(self, s):
        """Position at s (numeric or symbolic)."""
        return self._fun(s)

    def length(self, samples: int = 4001) -> float:
        """Cartesian arc length (trapezoidal on |dr/ds|, for the quintic baseline)."""
        s = ca.SX.sym("s")
        speed = ca.Function("v", [s], [ca.norm_2(ca.jacobian(self._fun(s), s))])
        grid = np.linspace(0.0, 1.0, samples)
        v = np.asarray(speed.map(samples)(grid)).ravel()
        return float(np.trapezoid(v, grid))
