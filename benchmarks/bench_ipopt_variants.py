"""Issue 13, second round: what was tried to cut the default's Ipopt iterations and its mesh
error, and did not win (benchmarks/bench_speed_results.md has the figures).

    python benchmarks/bench_ipopt_variants.py [--cases parabolic:medium,circular:medium]

The pseudo-jerk's forms first (``control`` "linear", the default: continuous and linear in
each interval; "constant", the design card's; "jump": linear, free to jump at the nodes),
then, with ``--control`` (default "constant", the form these were measured on), each variant
solves the same NLP (elbow, N = 200, the default rows and check points) on the
CasADi virtual machine (iteration counts do not depend on the code; times are only indicative)
and prints T, Ipopt iterations, back-offs and the dense check's worst ratio:

- initial guesses: the stretched quintic (default), the PCTOM, quintics of other durations;
- Ipopt options: the mu strategy and oracle, no NLP scaling, smaller bound pushes;
- scaled steps: h = h_ref * eta with h_ref = T_guess / N a parameter, also u in 1 / h_ref
  units and the objective sum(eta) (the issue's "normalize h");
- free steps: h_k free in [1/2, 2] x the mean step (a variable tied to T by one linear row)
  instead of tied equal, to let the mesh concentrate where the limits switch;
- ``check_points = 0`` (jerk rows at the interval ends only, torque at the start).

``--ipopt-cost`` (issue 13, fifth round): Ipopt's own time per iteration, compiled code,
the default (linear) form. For each case and each option variant below one Transcription,
solved cold from the stretched quintic and then warm with every jerk limit x1.2; the
variants alternate within each of ``--repeat`` rounds (the machine is noisy) and the
medians print: wall time of ``solve``, Ipopt iterations, the NLP functions' and Ipopt's own
time per iteration (the Ipopt calls' wall time less CasADi's ``t_wall_nlp_*``), T.
``--ipopt-cost --robustness``: the same variants (``--variants``) over the problems of
``benchmarks/robustness.py`` (N = 200, cold, the virtual machine: most are not cached;
functions' time is the same for every variant), each plan re-checked as the suite does (4x
denser, and independently of the path coefficients); totals at the end.
``--variants "torque rows at the interval starts only"`` (with ``--robustness``): the NLP
without the midpoint torque rows. ``--variants "between samples"``: the rows between the
check points as plain samples (the default before the seventh round), and ``"vertex eps
0.01"`` (0.015, 0.03): the vertex rows with another smoothing (intervals.VERTEX_EPSILON).
``"no hull rows"``: the state rows (joint velocity, tool speed) as vertex rows (the default
before the eighth round), and ``"hull eps 0.002"`` (0.01): their hull rows with another
smoothing (intervals.HULL_EPSILON).
``--ipopt-cost --arms UR5,Panda``: the same on issue 13's arm plans (``bench_speed.py``'s
set-up, compiled code, ``[bench]`` extra needed), cold from the stretched quintic.
(``fast_step_computation no`` is the default before the fifth round; docs/speed.md's
"default" column was measured then, so its "fast_step_computation yes" rows are today's
default. ``mehrotra_algorithm yes``, measured once: 3000 iterations, not converged; left out.)

The variants subclass :class:`Transcription` and reach into its private build: they are
measurements, not alternatives to ship.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path as FsPath

import casadi as ca
import numpy as np

import spctom_casadi as sc
from spctom_casadi.solvers import intervals, transcription
from spctom_casadi.solvers.compiled import NlpSource
from spctom_casadi.solvers.quintic import quintic_trajectory
from spctom_casadi.solvers.transcription import (
    IPOPT_OPTIONS,
    Transcription,
    initial_guess,
)

sys.path.insert(0, str(FsPath(__file__).resolve().parent))  # robustness.py, for --robustness


class ScaledSteps(Transcription):
    """h = h_ref * eta (h_ref = T_guess / N, a parameter); u = v / h_ref; minimize sum(eta)."""

    def _build(self, options, compile, coefficients) -> None:
        self._setup_pieces(False)  # the rows below: on the virtual machine, CasADi's AD
        N = self.N
        w = ca.MX.sym("w", self.layout.size)
        p = ca.MX.sym("p", self.parameter_count + 1)  # ..., margins, h_ref
        E, X, V = self.layout.split(w)
        H, U = p[-1] * E, V / p[-1]
        defect, torque, jerk = self.rows(H, X, U, p)
        g = ca.vertcat(defect, ca.vec(E[1:] - E[:-1]), torque, jerk)
        self._ng = (defect.numel() + N - 1, torque.numel(), jerk.numel())
        self._options = IPOPT_OPTIONS | options
        self._source = NlpSource({"x": w, "p": p, "f": ca.sum2(E), "g": g}, "", "", False)
        self.solver, self._cold_code = self._source.solver("scaled", self._options)
        self._warm, self._multipliers = None, None

    def parameters(self, limits, margin):
        return np.r_[super().parameters(limits, margin), self.h_ref]

    def initial_point(self, guess):
        w, N = super().initial_point(guess), self.N
        self.h_ref = guess.motion_time / N
        w[:N] /= self.h_ref
        w[N + self.layout.nx * (N + 1) :] *= self.h_ref
        return w

    def _bounds(self, t_max):
        lbx, ubx, lbg, ubg = super()._bounds(t_max)
        lbx[: self.N] /= self.h_ref
        ubx[: self.N] /= self.h_ref
        return lbx, ubx, lbg, ubg

    def trajectory(self, w, limits, info):
        w, N = w.copy(), self.N
        w[:N] *= self.h_ref
        w[N + self.layout.nx * (N + 1) :] /= self.h_ref
        return super().trajectory(w, limits, info)


class FreeSteps(Transcription):
    """h_k free in [1/rho, rho] x hbar, hbar the mean step (N hbar = sum h, one linear row)."""

    rho = 2.0

    def _build(self, options, compile, coefficients) -> None:
        self._setup_pieces(False)  # the rows below: on the virtual machine, CasADi's AD
        N = self.N
        w = ca.MX.sym("w", self.layout.size + 1)
        hbar = w[-1]
        p = ca.MX.sym("p", self.parameter_count)
        H, X, U = self.layout.split(w[:-1])
        defect, torque, jerk = self.rows(H, X, U, p)
        steps = ca.vec(H)
        g = ca.vertcat(
            defect,
            ca.sum1(steps) - N * hbar,
            steps - hbar / self.rho,
            self.rho * hbar - steps,
            torque,
            jerk,
        )
        self._ng = (defect.numel() + 1, 2 * N, torque.numel(), jerk.numel())
        self._options = IPOPT_OPTIONS | options
        self._source = NlpSource({"x": w, "p": p, "f": N * hbar, "g": g}, "", "", False)
        self.solver, self._cold_code = self._source.solver("free", self._options)
        self._warm, self._multipliers = None, None

    def _bounds(self, t_max):
        nd, nr, nt, nj = self._ng
        self._ng = (nd - 1, nt, nj)
        lbx, ubx, _, _ = super()._bounds(t_max)
        self._ng = (nd, nr, nt, nj)
        lbx, ubx = np.r_[lbx, 1e-3 / self.N], np.r_[ubx, t_max / self.N]
        lbg = np.r_[np.zeros(nd + nr), -np.ones(nt + nj)]
        ubg = np.r_[np.zeros(nd), np.full(nr, np.inf), np.ones(nt + nj)]
        return lbx, ubx, lbg, ubg

    def initial_point(self, guess):
        return np.r_[super().initial_point(guess), guess.motion_time / self.N]

    def trajectory(self, w, limits, info):
        return super().trajectory(w[:-1], limits, info)


def variants(dyn, limits, control: str):
    """(name, Transcription class, its keyword arguments, guess) of every variant: the
    pseudo-jerk's three forms, then the rest with ``control``."""
    quintic = initial_guess(dyn, limits, "quintic")
    pctom = initial_guess(dyn, limits, "pctom")
    for form in ("linear", "constant", "jump"):
        yield f"control={form!r}", Transcription, {"control": form}, quintic
    yield f"default (control={control!r}, stretched quintic guess)", Transcription, {}, quintic
    yield "PCTOM guess", Transcription, {}, pctom
    for factor in (0.7, 0.5):
        guess = quintic_trajectory(dyn, limits, factor * quintic.motion_time)
        yield f"quintic of {factor} x the stretched one's T", Transcription, {}, guess
    guess = quintic_trajectory(dyn, limits, 1.2 * pctom.motion_time)
    yield "quintic of 1.2 x the PCTOM's T", Transcription, {}, guess
    for opts in (
        {"ipopt.mu_strategy": "monotone"},
        {"ipopt.mu_oracle": "loqo"},
        {"ipopt.nlp_scaling_method": "none"},
        {"ipopt.bound_push": 1e-6, "ipopt.bound_frac": 1e-6},
    ):
        yield f"Ipopt {opts}", Transcription, {"ipopt_options": opts}, quintic
    yield "scaled steps (h, u, objective)", ScaledSteps, {}, quintic
    yield "free steps in [1/2, 2] x mean", FreeSteps, {}, quintic
    yield "check_points = 0", Transcription, {"check_points": 0}, quintic


