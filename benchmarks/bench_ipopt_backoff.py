"""Issue 13, fourth round: what a local back-off re-solve costs, and what was tried to make it
cheaper (docs/speed.md, "Fourth round").

    python benchmarks/bench_ipopt_backoff.py [--path parabolic] [--limits medium]
        [--robustness] [--arms UR5,Panda]

The elbow, N = 200, the default (linear) pseudo-jerk, on the CasADi virtual machine
(iteration counts do not depend on the code). For each variant four solves on one NLP: cold
from the stretched quintic, then warm re-plans with every jerk limit x1.2 and x0.9, then cold
with x1.2 (its answer must be the warm one's); each prints the Ipopt calls' iterations
(``a+b``: the solve, then its local back-off re-solves) and T. Variants: Ipopt options for the
back-off re-solves only (the first solve unchanged), and the back-off's gain
(``LOCAL_GAIN``, the margin an interval gets per unit of its excess).

``--robustness``: both gains over the problems of ``benchmarks/robustness.py`` (N = 200);
``--arms``: issue 13's UR5 and Panda smooth plans (``bench_speed.py``'s set-up) under both
gains and the Ipopt options of docs/speed.md's arm table (``[bench]`` extra needed).

The variants reach into the transcription's private solve: measurements, not options to ship.
"""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path as FsPath

import numpy as np

import spctom_casadi as sc
from spctom_casadi.solvers import transcription
from spctom_casadi.solvers.quintic import stretch_to_limits
from spctom_casadi.solvers.transcription import WARM_OPTIONS, Transcription, solve_ipopt

sys.path.insert(0, str(FsPath(__file__).resolve().parent))
ARM_OPTIONS = {
    "default": {},
    "mu_oracle probing": {"ipopt.mu_oracle": "probing"},
    "mu_oracle loqo": {"ipopt.mu_oracle": "loqo"},
    "kkt-error": {"ipopt.adaptive_mu_globalization": "kkt-error"},
    "monotone mu": {"ipopt.mu_strategy": "monotone"},
    "no NLP scaling": {"ipopt.nlp_scaling_method": "none"},
    "alpha_for_y min-dual-infeas": {"ipopt.alpha_for_y": "min-dual-infeas"},
}

