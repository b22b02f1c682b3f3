"""Re-plan latency: a plan being executed, re-planned from its first node 20 ms or more ahead.

    pip install -e ".[bench]"          # example-robot-data, for the UR5
    python benchmarks/bench_replan.py [--times 0.1,0.3,0.5,0.7,0.9] [--repeat 3]

Cases: the elbow on the parabolic path (medium limits, the default plan) and the UR5 of
example-robot-data on the README's weld line (pose IK, URDF torque, position and velocity
limits, 10 x effort per second torque rate, 0.5 m/s tool speed). For each, the plan is
solved once, then re-planned (:func:`spctom_casadi.online.replan`, 20 ms latency) at the
given fractions of its motion time, with unchanged limits and with torque-rate limits 20 %
higher, and stopped there (:func:`spctom_casadi.online.stop`). "new node": a re-plan at a
node no earlier one joined at (what a controller re-planning at a new instant gets: the NLP
of the plan's intervals from there is built first, the libraries are compiled); "warm": the
same re-plan again (that NLP built). Every figure is the wall time of the whole call:
the cut, the solve, the splice and its certificate. Targets (issue 23): the elbow <= 50 ms,
the UR5 weld line <= 150 ms per warm re-plan.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import spctom_casadi as sc
from spctom_casadi import online, solvers
from spctom_casadi.errors import PlanningError

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "docs" / "examples"))
from ur5_online import UR5, weld_problem  # noqa: E402  (the worked example's problem)


def cases():
    elbow = sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("parabolic"))
    yield "elbow parabolic", elbow, sc.load_limits("elbow", "medium"), 50.0
    if not UR5.is_file():
        print(f"(no UR5: {UR5} missing; pip install example-robot-data)", file=sys.stderr)
        return
    yield "UR5 weld line", *weld_problem(), 150.0


def timed(call) -> tuple[float, object]:
    t0 = time.perf_counter()
    out = call()
    return 1e3 * (time.perf_counter() - t0), out


def run_case(name, dyn, limits, target, fractions, repeat) -> None:
    plan = solvers.solve("ipopt", dyn, limits)
    N, softer = plan.t.size - 1, limits.scale_jerk(1.2)
    kinds = {
        "same limits": lambda t: online.replan(plan, t, latency=0.02),
        "jerk x1.2": lambda t: online.replan(plan, t, softer, latency=0.02),
        "stop": lambda t: online.stop(plan, t, latency=0.02),
        # the route before the warm start, in the same run: the join at t + latency, the
        # plan's N over the rest, cold from the plan's rest (``intervals`` given)
        "same limits, cold": lambda t: online.replan(plan, t, latency=0.02, intervals=N),
        "jerk x1.2, cold": lambda t: online.replan(plan, t, softer, latency=0.02, intervals=N),
        "stop, cold": lambda t: online.stop(plan, t, latency=0.02, intervals=N),
    }
    print(f"\n{name}: plan T = {plan.motion_time:.4f} s, N = {plan.t.size - 1}")
    print("| re-plan | new node [ms] | warm median [ms] | warm max [ms] | iterations | T after |")
    print("|---|---|---|---|---|---|")
    step, failed = plan.motion_time / N, []
    for index, (kind, call) in enumerate(kinds.items()):
        first, warm, its, Ts = [], [], [], []
        for f in fractions:
            t = f * plan.motion_time
            # two nodes later per kind: a node no earlier re-plan joined at, so its grid
            # (the plan's intervals from there) has no NLP built in the process yet
            later = t + 2 * (index + 1) * step
            try:
                first.append(timed(lambda later=later, call=call: call(later))[0])
            except PlanningError as err:  # the old route, from inside an interval
                failed.append(f"{kind} at t = {later:.4f} s: {err.status.value}")
            call(t)  # the grid of t built
            for _ in range(repeat):
                ms, out = timed(lambda t=t, call=call: call(t))
                warm.append(ms)
            its.append(out.parts[-1].info.ipopt_iterations)
            Ts.append(out.motion_time)
        print(
            f"| {kind} | {statistics.median(first):.0f} | {statistics.median(warm):.0f} | "
            f"{max(warm):.0f} | {min(its)}-{max(its)} | {min(Ts):.4f}-{max(Ts):.4f} |"
        )
    print(f"target: warm re-plan <= {target:.0f} ms")
    for line in failed:
        print(f"no plan (not in the new-node column): {line}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--times", default="0.1,0.3,0.5,0.7,0.9", help="fractions of T")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    fractions = [float(v) for v in args.times.split(",")]
    # the machine's pace in this run: the elbow's default plan, repeated (a shared 2-core
    # machine varies 2-3x between runs; the iterations do not)
    elbow = sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("parabolic"))
    medium = sc.load_limits("elbow", "medium")
    solvers.solve("ipopt", elbow, medium)
    pace = statistics.median(
        timed(lambda: solvers.solve("ipopt", elbow, medium))[0] for _ in range(3)
    )
    print(f"pace: the elbow's default plan (repeated) takes {pace:.0f} ms in this run")
    for case in cases():
        run_case(*case, fractions, args.repeat)


if __name__ == "__main__":
    main()
