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

Exit status: 0 success, 2 bad input, 3 no plan (the solver's status is printed).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path as FsPath

import numpy as np

from spctom_casadi import solvers
from spctom_casadi.batch.problem import Problem, failure_report, solve_problem
from spctom_casadi.errors import PathError, PlanningError
from spctom_casadi.model.files import (
    ModelFileError,
    builtin_names,
    limit_set_names,
)
from spctom_casadi.problem.dynamics import FIELDS, PathDynamics
from spctom_casadi.solvers import METHODS
from spctom_casadi.trajectory import Trajectory

EXIT_BAD_INPUT, EXIT_NO_PLAN = 2, 3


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
    p.add_argument(
        "--plan-friction",
        action="store_true",
        help="include the robot file's Coulomb and viscous friction in the plan",
    )
    if limits:
        p.add_argument(
            "--limits",
            default="medium",
            help="limit set name: medium, high, low (and j20, j50 for the SCORBOT); default medium",
        )
        p.add_argument("--limits-file", help="limits .toml file (default: the robot's)")


def _problem(args) -> tuple[PathDynamics, object]:
    """The problem the flags name, built as a batch job's is (:class:`Problem`)."""
    problem = Problem(
        path=args.path,
        robot=args.robot,
        branch=args.branch,
        plan_friction=args.plan_friction,
        limits=getattr(args, "limits", None),
        limits_file=getattr(args, "limits_file", None),
    )
    dyn = problem.dynamics()
    return dyn, problem.limits_for(dyn) if hasattr(args, "limits") else None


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
        np.savetxt(args.csv, table, delimiter=",", header=",".join(head), comments="")
        print(f"wrote {args.csv} ({table.shape[0]} rows)")
        return 0
    cols = ["s"] + [f"{k}{j + 1}" for k in ("A", "B", "Cg") for j in range(dyn.n)]
    idx = [0] + [1 + FIELDS.index(k) * dyn.n + j for k in ("A", "B", "Cg") for j in range(dyn.n)]
    print(" ".join(f"{c:>10}" for c in cols))
    for row in table[:, idx]:
        print(" ".join(f"{v:10.4f}" for v in row))
    return 0


def solve(method: str, dyn: PathDynamics, limits, args) -> Trajectory:
    """The CLI's options for one solver; every solver returns a certified Trajectory or
    raises PlanningError (:func:`spctom_casadi.solvers.solve`)."""
    return solvers.solve(method, dyn, limits, **solver_options(method, args))


def solver_options(method: str, args) -> dict:
    """The solver keywords the command-line flags give."""
    return {
        "pctom": {"n_grid": args.grid or 1000},
        "ipopt": {
            "intervals": args.intervals,
            "refine_tol": args.refine,
            "guess": args.guess,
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
    dyn, limits = _problem(args)
    outcome = solve_problem(dyn, limits, args.method, solver_options(args.method, args))
    if not outcome.ok:
        print(f"no plan: {outcome.status}: {outcome.message}", file=sys.stderr)
        if args.json:
            report = failure_report(dyn, limits, args.method, outcome)
            FsPath(args.json).write_text(json.dumps(report, indent=2, default=str))
        return EXIT_NO_PLAN
    print(summary_line(outcome.trajectory))
    _export(outcome.trajectory, args)
    return 0


def _export(traj: Trajectory, args) -> None:
    for name in ("json", "csv", "plot"):
        if getattr(args, name, None):
            FsPath(getattr(args, name)).parent.mkdir(parents=True, exist_ok=True)
    if args.json:
        traj.to_json(args.json)
    if args.csv:
        traj.to_csv(args.csv, rate_hz=args.rate)
    if args.plot:
        from spctom_casadi.analysis import plots

        plots.save(plots.summary(traj), args.plot)
    for name in ("json", "csv", "plot"):
        if getattr(args, name, None):
            print(f"wrote {getattr(args, name)}")


def cmd_simulate(args) -> int:
    from spctom_casadi.analysis.simulate import simulate_tracking

    dyn, limits = _problem(args)
    try:
        traj = solve(args.method, dyn, limits, args)
    except PlanningError as err:
        print(f"no plan: {err}", file=sys.stderr)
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
    if args.json:
        FsPath(args.json).parent.mkdir(parents=True, exist_ok=True)
        FsPath(args.json).write_text(json.dumps(m, indent=2, default=float))
    if args.plot:
        from spctom_casadi.analysis import plots

        plots.save(plots.tracking(result), args.plot)
    return 0


def cmd_study(args) -> int:
    from spctom_casadi.studies.runner import run_studies

    return run_studies(args.name, FsPath(args.out), progress=_progress)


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
    p.add_argument("--intervals", type=int, default=200, help="Ipopt grid size N")
    p.add_argument("--refine", type=float, help="Ipopt: double N until T changes < REFINE")
    p.add_argument(
        "--guess", default="quintic", choices=("quintic", "pctom"), help="Ipopt initial guess"
    )
    p.add_argument("--grid", type=int, help="PCTOM s-grid intervals (default 1000)")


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
        "coefficients",
        "print or export the path coefficients",
        "spctom coefficients --robot elbow --path parabolic --points 101 --csv c.csv",
    )
    _add_problem(p, limits=False)
    p.add_argument("--points", type=int, default=11, help="grid points in s (default 11)")
    p.add_argument("--csv", help="write every coefficient on the grid to CSV")
    p = add(
        "solve",
        "plan a motion and certify it against the limits",
        "spctom solve --robot scorbot --path line --limits low --method ipopt "
        "--json plan.json --csv plan.csv --rate 200 --plot plan.png",
    )
    _add_problem(p)
    _add_solver_options(p)
    p.add_argument("--json", help="write the JSON report")
    p.add_argument("--csv", help="write the trajectory (t, s, ..., torques, rates) to CSV")
    p.add_argument("--rate", type=float, help="CSV sample rate [Hz], e.g. 200 for a controller")
    p.add_argument("--plot", help="write the summary figure (PNG)")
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
    "coefficients": cmd_coefficients,
    "solve": cmd_solve,
    "simulate": cmd_simulate,
    "study": cmd_study,
    "batch": cmd_batch,
}


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except (ModelFileError, PathError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
