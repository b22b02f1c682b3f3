"""The outcomes every part of the pipeline reports: one status enum and one error per stage.

- :class:`ModelFileError`: a robot, path or limits file (or URDF) that cannot be read, naming
  the file and, where it can, the line;
- :class:`PathError`: a path the robot cannot follow, naming the s where it fails;
- :class:`PlanningError`: a solver that returns no plan, with its :class:`Status` and the
  solver's own message and diagnostics.

They live here, apart from the modules that raise them, so that no import cycle is needed to
catch them (the CLI maps them to exit codes: 2 for bad input, 3 for no plan).
"""

from __future__ import annotations

from enum import StrEnum
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from spctom_casadi.trajectory import Trajectory


class Status(StrEnum):
    SUCCESS = "success"
    LIMITS_VIOLATED = "limits_violated"
    INFEASIBLE = "infeasible"
    NOT_CONVERGED = "not_converged"
    INTERRUPTED = "interrupted"
    ERROR = "error"


class ModelFileError(ValueError):
    """A model file that cannot be read, with the file (and line) at fault."""


class PathError(ValueError):
    """A path that the robot cannot follow, with the s where it fails."""


class PlanningError(RuntimeError):
    """A solver that could not return a plan: its status, message and diagnostics."""

    def __init__(
        self,
        status: Status,
        message: str,
        info: Any = None,
        trajectory: Trajectory | None = None,
    ) -> None:
        super().__init__(f"{status.value}: {message}")
        self.status, self.message = status, message
        self.info = info if info is not None else {}
        self.trajectory = trajectory
