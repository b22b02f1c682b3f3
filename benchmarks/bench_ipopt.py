"""Benchmark of the Ipopt transcription: build, first solve, re-solve with new jerk limits.

Elbow robot, parabolic path, medium limits, N = 200 (issue 4), on whatever machine runs it;
compare the ratios of one run, not absolute numbers across runs (a noisy 2-core machine).

    python benchmarks/bench_ipopt.py [--intervals 200] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import spctom_casadi as sc
from spctom_casadi.solvers.quintic import stretch_to_limits
from spctom_casadi.solvers.transcription import Transcription

VARIANTS = {
    "spline (default)": {},
    "constant pseudo-jerk": {"control": "constant"},
    "spline + expand": {"ipopt_options": {"expand": True}},
    "exact coefficients": {"coefficients": "exact"},
}


def run(variant: dict, dyn, guess, medium, high, repeat: int, N: int) -> dict:
    rows = {"build": [], "first": [], "resolve": [], "T": None}
    for _ in range(repeat):
        t0 = time.perf_counter()
        tr = Transcription(dyn, N, **variant)
        rows["build"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        rows["T"] = tr.solve(medium, guess).motion_time
        rows["first"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        tr.solve(high)  # warm: from the medium solution, the re-plan of an on-line use
        rows["resolve"].append(time.perf_counter() - t0)
    return {k: statistics.median(v) if isinstance(v, list) else v for k, v in rows.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--intervals", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-exact", action="store_true")
    args = ap.parse_args()
    dyn = sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("parabolic"))
    medium, high = sc.load_limits("elbow", "medium"), sc.load_limits("elbow", "high")
    guess = stretch_to_limits(dyn, medium)
    print(f"elbow/parabolic, N = {args.intervals}, median of {args.repeat} (seconds)")
    print(f"{'variant':<22}{'build':>8}{'first solve':>13}{'re-solve':>10}{'T [s]':>10}")
    for name, variant in VARIANTS.items():
        if args.skip_exact and "exact" in name:
            continue
        r = run(variant, dyn, guess, medium, high, args.repeat, args.intervals)
        print(f"{name:<22}{r['build']:8.3f}{r['first']:13.3f}{r['resolve']:10.3f}{r['T']:10.5f}")


if __name__ == "__main__":
    main()
