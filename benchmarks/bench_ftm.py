"""Benchmark of the thesis's method (spline + FTM): one full multi-start, and one evaluation.

Elbow robot, parabolic path, medium limits, the thesis's knots (Table 4.3) on its grid of 250
intervals (docs/method.md#end-slopes): the four starts and three restarts of section 4.1, end to
end (PCTOM reference, multi-start, dense certification), with the motions evaluated per second;
then the cost of one evaluation (motion time and constraints, A-8..A-14) per end model and
grid. A noisy 2-core machine: compare ratios within one run, not absolute numbers across runs.

    python benchmarks/bench_ftm.py [--end-model jerk|linear] [--grid 250] [--skip-solve]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from spctom_casadi import PathDynamics, load_limits, load_path, load_robot
from spctom_casadi.solvers.ftm.method import normalizers, reference_pctom, solve_ftm
from spctom_casadi.solvers.ftm.phase_spline import PhaseSpline, SplineProblem

TABLE_4_3 = [0.036, 0.216, 0.492, 0.752, 0.956]  # the parabolic PCTOM's switching points


def full_solve(dyn, limits, end_model: str, grid: int) -> dict:
    """One multi-start, timed end to end."""
    t0 = time.perf_counter()
    traj = solve_ftm(
        dyn,
        limits,
        knots=TABLE_4_3,
        intervals=grid,
        end_model=end_model,
        progress=lambda msg: print("  " + msg, flush=True),
    )
    seconds = time.perf_counter() - t0
    info = traj.info
    return {
        "T": traj.motion_time,
        "seconds": seconds,
        "evaluations": info.evaluations,
        "per_second": info.evaluations / seconds,
        "backoffs": info.backoffs,
    }


def evaluation_us(dyn, limits, end_model: str, grid: int, repeat: int = 200) -> float:
    """Median microseconds of one fresh evaluation (motion, time and constraints)."""
    pctom = reference_pctom(dyn, limits, 250)
    scale = normalizers(pctom, np.array(TABLE_4_3), 0.004)
    problem = SplineProblem(
        dyn, limits, PhaseSpline(TABLE_4_3, end_model), scale, grid, cancel_mode=end_model == "jerk"
    )
    rng = np.random.default_rng(0)
    xs = 0.4 + 0.01 * rng.standard_normal((repeat, scale.size))  # nearby points, as the FTM's
    times = []
    for x in xs:
        t0 = time.perf_counter()
        problem.time(x)
        problem.constraints(x)
        times.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--end-model", default="jerk", choices=("jerk", "linear"))
    ap.add_argument("--grid", type=int, default=250)
    ap.add_argument("--skip-solve", action="store_true", help="only the per-evaluation costs")
    args = ap.parse_args()
    dyn = PathDynamics(load_robot("elbow"), load_path("parabolic"))
    limits = load_limits("elbow", "medium")
    if not args.skip_solve:
        print(f"multi-start, parabolic medium, {args.end_model}, grid {args.grid}:")
        r = full_solve(dyn, limits, args.end_model, args.grid)
        print(
            f"T = {r['T']:.4f} s in {r['seconds']:.1f} s wall, {r['evaluations']} motions "
            f"({r['per_second']:.0f} per second), {r['backoffs']} back-offs"
        )
    print("one evaluation (time + constraints), median of 200 [us]:")
    print(f"{'end model':>10} " + " ".join(f"{n:>8}" for n in (100, 250, 1000, 3000)))
    for model in ("linear", "jerk"):
        row = [evaluation_us(dyn, limits, model, n) for n in (100, 250, 1000, 3000)]
        print(f"{model:>10} " + " ".join(f"{v:8.0f}" for v in row))


if __name__ == "__main__":
    main()