COST_VARIANTS = {
    "default": {},
    "fast_step_computation no": {"ipopt.fast_step_computation": "no"},  # the fourth round's
    "mu_oracle probing": {"ipopt.mu_oracle": "probing"},
    "quality_function_max_section_steps 4": {"ipopt.quality_function_max_section_steps": 4},
    "quality_function_max_section_steps 2": {"ipopt.quality_function_max_section_steps": 2},
    "quality_function_norm_type max-norm": {"ipopt.quality_function_norm_type": "max-norm"},
    "quality_function_norm_type 1-norm": {"ipopt.quality_function_norm_type": "1-norm"},
    "adaptive_mu_globalization never-monotone": {
        "ipopt.adaptive_mu_globalization": "never-monotone-mode"
    },
    "mumps_pivot_order 0 (AMD)": {"ipopt.mumps_pivot_order": 0},
    "mumps_pivot_order 6 (QAMD)": {"ipopt.mumps_pivot_order": 6},
    "mumps_pivot_order 7 (auto)": {"ipopt.mumps_pivot_order": 7},
    "mumps_pivot_order 4 (PORD)": {"ipopt.mumps_pivot_order": 4},
    "mumps_pivot_order 5 (METIS)": {"ipopt.mumps_pivot_order": 5},
    "fast_step_computation yes": {"ipopt.fast_step_computation": "yes"},
    "min_refinement_steps 0": {"ipopt.min_refinement_steps": 0},
    "fast_step + min_refinement 0": {
        "ipopt.fast_step_computation": "yes",
        "ipopt.min_refinement_steps": 0,
    },
    "mumps_mem_percent 100": {"ipopt.mumps_mem_percent": 100},
    "linear_system_scaling none": {"ipopt.linear_system_scaling": "none"},
    "tol 1e-9": {"ipopt.tol": 1e-9},  # the default before the sixth round
    "tol 1e-8": {"ipopt.tol": 1e-8},
    "tol 1e-7": {"ipopt.tol": 1e-7},
    "tol 1e-6": {"ipopt.tol": 1e-6},
}


