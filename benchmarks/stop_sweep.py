"""Stops along the path from a plan being executed: each start's stop beside the one kept.

    python benchmarks/stop_sweep.py [--times 0.05,0.1,...,0.9] [--intervals 200] [--ur5]

The elbow on the parabolic path, medium limits (``--ur5``: the README's UR5 weld line too,
example-robot-data installed), planned on ``--intervals``; at each fraction of its motion
time it is stopped (:func:`spctom_casadi.online.stop`, 20 ms latency), and the two starts
the stop may use are solved alone from the same state on the same grid: the plan's rest
and the PCTOM's fastest stop (the solver's own start between the states). Prints one row
per time: each start's stopping time and Ipopt iterations, the stop kept, where it starts
and ends along the path, and the wall time of the whole call. Measured 2026-12-21
(docs/online.md): on the elbow the rest's start stays near the plan's own braking for the
end of the path at 0.3 / 0.5 / 0.6 T (1.682 / 1.170 / 0.954 s), where the PCTOM's start
stops in 1.039 / 0.925 / 0.617 s (2026-12-22, its bisection on a coarser grid: 1.039 /
0.609 / 0.617 s).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import spctom_casadi as sc
from spctom_casadi import online, solvers
from spctom_casadi.errors import PlanningError
from spctom_casadi.problem.states import stop_at

TIMES = "0.05,0.1,0.15,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9"


def alone(dyn, limits, head, intervals: int, **guess) -> str:
    """The stop from ``head``'s end on ``intervals`` from one start: time and iterations."""
    try:
        stop = solvers.solve(
            "ipopt", dyn, limits, start=head.end, end=stop_at(), intervals=intervals, **guess
        )
    except PlanningError as err:
        return f"none ({err.status.value})"
    return f"{stop.motion_time:.4f} s, {stop.info.ipopt_iterations} it."


def sweep(name: str, dyn, limits, intervals: int, times: list[float]) -> None:
    plan = solvers.solve("ipopt", dyn, limits, intervals=intervals)
    print(f"\n{name}: plan T = {plan.motion_time:.4f} s, N = {intervals}")
    print("| t / T | from the rest | from the PCTOM's stop | kept | s: join -> rest | wall [ms] |")
    print("|---|---|---|---|---|---|")
    for f in times:
        t0 = time.perf_counter()
        spliced = online.stop(plan, f * plan.motion_time, latency=0.02)
        ms = 1e3 * (time.perf_counter() - t0)
        head, stop = spliced.parts[0], spliced.parts[-1]
        grid = stop.t.size - 1
        rest = alone(dyn, limits, head, grid, guess=plan.after(head.t[-1]))
        pctom = alone(dyn, limits, head, grid)
        print(
            f"| {f:g} | {rest} | {pctom} | {stop.motion_time:.4f} s | "
            f"{stop.s[0]:.4f} -> {stop.s[-1]:.4f} | {ms:.0f} |"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--times", default=TIMES, help="fractions of the plan's motion time")
    ap.add_argument("--intervals", type=int, default=200)
    ap.add_argument("--ur5", action="store_true", help="the UR5 weld line too")
    args = ap.parse_args()
    times = [float(v) for v in args.times.split(",")]
    elbow = sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("parabolic"))
    sweep("elbow parabolic", elbow, sc.load_limits("elbow", "medium"), args.intervals, times)
    if args.ur5:
        sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "docs" / "examples"))
        from ur5_online import weld_problem

        dyn, limits = weld_problem()[:2]
        sweep("UR5 weld line", dyn, limits, args.intervals, times)


if __name__ == "__main__":
    main()