PUSH = ("bound_push", "bound_frac", "slack_bound_push", "slack_bound_frac", "mult_bound_push")
RESOLVE_OPTIONS = {
    "default": None,
    "mu_init 1e-4": {"ipopt.mu_init": 1e-4},
    "mu_init and pushes 1e-3": {"ipopt.mu_init": 1e-3}
    | {f"ipopt.warm_start_{k}": 1e-3 for k in PUSH},
    "mu_init and pushes 1e-9": {"ipopt.mu_init": 1e-9}
    | {f"ipopt.warm_start_{k}": 1e-9 for k in PUSH},
    "monotone mu from 1e-5": {"ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-5},
    "monotone mu from 1e-7": {"ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-7},
    "mu_oracle probing": {"ipopt.mu_oracle": "probing"},
    "mu_oracle loqo": {"ipopt.mu_oracle": "loqo"},
    "never-monotone-mode": {"ipopt.adaptive_mu_globalization": "never-monotone-mode"},
    "cold from the last point": {
        "ipopt.warm_start_init_point": "no",
        "ipopt.bound_push": 1e-6,
        "ipopt.bound_frac": 1e-6,
    },
}


class Probe(Transcription):
    """The default NLP; the back-off re-solves (warm, the same limits, other margins) use
    ``resolve`` options, and every Ipopt call's iterations are recorded."""

    resolve: dict | None = None

    def _solve_nlp(self, w0, p, bounds, warm: bool) -> dict:
        last, self._last_p = getattr(self, "_last_p", None), p.copy()
        N = self.N
        backoff = warm and last is not None and np.array_equal(last[:-N], p[:-N])
        if not (backoff and self.resolve is not None and self._multipliers is not None):
            sol = super()._solve_nlp(w0, p, bounds, warm)
        else:
            if getattr(self, "_resolver", None) is None:
                options = self._options | WARM_OPTIONS | self.resolve
                self._resolver = self._source.solver("spctom_resolve", options)
            solver, _ = self._resolver
            lbx, ubx, lbg, ubg = bounds
            lam_x, lam_g = self._multipliers
            sol = solver(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_x0=lam_x, lam_g0=lam_g)
            self._stats = solver.stats()
            self._multipliers = (sol["lam_x"], sol["lam_g"])
        self.calls.append(int(self._stats["iter_count"]))
        return sol


def run(dyn, limits, label: str) -> None:
    tr = Probe(dyn, 200, limits=limits, compile=False)
    hi, lo = limits.scale_jerk(1.2), limits.scale_jerk(0.9)
    cases = [
        ("cold", limits, stretch_to_limits(dyn, limits)),
        ("warm x1.2", hi, None),
        ("warm x0.9", lo, None),
        ("cold x1.2", hi, stretch_to_limits(dyn, hi)),
    ]
    out = []
    for name, lim, guess in cases:
        tr.calls = []
        try:
            traj = tr.solve(lim, guess)
        except sc.PlanningError as err:
            out.append(f"{name} {err.status.value}")
            continue
        out.append(f"{name} {'+'.join(map(str, tr.calls))} it. T = {traj.motion_time:.8f}")
    print(f"  {label:36s} " + " | ".join(out), flush=True)


def with_gains(label: str, plan) -> None:
    """``plan()``'s iterations, back-off rounds and T under both gains."""
    default_gain, out = transcription.LOCAL_GAIN, []
    for gain in (1.0, 2.0):
        transcription.LOCAL_GAIN = gain
        traj = plan()
        info = traj.info
        out.append(
            f"gain {gain:g}: {info.ipopt_iterations:3d} it., {info.local_backoffs} local / "
            f"{info.backoffs} uniform, T = {traj.motion_time:.6f}, worst "
            f"{traj.check_result.worst:.5f}"
        )
    transcription.LOCAL_GAIN = default_gain
    print(f"  {label:36s} " + " | ".join(out), flush=True)


def robustness() -> None:
    import robustness as suite

    print("\nrobustness problems, N = 200, linear (virtual machine unless cached)")
    for problem in suite.problems():
        if not problem.expect_failure:
            dyn, limits = problem.build()
            with_gains(problem.name, functools.partial(solve_ipopt, dyn, limits))


def arms(names: str) -> None:
    import bench_speed

    from spctom_casadi.model.joint_path import waypoint_path
    from spctom_casadi.model.urdf import load_urdf

    for name in filter(None, names.split(",")):
        rel, tip, waypoints = bench_speed.ARMS[name]
        robot = load_urdf(bench_speed.robots_root() / rel, tip_link=tip)
        path = waypoint_path(name.lower(), np.array(waypoints))
        dyn = sc.PathDynamics(robot, path, check_position_limits=False)
        limits = bench_speed.smooth_limits(robot.limits.planning_limits())
        print(f"\n{name} smooth plan, N = 200, linear (virtual machine)")
        for label, options in ARM_OPTIONS.items():
            plan = functools.partial(solve_ipopt, dyn, limits, compile=False, ipopt_options=options)
            with_gains(label, plan)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--path", default="parabolic")
    ap.add_argument("--limits", default="medium")
    ap.add_argument("--robustness", action="store_true")
    ap.add_argument("--arms", default="")
    args = ap.parse_args()
    if args.robustness or args.arms:
        if args.robustness:
            robustness()
        arms(args.arms)
        return
    dyn = sc.PathDynamics(sc.load_robot("elbow"), sc.load_path(args.path), compile=False)
    limits = sc.load_limits("elbow", args.limits)
    print(f"elbow {args.path} {args.limits}, N = 200, linear (virtual machine)")
    for label, options in RESOLVE_OPTIONS.items():
        Probe.resolve = options
        run(dyn, limits, f"re-solve: {label}")
    Probe.resolve = None
    default_gain = transcription.LOCAL_GAIN
    for gain in (1.0, 2.0):
        transcription.LOCAL_GAIN = gain
        run(dyn, limits, f"LOCAL_GAIN = {gain:g}")
    transcription.LOCAL_GAIN = default_gain


if __name__ == "__main__":
    main()