class TimedTranscription(Transcription):
    """The default NLP; every Ipopt call's wall time, NLP-function time and iterations add up."""

    def _solve_nlp(self, w0, p, bounds, warm: bool) -> dict:
        t0 = time.perf_counter()
        sol = super()._solve_nlp(w0, p, bounds, warm)
        wall, st = time.perf_counter() - t0, self._stats
        functions = sum(v for k, v in st.items() if k.startswith("t_wall_nlp"))
        self.cost += np.array([wall, functions, st["iter_count"]])
        return sol


def ipopt_cost(cases: str, variants_: list[str], repeat: int) -> None:
    robot = sc.load_robot("elbow")
    for case in cases.split(","):
        path_name, limit_name = case.split(":")
        dyn = sc.PathDynamics(robot, sc.load_path(path_name), compile=True)
        limits = sc.load_limits("elbow", limit_name)
        hi = limits.scale_jerk(1.2)
        guess = initial_guess(dyn, limits, "quintic")
        trs = variant_transcriptions(dyn, limits, variants_, compile=True)
        rows = {v: [] for v in variants_}
        for _ in range(repeat):
            for v, tr in trs.items():
                row = []
                for lim, g in ((limits, guess), (hi, None)):
                    tr.cost = np.zeros(3)
                    t0 = time.perf_counter()
                    try:
                        T = tr.solve(lim, g).motion_time
                    except (sc.PlanningError, ValueError):  # failed (or no start): T nan
                        T = np.nan
                    wall, (ipopt, functions, it) = time.perf_counter() - t0, tr.cost
                    own = (ipopt - functions) / it
                    row += [wall, it, functions / it, own, T]
                rows[v].append(row)
        print(f"\nelbow {path_name} {limit_name}, N = 200, linear, {trs['default']._cold_code}")
        print(f"  {'variant':42s} cold: s, it., fun/it, own/it [ms], T | warm x1.2: the same")
        for v, r in rows.items():
            m = np.median(np.array(r), axis=0)
            out = [
                f"{m[k]:.3f} s {m[k + 1]:3.0f} it. {1e3 * m[k + 2]:.2f} {1e3 * m[k + 3]:.2f} ms "
                f"T {m[k + 4]:.7f}"
                for k in (0, 5)
            ]
            print(f"  {v:42s} " + " | ".join(out), flush=True)


