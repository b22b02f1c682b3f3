"""Speed overrides mid-motion on the elbow: which re-plans succeed (a robustness sweep).

    python benchmarks/override_sweep.py [--times 0.1,0.3,0.5,0.7,0.9] [--scales 1.01,0.99,0.7,0.4]

The elbow on the parabolic path, medium limits plus a tool-speed limit of 80 % of the
plan's own peak tool speed (so that the plan rides it); at each fraction of the motion time
the plan is re-planned (:func:`spctom_casadi.online.replan`, 20 ms latency) with the tool
speed scaled, and the direct solve from the state there (the plan's tail as the guess) is
tried alone too. Prints one row per (time, scale): the re-plan's motion time, its latency
and its route (a slow-down or a stop within the limits in force before the plan within the
new ones).
Measured 2026-12-21 (t = 0.26 ... 2.33 s, scales 1.01 ... 0.4): every re-plan is planned
and certified. The direct solve from the state fails for most scales below 1 (Ipopt's local
infeasibility), where the PCTOM from the same states within the same limits exists; there
the re-plan slows down or stops first, which costs seconds of planning (docs/online.md).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import spctom_casadi as sc
from spctom_casadi import online, solvers
from spctom_casadi.errors import PlanningError


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--times", default="0.1,0.3,0.5,0.7,0.9")
    ap.add_argument("--scales", default="1.01,0.99,0.7,0.4")
    args = ap.parse_args()
    dyn = sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("parabolic"))
    medium = sc.load_limits("elbow", "medium")
    peak = solvers.solve("ipopt", dyn, medium).dense().tool_speed.max()
    limits = replace(medium, tool_speed_max=0.8 * peak, name="medium + tool speed")
    plan = solvers.solve("ipopt", dyn, limits)
    print(f"plan T = {plan.motion_time:.4f} s, tool speed limit {limits.tool_speed_max:.4f} m/s")
    print("| t [s] | scale | replan | direct solve, tail as guess | PCTOM from the state |")
    print("|---|---|---|---|---|")
    for frac in (float(v) for v in args.times.split(",")):
        t = frac * plan.motion_time
        state = plan.before(t + 0.02).end
        for scale in (float(v) for v in args.scales.split(",")):
            new = replace(limits, tool_speed_max=scale * limits.tool_speed_max, name=f"{scale}")
            tail = plan.after(t + 0.02)
            cells = [
                _try(online.replan, plan, t, new, latency=0.02),
                _try(solvers.solve, "ipopt", dyn, new, start=state, end=plan.end, guess=tail),
                _try(solvers.solve, "pctom", dyn, new.without_rates(), start=state),
            ]
            print(f"| {t:.3f} | {scale:g} | " + " | ".join(cells) + " |", flush=True)


def _try(call, *args, **kwargs) -> str:
    t0 = time.perf_counter()
    try:
        traj = call(*args, **kwargs)
    except PlanningError as err:
        return f"{err.status.value}: {str(err)[-60:]}"
    seconds = time.perf_counter() - t0
    return f"T {traj.motion_time:.4f} s ({seconds:.2f} s{_route(traj)})"


def _route(traj) -> str:
    """How a re-plan got there: straight on, or through a slow-down or a stop first."""
    parts = getattr(traj, "parts", None)
    if parts is None or len(parts) == 2:
        return ""
    return ", a stop first" if parts[1].end.sd == 0.0 else ", a slow-down first"


if __name__ == "__main__":
    main()
