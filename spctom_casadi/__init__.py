"""spctom_casadi: smooth path-constrained time-optimal motion planning with CasADi.

The pipeline: a :class:`Robot` and a :class:`Path` join in :class:`PathDynamics` (exact path
coefficients by AD); :class:`Limits` bound torques and torque rates; solvers return a
:class:`~spctom_casadi.trajectory.Trajectory` checked densely against the limits.
"""

from spctom_casadi import online  # noqa: E402  (after Trajectory: it builds on it)
from spctom_casadi.errors import ModelFileError, PathError, PlanningError, Status
from spctom_casadi.model.files import load_limits, load_path, load_robot
from spctom_casadi.model.joint_limits import JointLimits
from spctom_casadi.model.joint_path import JointPath
from spctom_casadi.model.path import Path
from spctom_casadi.model.pose_path import PosePath
from spctom_casadi.model.robot import Friction, Robot
from spctom_casadi.problem.dynamics import Coefficients, PathDynamics
from spctom_casadi.problem.limits import Limits
from spctom_casadi.problem.states import State, stop_at
from spctom_casadi.retime import retime
from spctom_casadi.trajectory import Trajectory

__all__ = [
    "Coefficients",
    "Friction",
    "JointLimits",
    "JointPath",
    "Limits",
    "ModelFileError",
    "Path",
    "PathDynamics",
    "PathError",
    "PlanningError",
    "PosePath",
    "Robot",
    "State",
    "Status",
    "Trajectory",
    "load_limits",
    "load_path",
    "load_robot",
    "online",
    "retime",
    "stop_at",
]
__version__ = "0.1.0"