class StartTorqueRows(TimedTranscription):
    """The default NLP without the torque rows at the midpoints (only at the interval
    starts; the torque-rate rows still at start and midpoint): fewer rows in the KKT system."""

    def _build(self, options, compile, coefficients) -> None:
        self._setup_pieces(False)  # the rows below: on the virtual machine, CasADi's AD
        N, (r2, r3) = self.N, self._r
        self._ng = (5 * N - 1, N * r2, (N * (self.points - 1) + 1) * r3)
        self._options = IPOPT_OPTIONS | options
        self._source = NlpSource(lambda: self._graph[1], "", "", False)
        self.solver, self._cold_code = self._source.solver("start_torque", self._options)
        self._warm, self._multipliers = None, None

    def rows(self, H, X, U, p):
        N, r2 = self.N, self._r[0]
        defect, torque, jerk = super().rows(H, X, U, p)
        return defect, ca.vec(ca.reshape(torque, -1, N)[:r2, :]), jerk


def patched(module, name: str, value):
    """The default NLP built with ``module.name`` set to ``value`` (e.g. another smoothing
    of the vertex rows, intervals.VERTEX_EPSILON)."""

    class Patched(TimedTranscription):
        def __init__(self, *args, **kwargs) -> None:
            default = getattr(module, name)
            setattr(module, name, value)
            try:  # the rows are built (SX) inside the constructor
                super().__init__(*args, **kwargs)
            finally:
                setattr(module, name, default)

    return Patched


