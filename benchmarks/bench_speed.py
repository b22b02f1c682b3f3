"""Issue 13's speed table: every row, the issue's figure ("issue 13 baseline") beside today's,
with toppra (and pinocchio's ``rnea`` for the URDF arms) measured in the same run.

    pip install -e ".[bench]"          # toppra, pin, example-robot-data
    python benchmarks/bench_speed.py [--repeat 5] [--arm-repeat 3] [--no-mesh] [--ftm]
        [--arms UR5,Panda] [--arm-forms linear,constant]

The machine is noisy (2 cores shared): read the ratios to toppra of one run, and the medians
over ``--repeat`` runs, not absolute times across runs. Each smooth and PCTOM row times our
plan and toppra in turn (:func:`paired`), so that both medians come from the same moments.
Compiled code (spctom_casadi.solvers.compiled) is built once before the timed runs
(``compile=True`` in a warm-up), so the figures are those of a user whose cache holds the
libraries; the elbow row is also given on the CasADi virtual machine (``SPCTOM_NO_COMPILE=1``'s
figure).

Cases: the elbow on the parabolic path with medium limits (the `spctom solve` default);
example-robot-data's UR5 (tip ``tool0``) and Panda (7 arm joints, tip ``panda_hand_tcp``) on
issue 13's waypoint paths (``waypoint_path``, quintic), torque limits from the URDF efforts,
torque rate 10 x effort per second, URDF velocity limits. The waypoint splines leave the joint
position limits between waypoints (UR5 elbow by 0.009 rad, Panda joints 5 and 6 by up to 0.41
rad): to keep the issue's waypoints, the position-limit check is switched off explicitly
(``check_position_limits=False``).
"""

from __future__ import annotations

import argparse
import functools
import statistics
import sys
import sysconfig
import time
from pathlib import Path as FsPath

import numpy as np

import spctom_casadi as sc
from spctom_casadi.model.joint_path import waypoint_path
from spctom_casadi.model.urdf import load_urdf
from spctom_casadi.solvers import compiled
from spctom_casadi.solvers.pctom import solve_pctom
from spctom_casadi.solvers.quintic import stretch_to_limits
from spctom_casadi.solvers.transcription import Transcription, solve_ipopt

sys.path.insert(0, str(FsPath(__file__).resolve().parent))
from bench_pctom import toppra_solver  # noqa: E402  (toppra on our own coefficient arrays)

ARMS = {
    "UR5": (
        "ur_description/urdf/ur5_robot.urdf",
        "tool0",
        [
            [0.775, -1.302, -2.596, -2.734, 1.772, 2.334],
            [0.603, 1.298, 0.247, 2.46, 1.786, -2.812],
            [2.021, -2.638, 1.299, -1.834, 2.054, 0.234],
            [-1.133, -0.437, -2.667, -2.125, 0.965, 0.832],
            [0.652, -0.658, 2.812, 2.719, 1.049, 0.851],
        ],
    ),
    "Panda": (
        "panda_description/urdf/panda.urdf",
        "panda_hand_tcp",
        [
            [0.714, -0.73, -2.394, -2.877, 1.634, 2.736, 0.556],
            [1.197, 0.138, 2.269, -0.717, -2.593, 2.578, -2.432],
            [1.198, -1.029, 1.894, -1.459, -1.045, 1.342, -2.46],
            [-1.959, 0.541, 0.768, -1.259, -0.607, 2.976, 2.508],
            [0.968, 0.477, 0.983, -1.871, -1.903, 2.192, 0.132],
        ],
    ),
}
BASELINE = {
    "elbow smooth": "0.75 s quiet, 1.5-2.5 s loaded; 30x toppra",
    "elbow warm same": "60 iterations, slower than cold",
    "elbow warm x1.2": "47-61 iterations",
    "UR5 smooth": "4.1 s (build 0.65, solve 3-5), 56 it., 1 back-off; 105x",
    "Panda smooth": "12.5 s, 144 it., 2 back-offs; 330x",
    "Panda PathDynamics": "1.5 s",
    "elbow PCTOM": "41 ms; 1.7x",
    "UR5 PCTOM": "0.83 s; 21x",
    "Panda PCTOM": "2.4 s; 63x",
    "FTM multi-start": "~40 s",
    "study all": "15-20 min",
    "smoothness dip": "~10 % of the limit",
}
ROWS: list[tuple[str, str, str, str]] = []


