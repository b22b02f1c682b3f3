"""Speed on paths never planned before: what a user gets, beside the repeated path, with
toppra (+ pinocchio for the arms) timed on the same path in the same run.

    pip install -e ".[bench]"          # toppra, pin, example-robot-data
    python benchmarks/bench_new_paths.py [--paths 5] [--arms UR5,Panda] [--retime 5,10,20,40,80]
        [--mesh-check] [--cache DIR]

Cases:
- example-robot-data's UR5 and Panda on random 4-waypoint paths inside the joint position
  limits (``waypoint_path(..., position_limits=robot.limits)``, waypoints uniform in the
  middle 70 % of each joint's range, clipped to +-3 rad), torque limits from the URDF
  efforts, torque rate 10 x effort per second, URDF velocity limits. "smooth": from
  ``PathDynamics`` to the certified Ipopt plan (the ``spctom solve`` default); "PCTOM": from
  ``PathDynamics`` to the certified PCTOM (torque and velocity). toppra: TOPPRA (seidel) on its
  own spline through 2001 samples of our q(s), torque by pinocchio's rnea, velocity limits.
- plain retiming, 7 joints, velocity 2, acceleration 5, jerk 50, random-walk waypoints (steps
  uniform in +-0.25 rad per joint), m waypoints: ``sc.retime`` (Ipopt); toppra with velocity
  and acceleration limits on its own spline through 2001 samples of our q(s).

What is compiled when: a warm-up plans one other path of each robot with ``compile=True``
first (the robot's coefficient library and the NLP pieces of its problem shape, as a user's
first run starts them in the background or ``spctom compile`` builds them), so the "new
path" figures are those of a path never planned before on a robot whose libraries exist;
"repeated" plans the same path again in the same process. ``--cache DIR`` points
XDG_CACHE_HOME at DIR (default: a new temporary folder, so nothing of an earlier run is
reused). The machine is noisy: read the ratios of one run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path as FsPath

import numpy as np

sys.path.insert(0, str(FsPath(__file__).resolve().parent))

TARGETS = {
    "smooth": "median <= 15x, worst <= 25x",
    "PCTOM": "median <= 1.5x",
    "retime": "<= 20x at every m, <= 60 iterations, time(80) / time(10) <= 10",
}


def timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return time.perf_counter() - t0, out


def best_of(fn, repeat: int = 3) -> tuple[float, object]:
    """The median of ``repeat`` timed calls (toppra's: it plans a path anew every call)."""
    runs = [timed(fn) for _ in range(repeat)]
    return statistics.median(t for t, _ in runs), runs[-1][1]


def random_arm_path(robot, seed: int):
    from spctom_casadi.model.joint_path import waypoint_path

    rng = np.random.default_rng(seed)
    lim = robot.limits
    lo, hi = np.maximum(lim.lower, -3.0), np.minimum(lim.upper, 3.0)
    waypoints = lo + (hi - lo) * (0.15 + 0.7 * rng.random((4, robot.n)))
    return waypoint_path(f"random-{seed}", waypoints, position_limits=lim)


def toppra_run(samples, s, constraints) -> float:
    """TOPPRA on its own spline through ``samples`` of q(s): the motion time."""
    import toppra

    path = toppra.SplineInterpolator(s, samples)
    grid = np.linspace(0.0, 1.0, 1001)
    algo = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel")
    _, sd, _ = algo.compute_parameterization(0.0, 0.0)
    sd = np.sqrt(np.maximum(np.asarray(sd) ** 2, 0.0))
    return float(np.sum(2 * np.diff(grid) / (sd[:-1] + sd[1:])))


def arm(name: str, args, rows: list) -> None:
    from bench_speed import ARMS, pinocchio_toppra, robots_root, smooth_limits

    import spctom_casadi as sc
    from spctom_casadi.model.urdf import load_urdf
    from spctom_casadi.solvers.pctom import solve_pctom
    from spctom_casadi.solvers.transcription import solve_ipopt

    rel, tip, _ = ARMS[name]
    urdf = robots_root() / rel
    robot = load_urdf(urdf, tip_link=tip)
    torque = robot.limits.planning_limits()
    smooth = smooth_limits(torque)
    warm = sc.PathDynamics(robot, random_arm_path(robot, 1000), compile=True)
    solve_ipopt(warm, smooth, compile=True)  # the robot's and the shape's libraries
    s = np.linspace(0.0, 1.0, 2001)
    for k in range(args.paths):
        path = random_arm_path(robot, k)

        def smooth_plan(path=path):
            return solve_ipopt(sc.PathDynamics(robot, path), smooth)

        def pctom_plan(path=path):
            return solve_pctom(sc.PathDynamics(robot, path), torque, intervals=1000)

        t_new, traj = timed(smooth_plan)
        t_again, _ = timed(smooth_plan)
        t_pctom, pc = timed(pctom_plan)
        q = sc.PathDynamics(robot, path).evaluate(s).q
        run, _ = pinocchio_toppra(urdf, robot.n, q, s, torque)
        t_top, T_top = best_of(run)
        info = traj.info
        rows.append(
            {
                "case": f"{name} path {k}",
                "new": t_new,
                "again": t_again,
                "pctom": t_pctom,
                "toppra": t_top,
                "iterations": info.ipopt_iterations,
                "note": f"T {traj.motion_time:.4f} s ({info.nlp_code}); PCTOM T "
                f"{pc.motion_time:.5f} vs toppra {T_top:.5f}",
            }
        )
        print_row(rows[-1])


def random_walk(m: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.uniform(-0.25, 0.25, (m, 7)), axis=0)


def retime_rows(args, rows: list) -> None:
    from toppra.constraint import (
        DiscretizationType,
        JointAccelerationConstraint,
        JointVelocityConstraint,
    )

    import spctom_casadi as sc
    from spctom_casadi.model.joint_path import waypoint_path
    from spctom_casadi.problem.dynamics import PathDynamics
    from spctom_casadi.retime import kinematic_robot

    limits = {"velocity": 2.0, "acceleration": 5.0, "jerk": 50.0}
    # the 7-joint identity robot's library and its shape's NLP pieces
    PathDynamics(kinematic_robot(7), waypoint_path("warm-up", random_walk(6, 999)), compile=True)
    sc.retime(random_walk(6, 999), compile=True, **limits)
    one = np.ones(7)
    constraints = [
        JointVelocityConstraint(np.column_stack([-2 * one, 2 * one])),
        JointAccelerationConstraint(
            np.column_stack([-5 * one, 5 * one]), DiscretizationType.Interpolation
        ),
    ]
    s = np.linspace(0.0, 1.0, 2001)
    for m in [int(v) for v in args.retime.split(",") if v]:
        waypoints = random_walk(m, m)
        t_new, traj = timed(sc.retime, waypoints, **limits)
        t_again, _ = timed(sc.retime, waypoints, **limits)
        q = PathDynamics(kinematic_robot(7), waypoint_path("q", waypoints)).evaluate(s).q
        t_top, T_top = best_of(lambda q=q: toppra_run(q, s, constraints))
        info = traj.info.solver
        note = f"T {traj.motion_time:.4f} s, N = {info.intervals} ({info.nlp_code})"
        if args.mesh_check:
            fine = sc.retime(waypoints, intervals=4 * info.intervals, **limits)
            note += f", T / T(4N) - 1 = {traj.motion_time / fine.motion_time - 1:+.2e}"
        rows.append(
            {
                "case": f"retime m = {m}",
                "new": t_new,
                "again": t_again,
                "pctom": float("nan"),
                "toppra": t_top,
                "iterations": info.ipopt_iterations,
                "note": note + f"; toppra T (v, a only) {T_top:.4f}",
            }
        )
        print_row(rows[-1])


def print_row(r: dict) -> None:
    pctom = "" if np.isnan(r["pctom"]) else f"{r['pctom'] / r['toppra']:.1f}x"
    print(
        f"| {r['case']} | {r['new']:.3f} s, {r['new'] / r['toppra']:.1f}x | "
        f"{r['again']:.3f} s, {r['again'] / r['toppra']:.1f}x | {pctom} | "
        f"{1e3 * r['toppra']:.1f} ms | {r['iterations']} | {r['note']} |",
        flush=True,
    )


def summary(rows: list) -> None:
    print("\n| group | new path: median / worst x toppra | repeated | PCTOM median | target |")
    print("|---|---|---|---|---|")
    groups = {}
    for r in rows:
        groups.setdefault(r["case"].split(" ")[0], []).append(r)
    for name, rs in groups.items():
        new = [r["new"] / r["toppra"] for r in rs]
        again = [r["again"] / r["toppra"] for r in rs]
        pc = [r["pctom"] / r["toppra"] for r in rs if not np.isnan(r["pctom"])]
        pctom = f"{statistics.median(pc):.2f}x" if pc else ""
        target = TARGETS["retime"] if name == "retime" else TARGETS["smooth"]
        extra = ""
        if name == "retime" and len(rs) > 1:
            by_m = {int(r["case"].split("= ")[1]): r["new"] for r in rs}
            if 10 in by_m and 80 in by_m:
                extra = f"; time(80) / time(10) = {by_m[80] / by_m[10]:.1f}"
            extra += f"; iterations {min(r['iterations'] for r in rs)}-"
            extra += f"{max(r['iterations'] for r in rs)}"
        print(
            f"| {name} | {statistics.median(new):.1f}x / {max(new):.1f}x{extra} | "
            f"{statistics.median(again):.1f}x | {pctom} | {target}; PCTOM "
            f"{TARGETS['PCTOM'] if pc else ''} |"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", type=int, default=5)
    ap.add_argument("--arms", default="UR5,Panda")
    ap.add_argument("--retime", default="5,10,20,40,80")
    ap.add_argument("--mesh-check", action="store_true", help="also each retime on 4N")
    ap.add_argument("--cache", default=None, help="XDG_CACHE_HOME (default: a new folder)")
    args = ap.parse_args()
    os.environ["XDG_CACHE_HOME"] = args.cache or tempfile.mkdtemp(prefix="spctom_bench_")
    print(f"cache: {os.environ['XDG_CACHE_HOME']}; load {os.getloadavg()[0]:.2f}")
    print("| case | new path | repeated | PCTOM, new | toppra | it. | notes |")
    print("|---|---|---|---|---|---|---|")
    rows: list = []
    for name in [a for a in args.arms.split(",") if a]:
        arm(name, args, rows)
    retime_rows(args, rows)
    summary(rows)


if __name__ == "__main__":
    main()
