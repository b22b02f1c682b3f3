"""Benchmark: plain retiming (velocity + acceleration limits only) against toppra's TOPPRA.

    python benchmarks/bench_retime_toppra.py [--runs 3] [--grid 1000] [--seeds 0 1 2]

Paths: random 7-joint waypoint paths (6 waypoints uniform in [-2, 2] rad, the natural quintic
spline of ``waypoint_path``), limits velocity 1..3 rad/s and acceleration 2..6 rad/s^2 per
joint (as tests/test_retime.py). Ours: ``spctom_casadi.retime`` (the PCTOM on the
identity-dynamics robot, certificate included). toppra (the ``compare`` extra, a measuring
stick only): TOPPRA with ``JointVelocityConstraint`` and ``JointAccelerationConstraint``
(interpolation discretization) on the same grid, on a path object returning our exact q, q',
q'' (:func:`bench_urdf_toppra.exact_path`). Printed: both motion times, their ratio (the two
use the same rows on the same grid: expected equal to ~1e-5) and median wall times (ours:
path coefficients, planning and certificate; toppra's: planning on the built path).
"""

from __future__ import annotations

import argparse

import numpy as np
from bench_urdf_toppra import exact_path, median_s

from spctom_casadi.model.joint_path import waypoint_path
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.retime import kinematic_robot, retime


def problem(seed: int):
    rng = np.random.default_rng(seed)
    wp = rng.uniform(-2.0, 2.0, (6, 7))
    return waypoint_path(f"random-{seed}", wp), rng.uniform(1, 3, 7), rng.uniform(2, 6, 7)


def toppra_time(dyn: PathDynamics, v, a, n_grid: int) -> float:
    import toppra
    from toppra.constraint import (
        DiscretizationType,
        JointAccelerationConstraint,
        JointVelocityConstraint,
    )

    constraints = [
        JointVelocityConstraint(np.column_stack([-v, v])),
        JointAccelerationConstraint(np.column_stack([-a, a]), DiscretizationType.Interpolation),
    ]
    grid = np.linspace(0.0, 1.0, n_grid + 1)
    algo = toppra.algorithm.TOPPRA(constraints, exact_path(dyn), gridpoints=grid)
    _, sd, _ = algo.compute_parameterization(0.0, 0.0)
    return float(np.sum(2 * np.diff(grid) / (sd[:-1] + sd[1:])))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--grid", type=int, default=1000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = ap.parse_args()
    print("seed | ours T [s] | toppra T [s] | ratio | ours wall [s] | toppra wall [s]")
    for seed in args.seeds:
        path, v, a = problem(seed)
        t_ours, traj = median_s(
            lambda: retime(path, velocity=v, acceleration=a, intervals=args.grid),  # noqa: B023
            args.runs,
        )
        dyn = PathDynamics(kinematic_robot(7), path)  # toppra's path object reads it
        t_top, T_top = median_s(lambda: toppra_time(dyn, v, a, args.grid), args.runs)  # noqa: B023
        T = traj.motion_time
        print(f"{seed} | {T:.6f} | {T_top:.6f} | {T / T_top:.6f} | {t_ours:.3f} | {t_top:.3f}")


if __name__ == "__main__":
    main()