def median(fn, repeat: int, setup=None) -> tuple[float, object]:
    """Median wall time of ``fn()`` over ``repeat`` calls (``setup()`` untimed before each)."""
    times, out = [], None
    for _ in range(repeat):
        if setup:
            setup()
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def paired(fn, peer, repeat: int, setup=None) -> tuple[float, float, object]:
    """Median wall times of ``fn()`` and ``peer()`` called in turn, ``repeat`` times each
    (``setup()`` untimed before each ``fn``): on a noisy machine the ratio of the two is
    only meaningful when they share the same moments (sixth round: toppra alone once took
    35 ms instead of 15 in a run where our own rows ran at their usual speed)."""
    ours, theirs, out = [], [], None
    for _ in range(repeat):
        t, out = median(fn, 1, setup)
        ours.append(t)
        theirs.append(median(peer, 1)[0])
    return statistics.median(ours), statistics.median(theirs), out


def row(case: str, new: str, toppra: str = "") -> None:
    ROWS.append((case, BASELINE.get(case, ""), new, toppra))
    print(f"  {case}: {new} | {toppra}", flush=True)


def jerk_dip(traj) -> tuple[float, float]:
    """The comb: the dip of the torque rate inside an interval (1 - min ratio on 32 points an
    interval), median over the (interval, joint) pairs on their limit at both ends of the
    interval, and over those that reach it anywhere in the interval (one end only: a rate
    that runs linearly away from its limit, the mesh's first-order loss)."""
    d, lim, m = traj.dense(32), traj.limits, 33
    v = d.torque_rate
    ratio = np.abs(2 * v - (lim.jerk_max + lim.jerk_min)) / (lim.jerk_max - lim.jerk_min)
    ratio = ratio.reshape(-1, m, traj.dynamics.n)  # (interval, point, joint)
    both = (ratio[:, 0] >= 0.999) & (ratio[:, -1] >= 0.999)
    anywhere = ratio.max(axis=1) >= 0.999
    dips = 1 - ratio.min(axis=1)
    return tuple(
        float(np.median(dips[on])) if on.any() else float("nan") for on in (both, anywhere)
    )


FORMS = ("linear", "constant")  # the default pseudo-jerk first, then the design card's


def elbow(args) -> None:
    """The elbow rows, each for both forms of the pseudo-jerk (the default "linear" and the
    design card's "constant"), toppra timed between them in the same run."""
    robot, path = sc.load_robot("elbow"), sc.load_path("parabolic")
    limits = sc.load_limits("elbow", "medium")
    torque = sc.load_limits("elbow").torque_only()
    # compiled now: the PCTOM row below times this object (a user whose cache holds the
    # robot's and the path's libraries; in a new cache "auto" would run it on the VM)
    dyn = sc.PathDynamics(robot, path, compile=True)
    co = dyn.evaluate(np.linspace(0.0, 1.0, 1001))
    top = toppra_solver(co, torque, True)
    T_top = top()
    plans = {form: smooth_row(robot, path, limits, form, top, args) for form in FORMS}
    profile(robot, path, limits, args.repeat)
    if args.mesh:
        mesh(dyn, limits, plans)
    for form, traj in plans.items():
        both, anywhere = jerk_dip(traj)
        row(
            "smoothness dip",
            f"{form}: {100 * both:.2f} % of the limit (median, elbow default, on the limit at "
            f"both ends); {100 * anywhere:.2f} % where it reaches the limit anywhere in the "
            f"interval (T = {traj.motion_time:.5f} s)",
        )
    for form in FORMS:
        warm(dyn, limits, form, args)
    pctom_row("elbow PCTOM", dyn, torque, top, T_top, args.repeat)


