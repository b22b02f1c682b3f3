"""The UR5 weld line re-planned in motion: a speed override 100 % -> 40 % at 0.3 s, back to
100 % at 0.6 s, then a stop requested at 0.8 s, each re-planned from the first node of the plan
20 ms or more ahead.

    pip install . example-robot-data
    python docs/examples/ur5_online.py [--plot ur5_online.png]

The plan is the reference a 1 kHz controller reads (`Trajectory.resample(1000)`); at each
event the planner takes the state the robot will be in 20 ms later on the current plan and
splices the new plan in there (docs/online.md). A speed override scales the joint velocity
and tool speed limits; the torque and torque-rate limits are the actuators' and stay. The
spliced motion is certified part by part, each against the limits in force, and is
continuous in q, qd and qdd at every join. Printed: each event's latency and join state.
"""

from __future__ import annotations

import argparse
import sysconfig
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from spctom_casadi import online, solvers
from spctom_casadi.batch.problem import Problem

HERE = Path(__file__).resolve().parent
UR5 = (
    Path(sysconfig.get_paths()["purelib"])
    / "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
)
LATENCY = 0.02  # s: the new plan takes over at the first node this far ahead or more
EVENTS = ((0.3, "override", 0.4), (0.6, "override", 1.0), (0.8, "stop", None))
RATE_HZ = 1000


def weld_problem():
    """The README's UR5 weld line: its PathDynamics and limits."""
    problem = Problem(
        path=str(HERE / "ur5_weld.toml"),
        robot=str(UR5),
        tip="tool0",
        limits_file=str(HERE / "ur5_limits.toml"),
        tool_speed=0.5,
    )
    robot = problem.load_robot()
    return problem.dynamics(robot), problem.limits_for(robot)


def overridden(limits, scale: float):
    """The limits at a speed override: velocity-type limits scaled, actuator limits kept."""
    return replace(
        limits,
        velocity_max=None if limits.velocity_max is None else scale * limits.velocity_max,
        tool_speed_max=None if limits.tool_speed_max is None else scale * limits.tool_speed_max,
        name=f"override {scale:.0%}",
    )


def run(events=EVENTS):
    """The plan, then each event's re-plan; returns the final spliced plan and the log."""
    dyn, limits = weld_problem()
    plan = solvers.solve("ipopt", dyn, limits)
    log = [("plan", 0.0, plan.motion_time, None)]
    for t, kind, scale in events:
        t0 = time.perf_counter()
        if kind == "stop":
            plan = online.stop(plan, t, latency=LATENCY)
        else:
            plan = online.replan(plan, t, overridden(limits, scale), latency=LATENCY)
        log.append((f"{kind} {scale:.0%}" if scale else kind, t, time.perf_counter() - t0, plan))
    return plan, log


def figure(plan, events, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    smp = plan.resample(RATE_HZ)
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    ax[0].plot(smp.t, smp.tool_speed, color="k")
    for part in plan.parts:
        ax[0].hlines(part.limits.tool_speed_max, part.t[0], part.t[-1], colors="r", ls="--")
    ax[0].set_ylabel("tool speed [m/s]")
    for k in range(smp.torque.shape[1]):
        ax[1].plot(
            smp.t, smp.torque[:, k] / plan.limits.torque_max[k], lw=1, label=f"joint {k + 1}"
        )
        ax[2].plot(smp.t, smp.torque_rate[:, k] / plan.limits.jerk_max[k], lw=1)
    ax[1].set_ylabel("torque / limit")
    ax[2].set_ylabel("torque rate / limit")
    ax[1].legend(ncol=3, fontsize=8)
    for a in ax:
        for t, _kind, _scale in events:
            a.axvline(t, color="0.6", lw=0.8)
        for t in plan.joins:
            a.axvline(t, color="b", lw=0.6, ls=":")
    ax[2].set_xlabel("t [s] (grey: re-plan requested, blue dotted: where the new plan starts)")
    fig.suptitle("UR5 weld line: override 100 -> 40 -> 100 %, then a stop")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plot", help="write the figure (PNG)")
    args = ap.parse_args()
    plan, log = run()
    print("| event | requested at [s] | latency [ms] | motion time after [s] |")
    print("|---|---|---|---|")
    for kind, t, seconds, after in log[1:]:
        print(f"| {kind} | {t:.2f} | {1e3 * seconds:.0f} | {after.motion_time:.4f} |")
    c = plan.check_result
    print(
        f"stopped at s = {plan.s[-1]:.4f} (t = {plan.t[-1]:.4f} s); joins at "
        f"{np.round(plan.joins, 4).tolist()} s; worst ratios "
        + ", ".join(f"{k} {v:.4f}" for k, v in c.ratios.items())
    )
    if args.plot:
        figure(plan, EVENTS, args.plot)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