class SampleRows(TimedTranscription):
    """The rows between the check points as plain samples (the default before the seventh
    round)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, between="samples", **kwargs)


ROW_VARIANTS = {
    "torque rows at the interval starts only": StartTorqueRows,
    "between samples": SampleRows,
    **{
        f"vertex eps {eps}": patched(intervals, "VERTEX_EPSILON", eps)
        for eps in (0.01, 0.015, 0.03)
    },
    # the state rows (joint velocity, tool speed) as vertex rows, as before the eighth round
    "no hull rows": patched(transcription, "state_rows", lambda _limits: intervals.NO_STATE_ROWS),
    **{f"hull eps {eps}": patched(intervals, "HULL_EPSILON", eps) for eps in (0.002, 0.01)},
}


def variant_transcriptions(dyn, limits, variants_: list[str], compile) -> dict:
    """{variant: its NLP} for N = 200: a row variant's class, else the default's with the
    variant's Ipopt options."""
    return {
        v: ROW_VARIANTS.get(v, TimedTranscription)(
            dyn, 200, limits=limits, compile=compile, ipopt_options=COST_VARIANTS.get(v, {})
        )
        for v in variants_
    }


def alternate(dyn, limits, variants_: list[str], repeat: int, compile, label: str = ""):
    """Each variant's NLP solved cold from the stretched quintic, the variants alternated in
    each of ``repeat`` rounds: {variant: [(wall, (Ipopt, functions, iterations), traj)]}
    (a failed solve is printed and left out) and the default's code."""
    guess = initial_guess(dyn, limits, "quintic")
    trs = variant_transcriptions(dyn, limits, variants_, compile)
    runs = {v: [] for v in variants_}
    for _ in range(repeat):
        for v, tr in trs.items():
            tr.cost = np.zeros(3)
            seconds, traj = timed_solve(tr, limits, guess, f"{label}: {v}:")
            if traj is not None:
                runs[v].append((seconds, tr.cost.copy(), traj))
    return runs, trs["default"]._cold_code


def timed_solve(tr, limits, guess, label: str):
    """(wall seconds, the plan) of one solve; a failure is printed after ``label`` and gives
    no plan."""
    t0 = time.perf_counter()
    try:
        traj = tr.solve(limits, guess)
    except sc.PlanningError as err:
        print(f"  {label} {err.status.value}: {err}")
        return time.perf_counter() - t0, None
    return time.perf_counter() - t0, traj


def arms_cost(names: str, variants_: list[str], repeat: int) -> None:
    import bench_speed

    from spctom_casadi.model.joint_path import waypoint_path
    from spctom_casadi.model.urdf import load_urdf

    for name in filter(None, names.split(",")):
        rel, tip, waypoints = bench_speed.ARMS[name]
        robot = load_urdf(bench_speed.robots_root() / rel, tip_link=tip)
        path = waypoint_path(name.lower(), np.array(waypoints))
        dyn = sc.PathDynamics(robot, path, compile=True, check_position_limits=False)
        limits = bench_speed.smooth_limits(robot.limits.planning_limits())
        runs, code = alternate(dyn, limits, variants_, repeat, compile=True)
        print(
            f"\n{name} smooth plan, N = 200, linear, {code}: median of "
            f"{repeat}: wall, it., own / functions ms per it., local / uniform back-offs, T, "
            "worst (4x denser)"
        )
        for v, rs in runs.items():
            r = [
                (
                    wall,
                    it,
                    1e3 * (ipopt - fun) / it,
                    1e3 * fun / it,
                    traj.info.local_backoffs,
                    traj.info.backoffs,
                    traj.motion_time,
                    traj.check(per_interval=32).worst,
                )
                for wall, (ipopt, fun, it), traj in rs
            ]
            m = np.median(np.array(r), axis=0)
            print(
                f"  {v:42s} {m[0]:.3f} s {m[1]:3.0f} it. {m[2]:.2f} / {m[3]:.2f} ms "
                f"{m[4]:.0f}/{m[5]:.0f} T {m[6]:.8f} worst {m[7]:.5f}  (walls "
                + ", ".join(f"{x[0]:.3f}" for x in r)
                + ")",
                flush=True,
            )