def smooth_row(robot, path, limits, form: str, top, args):
    """`spctom solve`'s plan (PathDynamics, guess, NLP, solve, certificate) with the
    pseudo-jerk ``form``, compiled and on the virtual machine, against toppra (``top``),
    timed in turn with the compiled plan."""

    def default(code):
        dyn = sc.PathDynamics(robot, path, compile=code)
        return solve_ipopt(dyn, limits, compile=code, control=form)

    default(True)  # warm-up: compiles into the user cache if it is not there
    t_cc, t_top, traj = paired(lambda: default("auto"), top, args.repeat)
    t_vm, _ = median(lambda: default(False), max(1, args.repeat // 2))
    info = traj.info
    row(
        "elbow smooth",
        f"{form}: {t_cc:.3f} s compiled ({info.ipopt_iterations} it., {info.local_backoffs} "
        f"local / {info.backoffs} uniform back-offs, T = {traj.motion_time:.5f} s), "
        f"{t_vm:.3f} s VM",
        f"toppra {1e3 * t_top:.1f} ms: {t_cc / t_top:.1f}x (VM {t_vm / t_top:.0f}x)",
    )
    return traj


def profile(robot, path, limits, repeat: int) -> None:
    """Where the default's time goes: each stage of ``solve_ipopt`` timed on its own (medians),
    Ipopt's wall time split into the NLP functions and Ipopt's own (MUMPS included)."""
    stages: dict[str, list[float]] = {}

    def timed(name, fn, *args, **kwargs):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        stages.setdefault(name, []).append(time.perf_counter() - t0)
        return out

    for _ in range(repeat):
        dyn = timed("PathDynamics", sc.PathDynamics, robot, path)
        guess = timed("quintic guess", stretch_to_limits, dyn, limits)
        tr = timed("NLP build", Transcription, dyn, 200, limits=limits)
        traj = timed("solve + certificate", tr.solve, limits, guess)
        # every Ipopt call's (the solve and its back-off re-solves; until the sixth round
        # this row read the last call's only)
        stages.setdefault("of which NLP functions", []).append(traj.info.function_seconds)
        timed("dense certificate again", traj.certified)
    it = traj.info.ipopt_iterations
    parts = ", ".join(f"{k} {1e3 * statistics.median(v):.0f}" for k, v in stages.items())
    row("elbow profile", f"ms: {parts} ({it} it., {traj.info.nlp_code})")


def mesh(dyn, limits, plans: dict, grids=(400, 800, 1600)) -> None:
    """Each form's motion time against finer equal-step grids (each warm from the last, VM):
    its observed order of convergence and Richardson limit; the gaps of both forms are
    measured against the more accurate of the two limits (the linear form's: second order),
    with the grid each form would need for 0.1 %."""
    times = {}
    for form, traj in plans.items():
        times[form], start = {200: traj.motion_time}, traj
        for N in grids:
            start = solve_ipopt(dyn, limits, intervals=N, guess=start, compile=False, control=form)
            times[form][N] = start.motion_time
    orders, limits_ = {}, {}
    for form, tf in times.items():
        t = [tf[N] for N in (200, *grids)]
        orders[form] = np.log2((t[-3] - t[-2]) / (t[-2] - t[-1]))
        # Richardson: an estimate of the converged optimum, not a plan
        limits_[form] = t[-1] - (t[-2] - t[-1]) / (2 ** orders[form] - 1)
    T_inf = limits_[FORMS[0]]
    for form, tf in times.items():
        gaps = ", ".join(f"N={N}: {tf[N] / T_inf - 1:+.3%}" for N in tf)
        need = 200 * ((tf[200] / T_inf - 1) / 1e-3) ** (1 / orders[form])
        row(
            "elbow mesh",
            f"{form}: T / T_inf - 1: {gaps} (observed order {orders[form]:.2f}, its own "
            f"Richardson limit {limits_[form]:.6f}; T_inf = {T_inf:.6f}); within 0.1 % needs "
            f"N ~ {need:.0f}",
        )


def warm(dyn, limits, form: str, args) -> None:
    tr = Transcription(dyn, 200, limits=limits, control=form)
    first = tr.solve(limits, stretch_to_limits(dyn, limits))
    t_same, same = median(lambda: tr.solve(limits), args.repeat)
    high = limits.scale_jerk(1.2)
    t_high, hi = median(lambda: tr.solve(high), args.repeat, setup=lambda: tr.solve(limits))
    dT = abs(same.motion_time / first.motion_time - 1)
    row(
        "elbow warm same",
        f"{form}: {same.info.ipopt_iterations} it., {1e3 * t_same:.0f} ms (|dT|/T = {dT:.1e})",
    )
    row(
        "elbow warm x1.2",
        f"{form}: {hi.info.ipopt_iterations} it. ({hi.info.local_backoffs} local back-offs), "
        f"{1e3 * t_high:.0f} ms",
    )


def pctom_row(case, dyn, limits, top, T_top, repeat, n_grid: int = 1000) -> None:
    run = lambda: solve_pctom(dyn, limits, intervals=n_grid)  # noqa: E731
    # first call: coefficients evaluated; again: the same path, coefficients remembered
    t_first, t_top, traj = paired(run, top, repeat, setup=dyn._memo.clear)
    t_again, _ = median(run, repeat)
    dT = traj.motion_time / T_top - 1
    row(
        case,
        f"{1e3 * t_first:.0f} ms first, {1e3 * t_again:.0f} ms re-plan (T = "
        f"{traj.motion_time:.6f} s, worst {traj.check_result.worst:.5f})",
        f"toppra {1e3 * t_top:.1f} ms: {t_first / t_top:.1f}x / {t_again / t_top:.1f}x; "
        f"T_ours / T_toppra - 1 = {dT:+.1e}",
    )


def pinocchio_toppra(urdf: FsPath, n: int, q_samples, s, limits: sc.Limits):
    """A callable: toppra TOPPRA (seidel, interpolation) on its own spline through the
    samples, torque by pinocchio's rnea and joint velocity limits; returns T."""
    import pinocchio as pin
    import toppra
    from toppra.constraint import (
        DiscretizationType,
        JointTorqueConstraint,
        JointVelocityConstraint,
    )

    model = pin.buildModelFromUrdf(str(urdf))
    if model.nq > n:  # the Panda's fingers: locked, as our chain to the tip has none
        lock = list(range(n + 1, model.njoints))
        model = pin.buildReducedModel(model, lock, pin.neutral(model))
    data = model.createData()

    def inv_dyn(q, qd, qdd):
        return pin.rnea(model, data, q, qd, qdd)

    tau = np.column_stack([limits.torque_min, limits.torque_max])
    vel = np.column_stack([-limits.velocity_max, limits.velocity_max])
    grid = np.linspace(0.0, 1.0, 1001)

    def run() -> float:
        path = toppra.SplineInterpolator(s, q_samples)
        cons = [
            JointTorqueConstraint(inv_dyn, tau, np.zeros(n), DiscretizationType.Interpolation),
            JointVelocityConstraint(vel),
        ]
        algo = toppra.algorithm.TOPPRA(cons, path, gridpoints=grid, solver_wrapper="seidel")
        _, sd, _ = algo.compute_parameterization(0.0, 0.0)
        sd = np.sqrt(np.maximum(np.asarray(sd) ** 2, 0.0))
        return float(np.sum(2 * np.diff(grid) / (sd[:-1] + sd[1:])))

    return run, inv_dyn


def robots_root() -> FsPath:
    """example-robot-data's robots: it ships no Python module, its files live in cmeel's
    prefix."""
    root = FsPath(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"
    return root / "example-robot-data" / "robots"


def smooth_limits(torque: sc.Limits) -> sc.Limits:
    """The arms' smooth-plan limits: the URDF efforts, torque rates of 10 x effort per
    second, the URDF velocities."""
    return sc.Limits(
        torque.torque_min,
        torque.torque_max,
        -10 * torque.torque_max,
        10 * torque.torque_max,
        name="10 x effort / s",
        velocity_max=torque.velocity_max,
    )


def arm(name: str, root: FsPath, args) -> None:
    rel, tip, waypoints = ARMS[name]
    urdf = root / rel
    robot = load_urdf(urdf, tip_link=tip)
    path = waypoint_path(name.lower(), np.array(waypoints))
    # issue 13's waypoint splines leave the joint position limits between waypoints (UR5
    # elbow by 0.009 rad, Panda joints 5-6 by up to 0.41 rad): the same waypoints as the
    # issue's baseline, so the position-limit check is switched off explicitly
    free = {"check_position_limits": False}
    sc.PathDynamics(robot, path, compile=True, **free)  # warm-up: the compiled coefficients
    t_dyn, dyn = median(lambda: sc.PathDynamics(robot, path, **free), args.arm_repeat)
    t_vm, _ = median(lambda: sc.PathDynamics(robot, path, compile=False, **free), 1)
    torque = robot.limits.planning_limits()  # URDF efforts and velocities
    smooth = smooth_limits(torque)
    s = np.linspace(0.0, 1.0, 2001)
    run, inv_dyn = pinocchio_toppra(urdf, robot.n, dyn.evaluate(s).q, s, torque)
    co = dyn.at(0.3)
    ours = np.asarray(robot.inverse_dynamics(co.q[0], co.dq[0], co.ddq[0])).ravel()
    agree = np.max(np.abs(ours - inv_dyn(co.q[0], co.dq[0], co.ddq[0])))
    t_top, T_top = median(run, args.repeat)
    print(f"  {name}: pinocchio rnea vs ours at s = 0.3: max |dtau| = {agree:.1e} N m")
    if name == "Panda":
        row(
            "Panda PathDynamics",
            f"{t_dyn:.3f} s compiled (VM {t_vm:.3f} s)",
            f"{t_dyn / t_top:.0f}x toppra",
        )
    for form in args.arm_forms.split(","):
        solve_ipopt(dyn, smooth, compile=True, control=form)  # warm-up: the compiled NLP
        plan = functools.partial(solve_ipopt, dyn, smooth, control=form)
        t_sm, t_top, traj = paired(plan, run, args.arm_repeat)
        info = traj.info
        row(
            f"{name} smooth",
            f"{form}: {t_sm:.2f} s (build {info.build_seconds:.2f}), {info.ipopt_iterations} "
            f"it., {info.local_backoffs} local / {info.backoffs} uniform back-offs, "
            f"T = {traj.motion_time:.5f} s",
            f"toppra+rnea {1e3 * t_top:.1f} ms: {t_sm / t_top:.0f}x",
        )
    pctom_row(f"{name} PCTOM", dyn, torque, run, T_top, args.repeat)


def ftm(args) -> None:
    if not args.ftm:
        row("FTM multi-start", "not run (--ftm)")
        return
    from spctom_casadi.solvers.ftm.method import solve_ftm

    dyn = sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("parabolic"))
    t, traj = median(lambda: solve_ftm(dyn, sc.load_limits("elbow", "medium")), 1)
    row("FTM multi-start", f"{t:.1f} s (T = {traj.motion_time:.4f} s)")


def print_table() -> None:
    print("\n| case | issue 13 baseline | now | toppra, same run |")
    print("|---|---|---|---|")
    for case, base, new, top in ROWS:
        print(f"| {case} | {base} | {new} | {top} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--arm-repeat", type=int, default=3)
    ap.add_argument("--no-mesh", dest="mesh", action="store_false")
    ap.add_argument("--ftm", action="store_true", help="also one FTM multi-start (~40 s)")
    ap.add_argument("--arms", default="UR5,Panda")
    ap.add_argument(
        "--arm-forms",
        default="linear,constant",
        help="the pseudo-jerk forms of the arms' smooth rows (the default form first)",
    )
    args = ap.parse_args()
    if compiled.disabled():
        print("SPCTOM_NO_COMPILE is set: every figure is the virtual machine's")
    root = robots_root()
    elbow(args)
    for name in filter(None, args.arms.split(",")):
        arm(name, root, args)
    ftm(args)
    row("study all", "not measured by this script (`time spctom study all`)")
    print_table()


if __name__ == "__main__":
    main()
