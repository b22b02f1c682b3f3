"""A robustness suite in the spirit of toppra's: named problems x solvers, each result either
certified or a clear failure status; never a silent violation. Each plan is re-checked twice:
by the package's certificate on a resampling four times denser than the solver's own, and
independently of it (:mod:`spctom_casadi.analysis.recheck`): joint motion from the path's
positions only, differenced in time, torques by the robot's inverse dynamics on q(t).

Problems: the thesis cases at tight and loose limits, random smooth joint-space paths on
the three robots (elbow, SCORBOT, the UR5-like URDF of the tests; on the UR5 also with joint
speed limits of 1 rad/s), a near-singular pass by
the elbow's base axis, the circle that touches the workspace boundary, and a statically
infeasible case (torque limits below gravity) that must fail cleanly.

    python benchmarks/robustness.py [--quick] [--out benchmarks/robustness_results]
"""

from __future__ import annotations

import argparse
import csv
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path as FsPath

import casadi as ca
import numpy as np

from spctom_casadi import solvers
from spctom_casadi.analysis import recheck
from spctom_casadi.errors import PlanningError
from spctom_casadi.model.files import load_limits, load_path, load_robot
from spctom_casadi.model.joint_path import waypoint_path
from spctom_casadi.model.path import Path
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.problem.limits import Limits

UR5 = FsPath(__file__).resolve().parents[1] / "tests" / "data" / "ur5.urdf"  # a checkout tool


@dataclass
class Problem:
    name: str
    build: Callable[[], tuple[PathDynamics, Limits]]
    expect_failure: bool = False


@dataclass
class Outcome:
    problem: str
    method: str
    status: str
    motion_time: float | None
    worst_ratio: float | None
    seconds: float
    message: str = ""
    independent_ratio: float | None = None  # worst of recheck.worst_ratios

    @property
    def silent_violation(self) -> bool:
        ratios = (self.worst_ratio, self.independent_ratio)
        return self.status == "success" and any(r is None or r > 1.001 for r in ratios)


def _thesis(path: str, limits: str, scale: float = 1.0):
    def build():
        robot = {"line": "scorbot"}.get(path, "elbow")
        lim = load_limits(robot, limits)
        return PathDynamics(load_robot(robot), load_path(path)), (
            lim.scale_jerk(scale) if scale != 1 else lim
        )

    return build


def _random_joint_path(robot_name: str, seed: int, spread: float = 0.6, velocity=None):
    """Through 4 random waypoints about a nominal pose, torque rates of 10 x the torque
    limits per second, and with ``velocity`` every joint's speed limit [rad/s]."""

    def build():
        robot = load_robot(UR5 if robot_name == "ur5" else robot_name)
        rng = np.random.default_rng(seed)
        nominal = {
            "elbow": [0.0, 0.6, -1.4],
            "scorbot": [0.0, -0.7, 1.6],
            "ur5": [0.0, -1.6, 1.2, -1.2, -1.5, 0.0],
        }[robot_name]
        waypoints = np.asarray(nominal) + spread * rng.standard_normal((4, robot.n))
        path = waypoint_path(f"random-{robot_name}-{seed}", waypoints)
        torque = robot.limits.effort if robot_name == "ur5" else load_limits(robot_name).torque_max
        limits = Limits.symmetric(torque, 10 * torque, name="10x")
        if velocity is not None:
            limits = limits.with_joint_limits(velocity=np.full(robot.n, velocity))
        return PathDynamics(robot, path), limits

    return build


def _near_axis():
    """A line passing 2 cm from the elbow's base axis: q1 turns fast but finitely."""

    def build():
        path = Path("near-axis", lambda s: ca.vertcat(0.02, 0.6 * s - 0.3, 0.4))
        return PathDynamics(load_robot("elbow"), path), load_limits("elbow", "medium")

    return build


def _gravity_too_heavy():
    def build():
        lim = load_limits("elbow", "medium")
        weak = Limits.symmetric(0.2 * lim.torque_max, lim.jerk_max, name="weak")
        return PathDynamics(load_robot("elbow"), load_path("parabolic")), weak

    return build


