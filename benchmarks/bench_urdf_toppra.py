"""Benchmark: the UR5-like URDF arm on a joint-space path, PCTOM vs toppra's TOPPRA, and Ipopt.

    /work/venv/bin/python benchmarks/bench_urdf_toppra.py [--runs 3] [--grid 1000]

Robot: tests/data/ur5.urdf through :func:`spctom_casadi.model.urdf.load_urdf`, torque limits from
its ``<limit effort=...>`` (150, 150, 150, 28, 28, 28 N m). Path (as tests/test_urdf.py):
q(s) = q_a + (q_b - q_a) (10 s^3 - 15 s^4 + 6 s^5) + bump sin(pi s).

Printed (median wall times over ``--runs``):
- our ``solve_pctom`` on ``--grid`` intervals (coefficients, planning and dense check),
  and its coefficient evaluation and planning passes alone;
- if ``toppra`` is importable (a measuring stick only, never a dependency), TOPPRA on the same
  grid with a ``JointTorqueConstraint`` built from OUR ``robot.inverse_dynamics`` (a numpy
  function) in toppra's "interpolation" discretization (the two-ended rows solve_pctom uses),
  on (a) a path object returning our exact q, q', q'' (PathDynamics' AD derivatives) and
  (b) ``toppra.SplineInterpolator`` through q(s) sampled at 2001 points; their motion times
  and the ratio to ours (target: within 0.5 %); toppra's time is mostly its 3 (N + 1) calls
  of inverse_dynamics;
- ``solve_ipopt`` (SPCTOM) with jerk limits 10 x the torque limits per second.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path as FsPath

import casadi as ca
import numpy as np

from spctom_casadi import PathDynamics
from spctom_casadi.model.joint_path import JointPath
from spctom_casadi.model.urdf import load_urdf
from spctom_casadi.problem.limits import Limits
from spctom_casadi.solvers.pctom import plan_pctom, solve_pctom
from spctom_casadi.solvers.transcription import solve_ipopt

URDF = FsPath(__file__).resolve().parents[1] / "tests" / "data" / "ur5.urdf"
Q_A = np.array([0.0, -1.6, 1.2, -1.2, -1.5, 0.0])
Q_B = np.array([1.4, -1.0, 0.6, -1.9, -0.8, 1.2])
BUMP = 0.15 * np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0])


def joint_path() -> JointPath:
    def joints(s):
        blend = 10 * s**3 - 15 * s**4 + 6 * s**5
        return ca.DM(Q_A) + ca.DM(Q_B - Q_A) * blend + ca.DM(BUMP) * ca.sin(np.pi * s)

    return JointPath("ur5 quintic + bump", joints)


def median_s(fn, runs: int) -> tuple[float, object]:
    """Median wall time of ``fn()`` in s over ``runs`` calls, and the last result."""
    times, out = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def exact_path(dyn: PathDynamics):
    """A toppra geometric path returning PathDynamics' exact q, q', q''."""
    from toppra.interpolator import AbstractGeometricPath

    class Exact(AbstractGeometricPath):
        def __call__(self, ss, order=0):
            scalar = np.isscalar(ss)
            co = dyn.evaluate(np.atleast_1d(np.asarray(ss, float)))
            out = (co.q, co.dq, co.ddq, co.dddq)[order]
            return out[0] if scalar else out

        @property
        def dof(self):
            return dyn.n

        @property
        def path_interval(self):
            return np.array([0.0, 1.0])

    return Exact()


def toppra_run(robot, path, limits: Limits, n_grid: int):
    """A callable running TOPPRA with a JointTorqueConstraint on our inverse dynamics."""
    import toppra
    from toppra.constraint import DiscretizationType, JointTorqueConstraint

    def inv_dyn(q, qd, qdd):
        return np.asarray(robot.inverse_dynamics(q, qd, qdd), float).ravel()

    tau_lim = np.column_stack([limits.torque_min, limits.torque_max])
    constraint = JointTorqueConstraint(
        inv_dyn, tau_lim, np.zeros(robot.n), DiscretizationType.Interpolation
    )
    grid = np.linspace(0.0, 1.0, n_grid + 1)

    def run() -> float:
        algo = toppra.algorithm.TOPPRA([constraint], path, gridpoints=grid, solver_wrapper="seidel")
        _, sd, _ = algo.compute_parameterization(0.0, 0.0)
        if sd is None:
            return float("nan")
        sd = np.sqrt(np.maximum(np.asarray(sd) ** 2, 0.0))
        return float(np.sum(2 * np.diff(grid) / (sd[:-1] + sd[1:])))

    return run


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--grid", type=int, default=1000)
    args = ap.parse_args()
    t0 = time.perf_counter()
    robot = load_urdf(URDF)
    dyn = PathDynamics(robot, joint_path())
    print(f"load_urdf + PathDynamics: {time.perf_counter() - t0:.2f} s")
    limits, N = robot.limits.planning_limits().torque_only(), args.grid  # toppra: torque only
    t_ours, traj = median_s(lambda: solve_pctom(dyn, limits, intervals=N), args.runs)
    T_ours = traj.motion_time
    co = dyn.evaluate(np.linspace(0.0, 1.0, N + 1))
    t_eval, _ = median_s(lambda: dyn.evaluate(co.s), args.runs)
    t_plan, _ = median_s(lambda: plan_pctom(dyn, co, limits), args.runs)
    print(
        f"PCTOM, {N} intervals: T = {T_ours:.6f} s, solve_pctom {t_ours:.3f} s "
        f"(max torque ratio {traj.check_result.max_torque_ratio:.6f}); of which coefficient "
        f"evaluation {t_eval:.3f} s, planning {t_plan:.3f} s, the rest the dense check"
    )
    try:
        import toppra
    except ImportError:
        print("toppra not installed: no comparison")
    else:
        s = np.linspace(0.0, 1.0, 2001)
        spline = toppra.SplineInterpolator(s, dyn.evaluate(s).q)
        for label, path in (("exact q, q', q''", exact_path(dyn)), ("spline of q", spline)):
            t_top, T_top = median_s(toppra_run(robot, path, limits, N), args.runs)
            print(
                f"toppra TOPPRA ({label}), {N} intervals: T = {T_top:.6f} s, {t_top:.3f} s; "
                f"T_toppra / T_pctom - 1 = {T_top / T_ours - 1:+.2e}"
            )
    jerk = Limits.symmetric(limits.torque_max, 10.0 * limits.torque_max, name="jerk 10x")
    t_ip, ip = median_s(lambda: solve_ipopt(dyn, jerk), args.runs)
    chk = ip.check_result
    print(
        f"Ipopt SPCTOM (jerk = 10 x torque / s): T = {ip.motion_time:.6f} s, {t_ip:.2f} s "
        f"(max torque ratio {chk.max_torque_ratio:.4f}, jerk {chk.max_jerk_ratio:.4f})"
    )


if __name__ == "__main__":
    main()
