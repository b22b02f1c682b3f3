"""The ``spctom`` command line.

Examples::

    spctom models
    spctom coefficients --robot elbow --path parabolic --csv coeffs.csv
    spctom solve                                   # elbow, parabolic, medium jerk limits, Ipopt
    spctom solve --method pctom --path circular --plot pctom.png --json pctom.json
    spctom solve --robot my_arm.toml --path my_path.toml --limits-file my_limits.toml \\
                 --limits fast --csv plan.csv --rate 200
    spctom simulate --robot scorbot --path line --method ipopt --limits low
    spctom study all --out results/
    spctom batch jobs.toml --out out/batch

Exit status: 0 success, 2 bad input, 3 no plan (the solver's status is printed), 130 Ctrl-C.
The outputs of a run are written atomically and only once it succeeded; a failing run leaves
no file under its output names (exit 3: only the --json failure report).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import sys
from pathlib import Path as FsPath

import numpy as np

from spctom_casadi import solvers
from spctom_casadi.atomic import StagedOutputs, atomic_write, check_writable, remove_quietly
from spctom_casadi.batch.problem import Problem, failure_report, solve_problem
from spctom_casadi.errors import PathError, PlanningError, Status
from spctom_casadi.model.files import (
    ModelFileError,
    builtin_names,
    limit_set_names,
)
from spctom_casadi.model.joint_path import waypoint_path
from spctom_casadi.problem.dynamics import FIELDS, PathDynamics
from spctom_casadi.solvers import INTERVAL_BOUNDS, METHODS
from spctom_casadi.solvers.transcription import CONTROLS
from spctom_casadi.trajectory import Trajectory

EXIT_BAD_INPUT, EXIT_NO_PLAN, EXIT_INTERRUPTED = 2, 3, 130
EXIT_TERMINATED = 143  # SIGTERM: 128 + 15, as a shell reports a process it ended
OUTPUTS = ("json", "csv", "plot", "npz")  # the output-file options of every command
_SIGINT = {
    "received": False,
    "signal": None,
}  # set by the handler: solvers that report Ctrl-C as a failure


def _number(kind: type, lo: float, hi: float, unit: str = ""):
    """An argparse type: a finite ``kind`` in [lo, hi], refused with the bounds otherwise."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            noun = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {noun}") from None
        if not (math.isfinite(value) and lo <= value <= hi):
            raise argparse.ArgumentTypeError(f"{text} is outside [{lo:g}, {hi:g}]{unit}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


# Sane sizes: below, the grid cannot resolve a motion; above, memory or minutes run out
# (N = 2000 Ipopt intervals already take minutes; a 1e5 Hz CSV of a 2 s plan is 2e5 rows).
GRID = _number(int, *INTERVAL_BOUNDS["pctom"])
INTERVALS = _number(int, *INTERVAL_BOUNDS["ipopt"])
POINTS = _number(int, 2, 100_000)
RATE = _number(float, 1.0, 1e5, " Hz")
REFINE = _number(float, 1e-9, 0.5, " (relative change of T)")
DURATION = _number(float, 1e-6, 1e6, " s")


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _add_problem(p: argparse.ArgumentParser, limits: bool = True) -> None:
    p.add_argument(
        "--path", default="parabolic", help="built-in path name or .toml file (default: parabolic)"
    )
    p.add_argument(
        "--robot", help="built-in robot name or .toml file (default: the robot the path file names)"
    )
    p.add_argument("--branch", help="IK branch, e.g. up or down (default: the path's)")
    p.add_argument("--tip", help="URDF robots: the tool link (default: the chain's end)")
    p.add_argument(
        "--no-position-limits",
        action="store_true",
        help="plan even where the path leaves the robot's joint position limits",
    )
    p.add_argument(
        "--plan-friction",
        action="store_true",
        help="include the robot file's Coulomb and viscous friction in the plan",
    )
    if limits:
        p.add_argument(
            "--limits",
            help="limit set name: medium, high, low (and j20, j50 for the SCORBOT); default medium"
            " (TOML robots only)",
        )
        p.add_argument("--tool-speed", type=float, help="tool point speed limit [m/s]")
        p.add_argument(
            "--tool-acceleration",
            type=float,
            help="tool point acceleration limit along each base-frame axis [m/s^2]",
        )
        p.add_argument(
            "--limits-file",
            help="limits .toml file (default: the robot's; for a URDF robot a file keyed by "
            "joint name, default: the URDF's effort and velocity limits)",
        )


def _problem(args, compile="auto") -> tuple[PathDynamics, object]:
    """The problem the flags name, built as a batch job's is (:class:`Problem`); every file
    is read and checked before the dynamics are built."""
    problem = Problem(
        path=args.path,
        robot=args.robot,
        tip=args.tip,
        branch=args.branch,
        plan_friction=args.plan_friction,
        limits=getattr(args, "limits", None),
        limits_file=getattr(args, "limits_file", None),
        tool_speed=getattr(args, "tool_speed", None),
        tool_acceleration=getattr(args, "tool_acceleration", None),
        check_position_limits=not args.no_position_limits,
    )
    robot = problem.load_robot()
    limits = problem.limits_for(robot) if hasattr(args, "limits") else None
    return problem.dynamics(robot, compile=compile), limits


def cmd_compile(args) -> int:
    """Compile, now, what a robot's plans run on: its path coefficients and the NLP pieces
    of its problem shape (the limit kinds, the pseudo-jerk form), or with ``--retime n``
    those of plain retiming with n joints. Every later path of that robot and shape then
    plans compiled from its first run (docs/speed.md)."""
    from spctom_casadi.solvers import compiled
    from spctom_casadi.solvers.transcription import Transcription

    if compiled.disabled() or compiled.compiler() is None:
        print(
            "error: nothing to compile: SPCTOM_NO_COMPILE is set or no C compiler (gcc, cc,"
            " $CC) was found",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if args.retime is not None:
        from spctom_casadi.retime import kinematic_limits, kinematic_robot

        n = args.retime
        line = waypoint_path("compile", np.outer([0.0, 1.0], np.ones(n)))
        dyn = PathDynamics(kinematic_robot(n), line, compile=True)
        velocity = 1.0 if args.velocity else None
        limits = kinematic_limits(n, velocity, 1.0, None if args.no_jerk else 1.0)
    else:
        dyn, limits = _problem(args, compile=True)
    shapes = []
    if limits.has_rates:
        tr = Transcription(dyn, 20, limits=limits, compile=True, control=args.control)
        shapes.append(f"NLP pieces ({'-'.join(tr.kinds)}, {args.control} pseudo-jerk)")
    print(
        f"compiled into {compiled.cache_dir()}: the path coefficients of robot "
        f"{dyn.robot.name!r}" + "".join(f", the {s}" for s in shapes)
    )
    return 0


def cmd_models(args) -> int:
    for kind in ("robots", "paths"):
        print(f"{kind}: {', '.join(builtin_names(kind))}")
    for name in builtin_names("limits"):
        print(f"limits ({name}): {', '.join(limit_set_names(name))}")
    return 0


def cmd_coefficients(args) -> int:
    dyn, _ = _problem(args)
    co = dyn.evaluate(np.linspace(0.0, 1.0, args.points))
    head = ["s"] + [f"{k}{j + 1}" for k in FIELDS for j in range(dyn.n)]
    table = np.column_stack([co.s] + [getattr(co, k) for k in FIELDS])
    if args.csv:
        with atomic_write(check_writable(args.csv)) as fh:
            np.savetxt(fh, table, delimiter=",", header=",".join(head), comments="")
        print(f"wrote {args.csv} ({table.shape[0]} rows)")
        return 0
    cols = ["s"] + [f"{k}{j + 1}" for k in ("A", "B", "Cg") for j in range(dyn.n)]
    idx = [0] + [1 + FIELDS.index(k) * dyn.n + j for k in ("A", "B", "Cg") for j in range(dyn.n)]
    print(" ".join(f"{c:>10}" for c in cols))
    for row in table[:, idx]:
        print(" ".join(f"{v:10.4f}" for v in row))
    return 0


def solve(method: str, dyn: PathDynamics, limits, args) -> Trajectory:
    """One solver with the CLI's options: a certified Trajectory or PlanningError
    (:func:`spctom_casadi.solvers.solve`)."""
    return solvers.solve(method, dyn, limits, **solver_options(method, args))


def solver_options(method: str, args) -> dict:
    """The solver keywords the command-line flags give (shared with batch jobs)."""
    states = {k: getattr(args, k, None) for k in ("start", "end", "stop_by", "duration")}
    return {k: v for k, v in states.items() if v is not None} | {
        "pctom": {"intervals": 1000 if args.grid is None else args.grid, "progress": _progress},
        "ipopt": {
            "intervals": args.intervals,
            "refine_tol": args.refine,
            "guess": args.guess,
            "control": args.control,
            "progress": _progress,
        },
        "ftm": {"progress": _progress},
    }.get(method, {})


def summary_line(traj: Trajectory) -> str:
    c = traj.check_result or traj.check()
    jerk = "n/a" if c.max_jerk_ratio is None else f"{c.max_jerk_ratio:.4f}"
    d = traj.dynamics
    return (
        f"{d.robot.name}/{d.path.name} {traj.limits.name} {traj.method}: "
        f"T = {traj.motion_time:.4f} s, worst torque ratio {c.max_torque_ratio:.4f}, "
        f"worst jerk ratio {jerk}, status {traj.status}"
    )


def cmd_solve(args) -> int:
    _check_outputs(args)
    dyn, limits = _problem(args)
    outcome = solve_problem(dyn, limits, args.method, solver_options(args.method, args))
    if not outcome.ok:
        _raise_if_interrupted(outcome.status)
        print(f"no plan: {outcome.status}: {outcome.message}", file=sys.stderr)
        _write_failure(args, failure_report(dyn, limits, args.method, outcome))
        return EXIT_NO_PLAN
    print(summary_line(outcome.trajectory))
    _export(outcome.trajectory, args)
    return 0


def _check_outputs(args) -> list[FsPath]:
    """Every output file the command names, checked writable before any work is done: two
    outputs in one file, or a figure in a format we do not write, are refused."""
    named = {k: getattr(args, k) for k in OUTPUTS if getattr(args, k, None)}
    if "plot" in named:
        from spctom_casadi.analysis.plots import figure_format

        figure_format(named["plot"])
    seen: dict[FsPath, str] = {}
    for k, target in named.items():
        where = FsPath(target).resolve()
        if where in seen:
            raise ValueError(f"--{seen[where]} and --{k} name the same file {target}")
        seen[where] = k
    return [check_writable(target) for target in named.values()]


def _discard_outputs(args) -> None:
    """A failed run leaves no earlier run's files under the names it was asked to write."""
    for k in OUTPUTS:
        if getattr(args, k, None):
            remove_quietly(getattr(args, k))


def _raise_if_interrupted(status: str) -> None:
    """Ipopt turns Ctrl-C into NonIpopt_Exception_Thrown: a failure that is an interrupt."""
    if _SIGINT["received"] or status == Status.INTERRUPTED:
        raise KeyboardInterrupt


def _write_failure(args, report: dict) -> None:
    """Exit 3: the --json gets the failure report (status, message), nothing else is left."""
    _discard_outputs(args)
    if args.json:
        with atomic_write(args.json) as fh:
            json.dump(report, fh, indent=2, default=str)


def _export(traj: Trajectory, args) -> None:
    """Every output of a certified plan, published together once all are written."""
    targets = [getattr(args, k) for k in OUTPUTS if getattr(args, k, None)]
    with StagedOutputs(targets) as out:
        if args.json:
            traj.to_json(out.temporary(args.json))
        if args.csv:
            traj.to_csv(out.temporary(args.csv), rate_hz=args.rate)
        if args.plot:
            from spctom_casadi.analysis import plots

            fmt = plots.figure_format(args.plot)  # the target's, not the temporary file's
            plots.save(plots.summary(traj), out.temporary(args.plot), fmt)
        if getattr(args, "npz", None):
            traj.save(out.temporary(args.npz))
    for target in targets:
        print(f"wrote {target}")


def cmd_simulate(args) -> int:
    from spctom_casadi.analysis.simulate import simulate_tracking

    _check_outputs(args)
    dyn, limits = _problem(args)
    try:
        traj = solve(args.method, dyn, limits, args)
    except PlanningError as err:
        _raise_if_interrupted(err.status)
        print(f"no plan: {err}", file=sys.stderr)
        _discard_outputs(args)
        return EXIT_NO_PLAN
    result = simulate_tracking(traj, feedforward=args.feedforward)
    m = result.measures()
    print(summary_line(traj))
    rms = ", ".join(f"{v:.2f}" for v in m["rms_joint_error_deg"])
    print(
        f"tracking (PID {1 / (result.t[1] - result.t[0]):.0f} Hz): max Cartesian error "
        f"{m['max_cartesian_error_cm']:.2f} cm, max distance from the path "
        f"{m['max_path_error_cm']:.2f} cm, RMS joint errors [{rms}] deg"
    )
    targets = [getattr(args, k) for k in ("json", "plot") if getattr(args, k, None)]
    with StagedOutputs(targets) as out:
        if args.json:
            out.temporary(args.json).write_text(json.dumps(m, indent=2, default=float))
        if args.plot:
            from spctom_casadi.analysis import plots

            fmt = plots.figure_format(args.plot)
            plots.save(plots.tracking(result), out.temporary(args.plot), fmt)
    return 0


def _joint_values(text: str):
    """'2.0' (every joint) or '2,2,3,...' (per joint): the type of retime's limit options."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected one number, or one per joint separated by commas (2 or 2,2,3), got {text!r}"
        ) from None
    return values[0] if len(values) == 1 else np.asarray(values)


def _position_limits(args) -> tuple | None:
    given = (args.position_min, args.position_max)
    if all(g is None for g in given):
        return None
    if any(g is None for g in given):
        raise ValueError("retime: give both --position-min and --position-max, or neither")
    return given


def cmd_retime(args) -> int:
    from spctom_casadi.retime import read_waypoints, retime

    _check_outputs(args)
    waypoints, names = read_waypoints(args.waypoints)
    options = {"intervals": args.intervals} if args.method in (None, "ipopt") and args.jerk else {}
    try:
        traj = retime(
            waypoints,
            velocity=args.velocity,
            acceleration=args.acceleration,
            jerk=args.jerk,
            duration=args.duration,
            method=args.method,
            joint_names=names,
            position_limits=_position_limits(args),
            name=str(args.waypoints),
            **options,
        )
    except PlanningError as err:
        print(f"no plan: {err}", file=sys.stderr)
        return EXIT_NO_PLAN
    r = traj.check_result.ratios
    worst = {"velocity": "joint_velocity", "acceleration": "torque", "jerk": "torque_rate"}
    print(
        f"retime {args.waypoints} ({len(waypoints)} waypoints, {waypoints.shape[1]} joints) "
        f"{traj.method}: T = {traj.motion_time:.4f} s, worst ratios "
        + ", ".join(f"{k} {r[v]:.4f}" for k, v in worst.items() if v in r)
        + f", status {traj.status}"
    )
    _export(traj, args)
    return 0


def cmd_study(args) -> int:
    from spctom_casadi.studies.runner import run_studies

    out = FsPath(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"study --out {out} is a file, not a folder")
    check_writable(out / "report.md")
    return run_studies(args.name, out, progress=_progress)


def cmd_batch(args) -> int:
    from spctom_casadi import batch

    result = batch.run(
        args.jobs,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        retry_failed=args.retry_failed,
        force=args.force,
        progress=not args.quiet,
    )
    for row in result.failed:
        print(f"{row['job']}: {row['status']}: {row['message']}", file=sys.stderr)
    print(f"batch: {result.counts()}; wrote {', '.join(map(str, result.files))}")
    return EXIT_NO_PLAN if result.failed else 0


def _add_solver_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--method",
        default="ipopt",
        choices=METHODS,
        help="ipopt: SPCTOM to optimality (default); pctom: torque-only "
        "time-optimal; ftm: the thesis's spline + Flexible Tolerance Method; "
        "quintic: the slowest-safe quintic baseline",
    )
    p.add_argument("--intervals", type=INTERVALS, default=200, help="Ipopt grid size N")
    p.add_argument(
        "--refine", type=REFINE, help="Ipopt: double N until T changes by < REFINE (relative)"
    )
    p.add_argument(
        "--guess", default="quintic", choices=("quintic", "pctom"), help="Ipopt initial guess"
    )
    p.add_argument(
        "--control",
        default="linear",
        choices=CONTROLS,
        help="Ipopt pseudo-jerk: linear in each interval and continuous (default; the motion "
        "time converges at second order in the step), constant per interval (first order), "
        "or linear and free to jump at the nodes (second order, more iterations)",
    )
    p.add_argument("--grid", type=GRID, help="PCTOM s-grid intervals (default 1000)")


def _state_values(text: str) -> list[float]:
    """'S,SD[,SDD]': a boundary state's s, sd and sdd (docs/online.md)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if not 1 <= len(values) <= 3:
        raise argparse.ArgumentTypeError(f"expected S,SD[,SDD] (e.g. 0.3,0.4,0), got {text!r}")
    return values


def _add_states(p: argparse.ArgumentParser) -> None:
    for name, default in (("start", "rest at s = 0"), ("end", "rest at s = 1")):
        p.add_argument(
            f"--{name}",
            type=_state_values,
            metavar="S,SD[,SDD]",
            help=f"the {name} state: s, sd [1/s], sdd [1/s^2] (default {default}; "
            "ipopt and pctom; docs/online.md)",
        )
    p.add_argument(
        "--duration",
        type=DURATION,
        help="a motion of exactly this time [s] within the limits, needing the least "
        "fraction of them (ipopt; quintic: the quintic of that time); exit 3 below the optimum",
    )
    p.add_argument(
        "--stop-by",
        type=float,
        metavar="S",
        help="end with the soonest stop at rest, anywhere up to s = S (ipopt)",
    )


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="spctom", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = ap.add_subparsers(dest="command", required=True)

    def add(name: str, help: str, example: str):
        return sub.add_parser(
            name,
            help=help,
            description=f"{help}.\n\nexample:\n  {example}",
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )

    add("models", "list built-in robots, paths and limit sets", "spctom models")
    p = add(
        "compile",
        "compile a robot's path coefficients and its NLP pieces now (e.g. in an install "
        "script), so that every new path plans compiled from its first run",
        "spctom compile --robot ur5.urdf --tip tool0 --limits-file ur5_limits.toml",
    )
    _add_problem(p)
    p.add_argument(
        "--control",
        choices=CONTROLS,
        default="linear",
        help="the pseudo-jerk form to compile for (default linear)",
    )
    p.add_argument(
        "--retime",
        type=int,
        metavar="JOINTS",
        help="compile plain retiming (spctom retime) with this many joints instead",
    )
    p.add_argument(
        "--velocity", action="store_true", help="with --retime: with joint velocity limits"
    )
    p.add_argument(
        "--no-jerk", action="store_true", help="with --retime: without jerk limits (the PCTOM only)"
    )
    p = add(
        "coefficients",
        "print or export the path coefficients",
        "spctom coefficients --robot elbow --path parabolic --points 101 --csv c.csv",
    )
    _add_problem(p, limits=False)
    p.add_argument("--points", type=POINTS, default=11, help="grid points in s (default 11)")
    p.add_argument("--csv", help="write every coefficient on the grid to CSV")
    p = add(
        "solve",
        "plan a motion and certify it against the limits",
        "spctom solve --robot scorbot --path line --limits low --method ipopt "
        "--json plan.json --csv plan.csv --rate 200 --plot plan.png",
    )
    _add_problem(p)
    _add_solver_options(p)
    _add_states(p)
    p.add_argument("--json", help="write the JSON report")
    p.add_argument("--csv", help="write the trajectory (t, s, ..., torques, rates) to CSV")
    p.add_argument("--rate", type=RATE, help="CSV sample rate [Hz], e.g. 200 for a controller")
    p.add_argument("--plot", help="write the summary figure (PNG, PDF or SVG by its suffix)")
    p.add_argument("--npz", help="write the plan's nodes, for Trajectory.load (NPZ)")
    p = add(
        "simulate",
        "PID tracking simulation of a planned motion (SCORBOT + friction)",
        "spctom simulate --robot scorbot --path line --method pctom --plot track.png",
    )
    _add_problem(p)
    _add_solver_options(p)
    p.add_argument("--json", help="write the tracking report")
    p.add_argument(
        "--feedforward",
        choices=("gravity", "model"),
        help="add gravity or planned-torque feed-forward (default: none, as in the thesis)",
    )
    p.add_argument("--plot", help="write the tracking figure (PNG)")
    p = add(
        "retime",
        "time a joint path through waypoints within joint velocity/acceleration/jerk limits "
        "(no robot model)",
        "spctom retime waypoints.csv --velocity 2 --acceleration 5 --jerk 50 --csv plan.csv "
        "--rate 500",
    )
    p.add_argument("waypoints", help="CSV: one row per waypoint, optional header of joint names")
    for name, unit in (("velocity", "rad/s"), ("acceleration", "rad/s^2"), ("jerk", "rad/s^3")):
        p.add_argument(
            f"--{name}",
            type=_joint_values,
            required=name == "acceleration",
            help=f"|joint {name}| limit [{unit}]: one value, or one per joint (a,b,c,...)",
        )
    for end in ("min", "max"):
        p.add_argument(
            f"--position-{end}",
            type=_joint_values,
            help=f"joint position {end} [rad], one value or one per joint: the spline through "
            "the waypoints is kept inside (give both; a negative list as --position-min=-1,-2)",
        )
    p.add_argument("--duration", type=DURATION, help="a fixed motion time [s] (>= the optimum)")
    p.add_argument(
        "--method",
        choices=("ipopt", "pctom"),
        help="default: ipopt with --jerk (smooth), pctom without (bang-bang acceleration)",
    )
    p.add_argument("--intervals", type=INTERVALS, default=200, help="Ipopt grid size N")
    p.add_argument("--json", help="write the JSON report")
    p.add_argument("--csv", help="write the trajectory (t, s, ..., q, qd, qdd, qddd) to CSV")
    p.add_argument("--rate", type=RATE, help="CSV sample rate [Hz]")
    p.add_argument("--plot", help="write the summary figure (PNG)")
    p = add(
        "study",
        "run a study (or all) and write its report",
        "spctom study all --out results   # studies: curves, thesis_tables, "
        "jerk_convergence, ftm_grid_sensitivity, tracking",
    )
    p.add_argument("name", help="study name or 'all'")
    p.add_argument("--out", default="results", help="output folder (default results/)")
    _add_batch(add)
    return ap


def _add_batch(add) -> None:
    p = add(
        "batch",
        "plan every job of a TOML or CSV job file (resumable; local cores or Dask)",
        "spctom batch jobs.toml --out out/batch   # docs/batch.md: the job file format",
    )
    p.add_argument("jobs", help="job file (.toml with [[job]] tables, or .csv)")
    p.add_argument("--out", required=True, help="output folder (plans/, summary.csv)")
    p.add_argument("--workers", type=int, help="local processes (default: every core)")
    p.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786")
    p.add_argument("--retry-failed", action="store_true", help="solve failed jobs again")
    p.add_argument("--force", action="store_true", help="solve every job again")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


COMMANDS = {
    "models": cmd_models,
    "compile": cmd_compile,
    "coefficients": cmd_coefficients,
    "solve": cmd_solve,
    "simulate": cmd_simulate,
    "retime": cmd_retime,
    "study": cmd_study,
    "batch": cmd_batch,
}


def main(argv: list[str] | None = None) -> int:
    try:
        args = parser().parse_args(argv)
    except SystemExit as stop:  # a refused option (exit 2): no stale outputs either
        if stop.code:
            _discard_outputs(_output_options(argv))
        raise
    with _watching_sigint():
        try:
            status = COMMANDS[args.command](args)
            if _SIGINT["received"]:  # the signal landed in C code that swallowed it
                raise KeyboardInterrupt
            return status
        except BaseException as err:
            return _failed(args, err)


def _failed(args, err: BaseException) -> int:
    """The exit status of a run that raised; no output of it (or of an earlier run) stays."""
    # after Ctrl-C any error is the interrupt: CasADi's C code can turn it into SystemError
    if isinstance(err, KeyboardInterrupt) or (_SIGINT["received"] and isinstance(err, Exception)):
        terminated = _SIGINT["signal"] == signal.SIGTERM
        print(f"{'terminated' if terminated else 'interrupted'}: {_kept(args)}", file=sys.stderr)
        _discard_outputs(args)
        return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
    if isinstance(err, ModelFileError | PathError | ValueError | OSError):  # OSError: full disk
        print(f"error: {err}", file=sys.stderr)
        _discard_outputs(args)
        return EXIT_BAD_INPUT
    _discard_outputs(args)  # an unexpected error: the traceback is for a bug report
    raise err


def _kept(args) -> str:
    """What an interrupted run leaves: nothing, but a batch's finished jobs (it resumes)."""
    if getattr(args, "command", None) == "batch":
        return (
            f"the finished jobs' plans and records are kept in {args.out} (the same command "
            "resumes the rest)"
        )
    return "nothing written"


def _output_options(argv: list[str] | None) -> argparse.Namespace:
    """The output names of a command line whose other options are refused."""
    p = argparse.ArgumentParser(add_help=False, exit_on_error=False)
    for k in OUTPUTS:
        p.add_argument(f"--{k}")
    try:
        return p.parse_known_args(sys.argv[1:] if argv is None else argv)[0]
    except (argparse.ArgumentError, SystemExit):  # e.g. "--json" without its file name
        return argparse.Namespace()


@contextlib.contextmanager
def _watching_sigint():
    """Ctrl-C raises KeyboardInterrupt as usual and is remembered, so that a solver which
    reports it as a failure status (Ipopt) still ends the run with exit 130; SIGTERM ends it
    the same way (nothing written), with exit 143."""

    def on_signal(signum, frame):
        _SIGINT["received"], _SIGINT["signal"] = True, signum
        raise KeyboardInterrupt

    _SIGINT["received"], _SIGINT["signal"] = False, None
    previous = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(ValueError):  # not the main thread: the defaults stay
            previous[sig] = signal.signal(sig, on_signal)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == "__main__":
    sys.exit(main())
