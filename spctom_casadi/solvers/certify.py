"""Certification and back-off: the one way every solver ends.

Every solver plans with its limits shrunk about their midpoints to ``1 - margin`` of their
range (the margin is 0 normally), then hands the plan to :func:`certify_with_backoff`, which
runs the dense check of :meth:`Trajectory.certified` (:data:`DENSE_PER_INTERVAL` points per
interval, both one-sided limits at the nodes, the motion itself). A plan that breaks a limit
between the solver's own check points by more than the tolerance is planned again with the
margin raised (:func:`backed_off`), at most ``max_backoffs`` times; a plan that is not a
motion (the pieces do not join, the ends are not at rest, s runs backwards) is a solver bug
and raised at once (status error), never backed off.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.trajectory import DENSE_PER_INTERVAL, TOLERANCE, Trajectory

__all__ = [
    "DENSE_PER_INTERVAL",
    "MAX_BACKOFFS",
    "TOLERANCE",
    "SolverInfo",
    "backed_off",
    "certify_with_backoff",
    "check_motion_time",
]

MAX_BACKOFFS = 4  # re-plans after a failed dense check, for every solver


@dataclass(kw_only=True)
class SolverInfo:
    """What every solver reports (``Trajectory.info``; each solver adds its own fields).

    ``margin``: the back-off the certified plan was planned with (0 normally);
    ``backoffs``: how many re-plans it took; ``solve_seconds``: wall time of the solve;
    ``wall_seconds``: the caller's own end-to-end time (the CLI's), when it sets one.
    """

    margin: float = 0.0
    backoffs: int = 0
    solve_seconds: float = 0.0
    wall_seconds: float | None = None


def check_motion_time(traj: Trajectory, max_time: float | None) -> Trajectory:
    """The solver option ``max_time`` (every solver: a bound on the motion time in s, not a
    wall-clock limit): raise PlanningError INFEASIBLE when the plan is slower."""
    if max_time is not None and traj.motion_time > max_time:
        raise PlanningError(
            Status.INFEASIBLE,
            f"{traj.method}: the fastest motion found takes {traj.motion_time:.4g} s, more "
            f"than max_time = {max_time:g} s",
            traj.info,
        )
    return traj


def backed_off(margin: float, worst: float, tolerance: float = TOLERANCE) -> float:
    """The margin of the next plan after a plan with ``margin`` reached the ratio ``worst``.

    Decision (one formula for every solver): a plan that rides its shrunk limits has ratios
    that scale with the range it was given, ``worst ~ (1 - margin) x (its own worst)``. So the
    range is shrunk by the measured excess, multiplicatively, and by a quarter of the tolerance
    more, so that the re-plan lands inside 1 + tolerance even if it rides its limits a bit
    harder between the check points:

        1 - margin' = (1 - margin) / worst x (1 - tolerance / 4).

    For small excesses it is margin + (worst - 1) + tolerance / 4; the PCTOM's former
    additive 1.25 (worst - 1) differs from it by less than the tolerance.
    """
    return 1.0 - (1.0 - margin) / worst * (1.0 - tolerance / 4)


def certify_with_backoff(
    plan: Callable[[float], Trajectory],
    *,
    max_backoffs: int = MAX_BACKOFFS,
    tolerance: float = TOLERANCE,
    progress: Callable[[str], None] | None = None,
) -> Trajectory:
    """``plan(margin)`` certified: the first plan that passes the dense check, starting at
    margin 0 and backing off after every failure (:func:`backed_off`).

    Returns the certified Trajectory, with ``info.margin`` and ``info.backoffs`` set when its
    ``info`` has them. Raises PlanningError: status error at once for a plan that is not a
    motion, limits_violated when ``max_backoffs`` re-plans do not suffice, or whatever
    ``plan`` raises (e.g. infeasible at a larger margin).
    """
    if int(max_backoffs) != max_backoffs or max_backoffs < 0:
        raise ValueError(f"max_backoffs must be a non-negative integer, got {max_backoffs}")
    if not 0 < tolerance < 1:
        raise ValueError(f"the tolerance must lie in (0, 1), got {tolerance}")
    say = progress or (lambda _msg: None)
    margin = 0.0
    for attempt in range(int(max_backoffs) + 1):
        traj = plan(margin)
        _record(traj, margin, attempt)
        try:
            return traj.certified(tolerance=tolerance)
        except PlanningError as err:
            if err.status != Status.LIMITS_VIOLATED or attempt == max_backoffs:
                raise
        worst = traj.check_result.worst
        margin = backed_off(margin, worst, tolerance)
        say(
            f"{traj.method}: dense check ratio {worst:.5f} > {1 + tolerance}: limits backed "
            f"off by {margin:.2e}, planning again"
        )
    raise AssertionError("unreachable")  # pragma: no cover


def _record(traj: Trajectory, margin: float, attempt: int) -> None:
    for name, value in (("margin", margin), ("backoffs", attempt)):
        if hasattr(traj.info, name):
            setattr(traj.info, name, value)
