"""Benchmark of the thesis's method (spline + FTM): one full multi-start, and one evaluation.

Elbow robot, parabolic path, medium limits, the thesis's knots (Table 4.3) on its grid of 250
intervals (docs/method.md#end-slopes): the four starts and three restarts of section 4.1, end to
end (PCTOM reference, multi-start, dense certification), with the motions evaluated per second;
then the cost of one evaluation (motion time and constraints, A-8..A-14) per end model and
grid. Each figure is printed beside the one measured before issue 13's third round (the same
commands on this 2-core machine, same day, load 2-3): the code of that round computes the
same motions and constraints bit for bit (tests/test_spline.py), so only the time differs.
The multi-start is run three ways in the same run: the full search as it was (line searches
of 6 bisections, ``resolution=0``) in one process, the default (line searches and walks no
finer than the FTM's tol) in one process, and the default on two worker processes. A noisy
shared machine: compare ratios within one run, not absolute numbers across runs.

    python benchmarks/bench_ftm.py [--end-model jerk|linear] [--grid 250] [--skip-solve]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import spctom_casadi.solvers.ftm.method as ftm_method
from spctom_casadi import PathDynamics, load_limits, load_path, load_robot
from spctom_casadi.solvers.ftm.method import normalizers, reference_pctom, solve_ftm
from spctom_casadi.solvers.ftm.optimizer import minimize_ftm
from spctom_casadi.solvers.ftm.phase_spline import PhaseSpline, SplineProblem

TABLE_4_3 = [0.036, 0.216, 0.492, 0.752, 0.956]  # the parabolic PCTOM's switching points
GRIDS = (100, 250, 1000, 3000)
# Before this round (jerk end model, grid 250): T, motions, wall seconds of the multi-start;
# microseconds per evaluation at GRIDS, per end model
BEFORE_SOLVE = {"jerk": (2.79947, 40958, 26.0), "linear": (3.59050, 41848, 18.9)}
BEFORE_EVAL_US = {"linear": (168, 322, 1110, 3347), "jerk": (292, 508, 1639, 4546)}


def full_solve(dyn, limits, end_model: str, grid: int, workers: int = 1) -> dict:
    """One multi-start, timed end to end."""
    t0 = time.perf_counter()
    traj = solve_ftm(
        dyn,
        limits,
        knots=TABLE_4_3,
        intervals=grid,
        end_model=end_model,
        workers=workers,
        progress=lambda msg: print("    " + msg, flush=True),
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


def _full_search(*args, **kwargs):
    """minimize_ftm as it was: every line search 6 bisections, walks from scale / 16."""
    return minimize_ftm(*args, **(kwargs | {"resolution": 0.0}))


def solve_rows(dyn, limits, end_model: str, grid: int) -> None:
    print(f"multi-start, parabolic medium, {end_model}, grid {grid}:")
    rows = []
    ftm_method.minimize_ftm = _full_search
    try:
        rows.append(("full search, 1 process", full_solve(dyn, limits, end_model, grid)))
    finally:
        ftm_method.minimize_ftm = minimize_ftm
    rows.append(("default, 1 process", full_solve(dyn, limits, end_model, grid)))
    rows.append(("default, 2 processes", full_solve(dyn, limits, end_model, grid, 2)))
    print(f"| run | T [s] | motions | wall [s] | motions / s | back-offs |\n|{'---|' * 6}")
    if grid == 250 and end_model in BEFORE_SOLVE:
        t, n, sec = BEFORE_SOLVE[end_model]
        print(f"| before (full search, 1 process) | {t:.5f} | {n} | {sec:.1f} | {n / sec:.0f} | |")
    for name, r in rows:
        print(
            f"| {name} | {r['T']:.5f} | {r['evaluations']} | {r['seconds']:.1f} "
            f"| {r['per_second']:.0f} | {r['backoffs']} |"
        )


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
        solve_rows(dyn, limits, args.end_model, args.grid)
    print("\none evaluation (time + constraints), median of 200 [us], before -> now:")
    print(f"| end model | {' | '.join(f'N = {n}' for n in GRIDS)} |\n|{'---|' * (len(GRIDS) + 1)}")
    for model in ("linear", "jerk"):
        now = [evaluation_us(dyn, limits, model, n) for n in GRIDS]
        cells = [f"{b} -> {v:.0f}" for b, v in zip(BEFORE_EVAL_US[model], now, strict=True)]
        print(f"| {model} | {' | '.join(cells)} |")


if __name__ == "__main__":
    main()