def problems(quick: bool = False) -> list[Problem]:
    probs = [
        Problem("parabolic-low", _thesis("parabolic", "low")),
        Problem("circular-high", _thesis("circular", "high")),
        Problem("line-medium", _thesis("line", "medium")),
        Problem("parabolic-high-x100", _thesis("parabolic", "high", 100.0)),
        Problem("near-axis-medium", _near_axis()),
        Problem("gravity-too-heavy", _gravity_too_heavy(), expect_failure=True),
    ]
    seeds = range(1) if quick else range(3)
    robots = ("elbow", "scorbot") if quick or not UR5.exists() else ("elbow", "scorbot", "ur5")
    probs += [Problem(f"random-{r}-{k}", _random_joint_path(r, k)) for r in robots for k in seeds]
    if "ur5" in robots:  # joint speeds of 1 rad/s, active on every path (the state rows)
        probs += [
            Problem(f"random-ur5-v1-{k}", _random_joint_path("ur5", k, velocity=1.0)) for k in seeds
        ]
    return probs[2:] if quick else probs


def _solve(method: str, dyn: PathDynamics, limits: Limits, quick: bool):
    options = {
        "pctom": {"intervals": 300 if quick else 1000},
        "ipopt": {"intervals": 60 if quick else 200},
    }.get(method, {})
    return solvers.solve(method, dyn, limits, **options)


def run_one(problem: Problem, method: str, quick: bool = False) -> Outcome:
    """Solve, then re-check: the certificate on a 4x denser resampling than the solvers use,
    and the independent route of :mod:`spctom_casadi.analysis.recheck` on the same samples."""
    t0 = time.perf_counter()
    try:
        dyn, limits = problem.build()
        traj = _solve(method, dyn, limits, quick)
    except (PlanningError, ValueError) as err:
        status = getattr(err, "status", "error")
        return Outcome(
            problem.name, method, str(status), None, None, time.perf_counter() - t0, str(err)[:120]
        )
    seconds = time.perf_counter() - t0
    check = traj.check(per_interval=32)
    ratios = recheck.worst_ratios(traj, per_interval=32)
    independent = max(r for r in ratios.values() if r is not None)
    return Outcome(
        problem.name,
        method,
        str(traj.status),
        traj.motion_time,
        check.worst,
        seconds,
        independent_ratio=independent,
    )


METHODS = ("pctom", "ipopt", "quintic")  # the FTM's ~40 s multi-start is left out


def run_suite(quick: bool = False, progress=print) -> list[Outcome]:
    out = []
    for p in problems(quick):
        for m in METHODS:
            o = run_one(p, m, quick)
            progress(
                f"{o.problem:<22} {o.method:<8} {o.status:<16} "
                f"T={o.motion_time if o.motion_time is None else round(o.motion_time, 4)}"
                f" worst={o.worst_ratio} independent={o.independent_ratio}"
                f" ({o.seconds:.1f} s) {o.message}"
            )
            out.append(o)
    return out


def write_table(outcomes: list[Outcome], stem: FsPath) -> None:
    """The committed results table (Markdown and CSV) that a change is compared against."""
    head = [
        "problem",
        "method",
        "status",
        "motion_time",
        "worst_ratio",
        "independent_ratio",
        "seconds",
        "message",
    ]
    rows = [
        [
            o.problem,
            o.method,
            o.status,
            o.motion_time,
            o.worst_ratio,
            o.independent_ratio,
            round(o.seconds, 2),
            o.message,
        ]
        for o in outcomes
    ]
    stem.parent.mkdir(parents=True, exist_ok=True)
    with open(stem.with_suffix(".csv"), "w", newline="") as fh:
        csv.writer(fh).writerows([head, *rows])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(_cell(v) for v in r) + " |" for r in rows]
    silent = sum(o.silent_violation for o in outcomes)
    lines += ["", f"Silent violations: {silent} of {len(outcomes)} results."]
    stem.with_suffix(".md").write_text("\n".join(lines) + "\n")


def _cell(v) -> str:
    return "" if v is None else (f"{v:.5f}" if isinstance(v, float) else str(v))


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="benchmarks/robustness_results")
    args = ap.parse_args()
    outcomes = run_suite(args.quick)
    write_table(outcomes, FsPath(args.out))
    print(
        f"wrote {args.out}.md / .csv; silent violations: "
        f"{sum(o.silent_violation for o in outcomes)}"
    )


if __name__ == "__main__":
    main()
