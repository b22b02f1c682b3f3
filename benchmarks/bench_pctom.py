"""Benchmark: the PCTOM solver on 1000 grid intervals, and toppra's TOPPRA on the same data.

    /work/venv/bin/python benchmarks/bench_pctom.py [--runs 7] [--grid 1000]

For each thesis case (elbow parabolic, elbow circular, SCORBOT line) it prints the median over
``--runs`` of: ``solve_pctom`` end to end (coefficient evaluation, planning and the dense
certification included), its planning passes alone on precomputed coefficients, and, when
``toppra`` is importable, toppra's TOPPRA (seidel LP solver) fed the very same A, B, Cg arrays
on the same grid through a small custom constraint, in both of toppra's discretizations:
"interpolation" (torque rows at both ends of each step, the scheme solve_pctom uses) and
"collocation" (rows at the nodes only); then both between moving boundary states (the
PCTOM's ``start``/``end``, toppra's ``sd_start``/``sd_end``). toppra is a measuring stick
only, never a dependency of the package; install it with ``pip install toppra``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from spctom_casadi import PathDynamics, load_limits, load_path, load_robot
from spctom_casadi.solvers.pctom import plan_pctom, solve_pctom

CASES = [("elbow", "parabolic"), ("elbow", "circular"), ("scorbot", "line")]


def median_ms(fn, runs: int) -> tuple[float, object]:
    """Median wall time of ``fn()`` in ms over ``runs`` calls, and the last result."""
    times, out = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        times.append(1e3 * (time.perf_counter() - t0))
    return statistics.median(times), out


def toppra_solver(co, limits, interpolate: bool, sd_start: float = 0.0, sd_end: float = 0.0):
    """A callable running TOPPRA on our coefficients; returns its motion time (or NaN)."""
    import toppra
    from toppra.constraint import DiscretizationType, LinearConstraint
    from toppra.constraint import canlinear_colloc_to_interpolate as to_interp

    n = co.A.shape[1]
    F = np.vstack([np.eye(n), -np.eye(n)])
    g = np.concatenate([limits.torque_max, -limits.torque_min])

    class ArrayTorque(LinearConstraint):
        """T = A u + B x + Cg in [T_min, T_max], from arrays on the grid (no inv_dyn calls)."""

        def __init__(self):
            super().__init__()
            self.identical = True
            self.set_discretization_type(
                DiscretizationType.Interpolation if interpolate else DiscretizationType.Collocation
            )

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            params = (co.A, co.B, co.Cg, F, g, None, None)
            return to_interp(*params, gridpoints, identical=True) if interpolate else params

    path = toppra.SplineInterpolator(co.s, co.q)  # only its interval is used

    def run() -> float:
        algo = toppra.algorithm.TOPPRA(
            [ArrayTorque()], path, gridpoints=co.s, solver_wrapper="seidel"
        )
        _, sd, _ = algo.compute_parameterization(sd_start, sd_end)
        if sd is None:
            return float("nan")
        sd = np.sqrt(np.maximum(np.asarray(sd) ** 2, 0.0))
        return float(np.sum(2 * np.diff(co.s) / (sd[:-1] + sd[1:])))

    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--grid", type=int, default=1000)
    args = ap.parse_args()
    try:
        import toppra  # noqa: F401

        have_toppra = True
    except ImportError:
        have_toppra = False
        print("toppra not installed")
    N = args.grid
    for robot, name in CASES:
        dyn = PathDynamics(load_robot(robot), load_path(name))
        limits = load_limits(robot).torque_only()
        t_full, traj = median_ms(lambda: solve_pctom(dyn, limits, intervals=N), args.runs)  # noqa: B023
        co = dyn.evaluate(np.linspace(0.0, 1.0, N + 1))
        t_eval, _ = median_ms(lambda: dyn.evaluate(co.s), args.runs)  # noqa: B023
        t_plan, _ = median_ms(lambda: plan_pctom(dyn, co, limits), args.runs)  # noqa: B023
        print(
            f"{robot} {name}, {N} intervals: PCTOM T = {traj.motion_time:.5f} s; "
            f"solve_pctom {t_full:.1f} ms (evaluation {t_eval:.1f} ms, planning {t_plan:.1f} "
            f"ms, the rest the dense check)"
        )
        if not have_toppra:
            continue
        for interpolate, label in ((True, "interpolation"), (False, "collocation")):
            t_top, T_top = median_ms(toppra_solver(co, limits, interpolate), args.runs)
            print(
                f"    toppra TOPPRA ({label}): T = {T_top:.5f} s, {t_top:.1f} ms; "
                f"toppra / our planning = {t_top / t_plan:.2f}, "
                f"toppra / solve_pctom = {t_top / t_full:.2f}"
            )
        boundary_speeds(dyn, limits, N, 1)


# (s_start, sd_start, s_end, sd_end): moving starts and ends, as toppra's sd_start / sd_end
STATES = [(0.0, 0.3, 1.0, 0.0), (0.2, 0.4, 0.9, 0.2), (0.0, 0.0, 0.6, 0.5)]


def boundary_speeds(dyn, limits, N: int, runs: int) -> None:
    """The PCTOM between moving states against toppra's with the same boundary speeds, on
    the same grid over [s_start, s_end] and the same coefficients (interpolation)."""
    from spctom_casadi.problem.states import State

    for s0, sd0, s1, sd1 in STATES:
        start, end = State(s0, sd0), State(s1, sd1)
        try:
            ours = solve_pctom(dyn, limits, intervals=N, start=start, end=end).motion_time
        except Exception as err:  # noqa: BLE001  (a benchmark: print the refusal)
            ours = float("nan")
            print(f"    PCTOM {start} -> {end}: {err}")
        co = dyn.evaluate(np.linspace(s0, s1, N + 1))
        _, theirs = median_ms(toppra_solver(co, limits, True, sd0, sd1), runs)
        print(
            f"    s {s0:g} -> {s1:g}, sd {sd0:g} -> {sd1:g}: PCTOM T = {ours:.6f} s, toppra "
            f"{theirs:.6f} s, relative difference {abs(ours - theirs) / theirs:.1e}"
        )


if __name__ == "__main__":
    main()
