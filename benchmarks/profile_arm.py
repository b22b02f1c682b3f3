"""Where a real arm's PathDynamics and PCTOM spend their time (issue 13), stage by stage.

    pip install -e ".[bench]"          # example-robot-data (the URDFs)
    python benchmarks/profile_arm.py [--arm Panda] [--repeat 5]

For each route to the coefficients, the recursive Newton-Euler (what a URDF robot uses) and
M + Christoffel symbols by AD + G (the model's definition, ``rnea=None``; the route before
issue 13's third round): the SX expressions, the CSE'd Function, the compiled-code lookup
(``compiled_functions``: serializing the Function for its key), the PathDynamics checks, and
the whole build (compiled library cached for the recursive route; the virtual machine for
the other, whose C takes gcc about a minute). Then the PCTOM's first call on the
recursive route, split into the coefficients on the planning grid, the plan (VLC, the
backward and forward passes) and the dense certificate (coefficients on its s-grid, the
samples and their limit ratios). Medians of ``--repeat`` runs, ms; the machine is shared, so
read the shares, not the absolute times.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import sysconfig
import time
from pathlib import Path as FsPath

import casadi as ca
import numpy as np

import spctom_casadi as sc
from spctom_casadi.model.joint_path import waypoint_path
from spctom_casadi.model.urdf import load_urdf
from spctom_casadi.problem.dynamics import FIELDS, check_model_on_path
from spctom_casadi.solvers import compiled
from spctom_casadi.solvers.pctom import plan_pctom

sys.path.insert(0, str(FsPath(__file__).resolve().parent))
from bench_speed import ARMS  # noqa: E402  (the issue's URDFs, tips and waypoints)

FREE = {"check_position_limits": False}  # the issue's waypoints leave the Panda's limits


def timed(stages: dict, name: str, fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    stages.setdefault(name, []).append(time.perf_counter() - t0)
    return out


def build_stages(dyn: sc.PathDynamics, stages: dict) -> None:
    """PathDynamics.__init__'s expensive steps, one by one, on an already built object."""
    exprs = timed(stages, "SX expressions", dyn._expressions, dyn.q_expr)
    fn = timed(stages, "Function (cse)", ca.Function, "f", [dyn.s], exprs, {"cse": True})
    stacked = ca.Function("st", [dyn.s], [ca.densify(ca.vertcat(*fn.call([dyn.s])))])
    # what "auto" does before loading: the key (the Functions serialized, hashed), a stat
    key = timed(stages, "compiled lookup (key)", compiled.library_key, "profile", stacked)
    compiled.cached_library(key)
    timed(stages, "model check (M on 2001 s)", check_model_on_path, dyn)


def route(robot, path, repeat: int, code) -> None:
    stages: dict[str, list[float]] = {}
    dyn = sc.PathDynamics(robot, path, compile=code, **FREE)  # True: the library cached
    for _ in range(repeat):
        build_stages(dyn, stages)
        timed(stages, "whole PathDynamics", sc.PathDynamics, robot, path, compile=code, **FREE)
    label = "recursive Newton-Euler" if robot.rnea is not None else "M, Christoffel, G"
    print(f"  {label}: {dyn.function.n_instructions()} SX instructions, {dyn.code}")
    for name, t in stages.items():
        print(f"    {name:30s} {1e3 * statistics.median(t):8.1f} ms")


def pctom_stages(robot, path, repeat: int) -> None:
    dyn = sc.PathDynamics(robot, path, **FREE)
    limits = robot.limits.planning_limits()
    grid = np.linspace(0.0, 1.0, 1001)
    stages: dict[str, list[float]] = {}
    for _ in range(repeat):
        dyn._memo.clear()  # a first call: no grid remembered
        co = timed(stages, "coefficients, 1001 s", dyn.evaluate, grid)
        traj = timed(stages, "plan (VLC, passes)", plan_pctom, dyn, co, limits)
        dense = timed(stages, "dense: coefficients + samples", traj.dense)
        timed(stages, "check (samples again, ratios)", traj.check)
    print(f"  PCTOM first call, 1000 intervals ({dense.t.size} dense points):")
    for name, t in stages.items():
        print(f"    {name:30s} {1e3 * statistics.median(t):8.1f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arm", default="Panda", choices=sorted(ARMS))
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    root = FsPath(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"
    rel, tip, waypoints = ARMS[args.arm]
    robot = load_urdf(root / "example-robot-data" / "robots" / rel, tip_link=tip)
    path = waypoint_path(args.arm.lower(), np.array(waypoints))
    print(f"{args.arm} ({robot.n} joints, {len(FIELDS)} fields), medians of {args.repeat}:")
    route(robot, path, args.repeat, True)
    # the definition's route on the virtual machine: its C takes gcc about a minute here
    route(dataclasses.replace(robot, rnea=None), path, max(1, args.repeat // 2), False)
    pctom_stages(robot, path, args.repeat)


if __name__ == "__main__":
    main()
