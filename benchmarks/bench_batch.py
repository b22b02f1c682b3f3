"""Benchmark of batch planning (issue 15): jobs per second on about 50 problems for

- ``spctom batch`` with 1 local worker (in this process) and with 2 (a process pool),
- a ``dask.distributed.LocalCluster`` of 2 worker processes (skipped without dask),
- the serial loop of ``spctom solve`` subprocess calls it replaces (on the jobs that the
  command line can state: the waypoint paths and jerk scales have no ``spctom solve`` flag).

Problems: the thesis cases (three paths, three jerk sets, Ipopt; the PCTOM and the quintic
each), jerk scales 3 .. 100, random joint waypoint paths on the elbow, the SCORBOT and the
UR5 URDF of the tests, and problems with a fifth of the torques (infeasible). Every run is
also checked against the first: the same statuses and times (to 1e-9).

    python benchmarks/bench_batch.py [--quick] [--skip-cli] [--skip-dask]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from spctom_casadi import batch

UR5 = Path(__file__).resolve().parents[1] / "tests" / "data" / "ur5.urdf"
NOMINAL = {"elbow": [0.0, 0.6, -1.4], "scorbot": [0.0, -0.7, 1.6],
           "ur5": [0.0, -1.6, 1.2, -1.2, -1.5, 0.0]}  # fmt: skip
WEAK = {"elbow": ("[28, 28, 10]", "[500, 500, 100]"), "scorbot": ("[2, 2, 2]", "[100, 100, 100]")}
ROBOT_OF = {"parabolic": "elbow", "circular": "elbow", "line": "scorbot"}


def _job(name: str, argv: list[str] | None, **fields) -> tuple[str, str, list[str] | None]:
    lines = [f'name = "{name}"'] + [f"{k} = {_toml(v)}" for k, v in fields.items()]
    return name, "\n".join(lines), argv


def _toml(v) -> str:
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml(x)}" for k, x in v.items()) + " }"
    return f'"{v}"' if isinstance(v, str) else str(v)


def thesis_jobs() -> list:
    jobs = []
    for path in ROBOT_OF:
        for limits in ("medium", "high", "low"):
            argv = ["--path", path, "--limits", limits]
            jobs.append(_job(f"{path}-{limits}-ipopt", argv, path=path, limits=limits))
        for method in ("pctom", "quintic"):
            argv = ["--path", path, "--method", method]
            jobs.append(_job(f"{path}-{method}", argv, path=path, method=method))
    for limits in ("j20", "j50"):
        argv = ["--path", "line", "--limits", limits]
        jobs.append(_job(f"line-{limits}-ipopt", argv, path="line", limits=limits))
    return jobs


def scaled_jobs() -> list:
    return [
        _job(f"{path}-high-x{k}", None, path=path, limits="high", jerk_scale=float(k))
        for path in ("parabolic", "line")
        for k in (3, 10, 30, 100)
    ]


def waypoint_jobs(seeds: int) -> list:
    jobs = []
    for robot, method in (("elbow", "ipopt"), ("elbow", "pctom"), ("scorbot", "ipopt"),
                          ("ur5", "pctom")):  # fmt: skip
        for seed in range(seeds):
            rng = np.random.default_rng(seed)
            n = len(NOMINAL[robot])
            w = np.round(np.asarray(NOMINAL[robot]) + 0.5 * rng.standard_normal((4, n)), 3)
            fields = {"robot": str(UR5) if robot == "ur5" else robot, "method": method}
            name = f"{robot}-random{seed}-{method}"
            jobs.append(_job(name, None, waypoints=w.tolist(), **fields))
    return jobs


def weak_jobs(folder: Path) -> list:
    jobs = []
    for path, robot in ROBOT_OF.items():
        torque, jerk = WEAK[robot]
        limits_file = folder / f"weak-{robot}.toml"
        limits_file.write_text(f'robot = "{robot}"\ntorque = {torque}\n[jerk]\nmedium = {jerk}\n')
        for method in ("pctom", "ipopt"):
            argv = ["--path", path, "--limits-file", str(limits_file), "--method", method]
            jobs.append(_job(f"{path}-weak-{method}", argv, path=path,
                             limits_file=str(limits_file), method=method))  # fmt: skip
    return jobs


def write_jobs(folder: Path, jobs: list, name: str = "jobs.toml") -> Path:
    path = folder / name
    path.write_text("".join(f"[[job]]\n{fields}\n\n" for _, fields, _ in jobs))
    return path


def all_jobs(folder: Path, quick: bool) -> list:
    jobs = thesis_jobs() + scaled_jobs() + waypoint_jobs(1 if quick else 4) + weak_jobs(folder)
    return jobs[::3] if quick else jobs


def timed(label: str, n: int, run) -> tuple[str, int, float, object]:
    t0 = time.perf_counter()
    out = run()
    seconds = time.perf_counter() - t0
    print(f"  {label}: {n} jobs in {seconds:.1f} s", file=sys.stderr, flush=True)
    return label, n, seconds, out


def cli_loop(jobs: list, folder: Path) -> dict:
    """``spctom solve`` once per job, as a shell loop would: {name: (status, T)}."""
    import json

    out = {}
    folder.mkdir(parents=True, exist_ok=True)
    spctom = [sys.executable, "-m", "spctom_casadi.cli"]  # the `spctom` script, on any PATH
    for name, _, argv in jobs:
        report = folder / f"{name}.json"
        subprocess.run([*spctom, "solve", *argv, "--json", str(report)], capture_output=True)
        r = json.loads(report.read_text()) if report.exists() else {"status": "bad_input"}
        out[name] = (r["status"], r.get("motion_time"))
    return out


def on_dask(jobs: Path, out: Path):
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        return batch.run(jobs, out, scheduler=cluster.scheduler_address, progress=False)


def _results(b) -> dict:
    return {r["job"]: (r["status"], r["motion_time"]) for r in b.rows}


def mismatches(reference: dict, other: dict) -> int:
    bad = 0
    for name, (status, t) in other.items():
        s0, t0 = reference[name]
        bad += status != s0 or (t is not None and abs(t - t0) > 1e-9 * t0)
    return bad


def table(title: str, runs: list, checks: list[int]) -> None:
    print(f"\n{title}\n")
    print("| run | jobs | seconds | jobs / s | results differing from the 1-worker batch |")
    print("|---|---|---|---|---|")
    for (label, count, seconds, _), bad in zip(runs, checks, strict=True):
        print(f"| {label} | {count} | {seconds:.1f} | {count / seconds:.2f} | {bad} |")


def batch_runs(jobs_file: Path, n: int, out: Path, dask: bool) -> list:
    runs = [
        timed("spctom batch, 1 worker", n, lambda: batch.run(
            jobs_file, out / "w1", workers=1, progress=False)),
        timed("spctom batch, 2 workers", n, lambda: batch.run(
            jobs_file, out / "w2", workers=2, progress=False)),
    ]  # fmt: skip
    if dask:
        runs.append(timed("Dask LocalCluster, 2 workers", n,
                          lambda: on_dask(jobs_file, out / "dask")))  # fmt: skip
    return runs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="a third of the jobs, one seed")
    ap.add_argument("--skip-cli", action="store_true")
    ap.add_argument("--skip-dask", action="store_true")
    args = ap.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="bench_batch_"))
    try:
        jobs = all_jobs(folder, args.quick)
        runs = batch_runs(write_jobs(folder, jobs), len(jobs), folder / "all", not args.skip_dask)
        reference = _results(runs[0][3])
        statuses = sorted({s for s, _ in reference.values()})
        counts = ", ".join(f"{sum(v[0] == s for v in reference.values())} {s}" for s in statuses)
        table(f"All {len(jobs)} problems ({counts})", runs,
              [mismatches(reference, _results(r[3])) for r in runs])  # fmt: skip
        if args.skip_cli:
            return
        # the loop it replaces, on the jobs `spctom solve` can state, against the batch on them
        stated = [j for j in jobs if j[2] is not None]
        runs = batch_runs(write_jobs(folder, stated, "stated.toml"), len(stated),
                          folder / "stated", dask=False)  # fmt: skip
        label = "serial loop of spctom solve"
        runs.append(timed(label, len(stated), lambda: cli_loop(stated, folder / "cli")))
        table(f"The {len(stated)} problems `spctom solve` can state", runs,
              [mismatches(reference, _results(r[3]) if i < 2 else r[3])
               for i, r in enumerate(runs)])  # fmt: skip
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