def robustness_cost(variants_: list[str], repeat: int) -> None:
    import robustness as suite

    from spctom_casadi.analysis import recheck

    total = {v: np.zeros(5) for v in variants_}  # wall, Ipopt's own, iterations, local, uniform
    print("robustness problems, N = 200, linear, virtual machine; per variant: wall s, it.,")
    print("own ms/it, local / uniform back-offs, T, worst ratio (4x denser), independent")
    for problem in suite.problems():
        if problem.expect_failure:
            continue
        dyn, limits = problem.build()
        runs, _ = alternate(dyn, limits, variants_, repeat, compile=False, label=problem.name)
        print(problem.name)
        for v, rs in runs.items():
            if not rs:
                continue
            wall = float(np.median([r[0] for r in rs]))
            ipopt, functions, it = rs[0][1]
            traj = rs[0][2]
            info = traj.info
            independent = max(
                r for r in recheck.worst_ratios(traj, per_interval=32).values() if r is not None
            )
            total[v] += [wall, ipopt - functions, it, info.local_backoffs, info.backoffs]
            print(
                f"  {v:42s} {wall:6.3f} s {it:4.0f} it. {1e3 * (ipopt - functions) / it:5.2f} "
                f"ms {info.local_backoffs}/{info.backoffs} T {traj.motion_time:.8f} worst "
                f"{traj.check(per_interval=32).worst:.5f} {independent:.5f}",
                flush=True,
            )
    print("totals: wall s, Ipopt's own s, iterations, local / uniform back-offs")
    for v, (wall, own, it, local, uniform) in total.items():
        print(f"  {v:42s} {wall:7.3f} s {own:6.3f} s {it:5.0f} it. {local:.0f} / {uniform:.0f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="parabolic:medium,circular:medium,line:low")
    ap.add_argument("--intervals", type=int, default=200)
    ap.add_argument("--control", default="constant", help="the pseudo-jerk of the variants")
    ap.add_argument("--ipopt-cost", action="store_true", help="Ipopt's own time per iteration")
    ap.add_argument("--variants", default=",".join(COST_VARIANTS), help="for --ipopt-cost")
    ap.add_argument("--repeat", type=int, default=3, help="for --ipopt-cost")
    ap.add_argument("--robustness", action="store_true", help="for --ipopt-cost")
    ap.add_argument("--arms", default="", help="for --ipopt-cost, e.g. UR5,Panda")
    args = ap.parse_args()
    if args.ipopt_cost:
        variants_ = ["default"] + [v for v in args.variants.split(",") if v != "default"]
        if not args.robustness and set(variants_) & {"torque rows at the interval starts only"}:
            ap.error("that row variant runs with --robustness only (it has no compiled code)")
        if args.arms:
            arms_cost(args.arms, variants_, args.repeat)
            return
        if args.robustness:
            robustness_cost(variants_, args.repeat)
            return
        ipopt_cost(args.cases, variants_, args.repeat)
        return
    robot = sc.load_robot("elbow")
    for case in args.cases.split(","):
        path_name, limit_name = case.split(":")
        dyn = sc.PathDynamics(robot, sc.load_path(path_name), compile=False)
        limits = sc.load_limits("elbow", limit_name)
        print(f"\nelbow {path_name} {limit_name}, N = {args.intervals} (virtual machine)")
        for name, cls, kwargs, guess in variants(dyn, limits, args.control):
            kwargs = {"control": args.control} | kwargs
            tr = cls(dyn, args.intervals, limits=limits, compile=False, **kwargs)
            seconds, traj = timed_solve(tr, limits, guess, f"{name:45s}")
            if traj is None:
                continue
            info = traj.info
            print(
                f"  {name:45s} T = {traj.motion_time:.8f}  {info.ipopt_iterations:4d} it. "
                f"{info.backoffs} back-off  worst {traj.check_result.worst:.5f}  "
                f"{seconds:6.2f} s",
                flush=True,
            )


if __name__ == "__main__":
    main()
