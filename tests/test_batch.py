"""Batch planning (issue 15): a batch gives what one `spctom solve` each gives; it resumes
after Ctrl-C or SIGKILL without doing a job twice or leaving a half-written file; a Dask
LocalCluster gives the same results; the job files and the engine's ordering.

The batch of the module fixture: the thesis cases with the PCTOM and Ipopt, a jerk scale,
the quintic, random joint waypoints on the elbow and on the UR5 URDF, one infeasible
problem (torques at a fifth of the elbow's: gravity alone needs more) and two bad inputs
(an unknown limit set, a missing path file)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from spctom_casadi import batch, cli, load_limits, load_path, load_robot, solvers
from spctom_casadi.batch.engine import Engine, Task
from spctom_casadi.batch.jobs import read_jobs
from spctom_casadi.batch.store import write_atomic
from spctom_casadi.errors import ModelFileError
from spctom_casadi.model.files import model_file
from spctom_casadi.model.joint_path import waypoint_path
from spctom_casadi.model.urdf import load_urdf
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.trajectory import Trajectory

UR5 = Path(__file__).parent / "data" / "ur5.urdf"
ELBOW_WAYPOINTS = [[0.14, 0.93, -1.27], [-0.52, 0.96, -1.22], [-0.21, 0.83, -1.25],
                   [0.12, 0.61, -1.18]]  # fmt: skip
UR5_WAYPOINTS = [  # nominal pose + 0.6 N(0, 1), seed 0 (benchmarks/robustness.py's recipe)
    [0.08, -1.68, 1.58, -1.14, -1.82, 0.22],
    [0.78, -1.03, 0.78, -1.96, -1.87, 0.02],
    [-1.4, -1.73, 0.45, -1.64, -1.83, -0.19],
    [0.25, -0.97, 1.12, -0.38, -1.9, 0.21],
]
WEAK_LIMITS = """robot = "elbow"
torque = [28, 28, 10]   # a fifth of the elbow's: below what gravity needs on the parabola
[jerk]
medium = [500, 500, 100]
"""
# (job name, TOML fields, the equivalent `spctom solve` arguments or None)
JOBS = [
    ("parabolic-ipopt", 'path = "parabolic"\noptions = { intervals = 60 }',
     ["--path", "parabolic", "--intervals", "60"]),
    ("parabolic-pctom", 'path = "parabolic"\nmethod = "pctom"',
     ["--path", "parabolic", "--method", "pctom"]),
    ("circular-high-pctom", 'path = "circular"\nlimits = "high"\nmethod = "pctom"\n'
     "options = { intervals = 500 }",
     ["--path", "circular", "--limits", "high", "--method", "pctom", "--grid", "500"]),
    ("line-low-ipopt", 'path = "line"\nlimits = "low"\noptions = { intervals = 60 }',
     ["--path", "line", "--limits", "low", "--intervals", "60"]),
    ("line-quintic", 'path = "line"\nmethod = "quintic"',
     ["--path", "line", "--method", "quintic"]),
    ("parabolic-weak", 'path = "parabolic"\nlimits_file = "weak.toml"\nmethod = "pctom"',
     ["--path", "parabolic", "--limits-file", "{dir}/weak.toml", "--method", "pctom"]),
    ("parabolic-no-set", 'path = "parabolic"\nlimits = "nope"',
     ["--path", "parabolic", "--limits", "nope"]),
    ("missing-path-file", 'path = "nowhere.toml"', ["--path", "{dir}/nowhere.toml"]),
    ("parabolic-high-x10", 'path = "parabolic"\nlimits = "high"\njerk_scale = 10.0\n'
     "options = { intervals = 60 }", None),
    ("elbow-waypoints", f'robot = "elbow"\nwaypoints = {ELBOW_WAYPOINTS}\nmethod = "pctom"\n'
     "options = { intervals = 400 }", None),
    ("ur5-waypoints", f'robot = "{UR5}"\nwaypoints = {UR5_WAYPOINTS}\nmethod = "pctom"\n'
     "options = { intervals = 400 }", None),
]  # fmt: skip


def write_jobs(folder: Path, jobs=JOBS) -> Path:
    (folder / "weak.toml").write_text(WEAK_LIMITS)
    text = "".join(f'[[job]]\nname = "{name}"\n{fields}\n\n' for name, fields, _ in jobs)
    (folder / "jobs.toml").write_text(text)
    return folder / "jobs.toml"


def rows_by_job(result) -> dict[str, dict]:
    return {r["job"]: r for r in result.rows}


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("batch")
    jobs = write_jobs(folder)
    result = batch.run(jobs, folder / "out", workers=2, progress=False)
    return folder, result


def test_batch_gives_what_spctom_solve_gives(first_run, tmp_path):
    folder, result = first_run
    rows = rows_by_job(result)
    assert rows["parabolic-weak"]["status"] == "infeasible"
    assert rows["parabolic-no-set"]["status"] == "bad_input"
    assert "nope" in rows["parabolic-no-set"]["message"]
    assert "nowhere.toml" in rows["missing-path-file"]["message"]
    for name, _, argv in JOBS:
        if argv is None:
            continue
        report = tmp_path / f"{name}.json"
        argv = [a.replace("{dir}", str(folder)) for a in argv]
        code = cli.main(["solve", *argv, "--json", str(report)])
        expected = {0: "success", 3: None, 2: "bad_input"}[code]
        if code == 2:
            assert rows[name]["status"] == expected, name
            continue
        one = json.loads(report.read_text())
        assert rows[name]["status"] == one["status"], name
        if one["status"] == "success":
            # the same code on the same machine: equal to round-off and far below
            # any difference between solvers or grids (those are 1e-3 and more)
            assert rows[name]["motion_time"] == pytest.approx(one["motion_time"], rel=1e-9)


def test_jobs_beyond_the_cli_match_a_direct_solve(first_run):
    """The jerk scale and the waypoint jobs against their problems built here by hand."""
    _, result = first_run
    rows = rows_by_job(result)
    elbow = load_robot("elbow")
    direct = {
        "parabolic-high-x10": (
            PathDynamics(elbow, load_path("parabolic")),
            load_limits("elbow", "high").scale_jerk(10.0),
            "ipopt",
            {"intervals": 60},
        ),
        "elbow-waypoints": (
            PathDynamics(elbow, waypoint_path("w", ELBOW_WAYPOINTS)),
            load_limits("elbow", "medium"),
            "pctom",
            {"intervals": 400},
        ),
    }
    ur5 = load_urdf(UR5)
    direct["ur5-waypoints"] = (
        PathDynamics(ur5, waypoint_path("u", UR5_WAYPOINTS)),
        ur5.limits.planning_limits(name="urdf"),
        "pctom",
        {"intervals": 400},
    )
    for name, (dyn, limits, method, options) in direct.items():
        traj = solvers.solve(method, dyn, limits, **options)
        assert rows[name]["status"] == "success"
        assert rows[name]["motion_time"] == pytest.approx(traj.motion_time, rel=1e-9), name


def test_plan_files_reload_and_certify_densely(first_run):
    """Each stored plan, re-attached to its problem, passes a check 4x denser than the
    solvers' own (32 points per interval; benchmarks/robustness.py's re-check), within the
    stated 0.1 %; its record agrees with it."""
    folder, result = first_run
    plans = folder / "out" / "plans"
    for job in read_jobs(folder / "jobs.toml"):
        if job.name == "missing-path-file":  # no fingerprint without the file: no record
            assert not (plans / f"{job.name}.json").exists()
            continue
        record = json.loads((plans / f"{job.name}.json").read_text())
        if record["status"] != "success":
            assert not (plans / f"{job.name}.npz").exists()
            continue
        dyn = job.problem.dynamics()
        limits = solvers.planned_limits(job.method, job.problem.limits_for(dyn))
        traj = Trajectory.load(plans / f"{job.name}.npz", dyn, limits)
        assert traj.check(per_interval=32).worst <= 1.001, job.name
        assert traj.motion_time == record["motion_time"]
    summary = (folder / "out" / "summary.csv").read_text().splitlines()
    assert len(summary) == 1 + len(JOBS)


def test_a_rerun_resumes_every_job_and_rewrites_nothing(first_run):
    folder, _ = first_run
    plans = folder / "out" / "plans"
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in plans.iterdir()}
    again = batch.run(folder / "jobs.toml", folder / "out", workers=1, progress=False)
    runs = {r["job"]: r["run"] for r in again.rows}
    assert runs.pop("missing-path-file") == "solved"  # tried again: the file may be there now
    assert set(runs.values()) == {"resumed"}
    assert {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in plans.iterdir()} == before


def _pctom_jobs(folder: Path, count: int, method: str = "pctom") -> Path:
    """``count`` cheap jobs, each a different problem (grid sizes differ)."""
    key, first = {"pctom": ("intervals", 300), "ipopt": ("intervals", 30)}[method]
    jobs = [
        (f"p{k:02d}", f'path = "parabolic"\nmethod = "{method}"\n'
         f"options = {{ {key} = {first + k} }}", None)
        for k in range(count)
    ]  # fmt: skip
    return write_jobs(folder, jobs)


def test_a_changed_input_file_is_solved_again(tmp_path):
    jobs = _pctom_jobs(tmp_path, 1)
    text = jobs.read_text() + '[[job]]\nname = "own"\npath = "parabolic"\nmethod = "pctom"\n'
    jobs.write_text(text + 'limits_file = "own.toml"\noptions = { intervals = 300 }\n')
    own = tmp_path / "own.toml"
    own.write_text(WEAK_LIMITS.replace("[28, 28, 10]", "[140, 140, 50]"))
    batch.run(jobs, tmp_path / "out", workers=1, progress=False)
    own.write_text(WEAK_LIMITS.replace("[28, 28, 10]", "[150, 150, 60]"))  # new contents
    again = rows_by_job(batch.run(jobs, tmp_path / "out", workers=1, progress=False))
    assert again["own"]["run"] == "solved" and again["p00"]["run"] == "resumed"


def test_a_plan_that_no_longer_certifies_is_solved_again(tmp_path):
    """Resuming re-certifies: a stored plan sped up by 10 % (a plan on the torque limits
    then breaks them) is not taken as done, though its record is intact."""
    jobs = _pctom_jobs(tmp_path, 2)
    batch.run(jobs, tmp_path / "out", workers=1, progress=False)
    npz = tmp_path / "out" / "plans" / "p00.npz"
    data = dict(np.load(npz))
    data["t"] = data["t"] / 1.1
    data["sd"], data["sdd"] = data["sd"] * 1.1, data["sdd"] * 1.21
    data["sddd"] = data["sddd"] * 1.331
    np.savez(npz, **data)
    again = rows_by_job(batch.run(jobs, tmp_path / "out", workers=1, progress=False))
    assert again["p00"]["run"] == "solved" and again["p01"]["run"] == "resumed"


def test_a_resumed_record_is_the_plans_own(tmp_path):
    """A record edited after the run (a faster motion time, a lower ratio) is not what the
    summary reports: the resumed job's record is rebuilt from the plan it names, whose
    re-certification gives the real figures."""
    jobs = _pctom_jobs(tmp_path, 2)
    first = rows_by_job(batch.run(jobs, tmp_path / "out", workers=1, progress=False))
    record_file = tmp_path / "out" / "plans" / "p00.json"
    record = json.loads(record_file.read_text())
    record["motion_time"], record["max_torque_ratio"] = 1.0, 0.5
    record_file.write_text(json.dumps(record))
    again = rows_by_job(batch.run(jobs, tmp_path / "out", workers=1, progress=False))
    assert again["p00"]["run"] == "resumed"
    assert again["p00"]["motion_time"] == first["p00"]["motion_time"]
    # the first run's certificate and the reloaded plan's agree to round-off (store.py)
    assert again["p00"]["max_torque_ratio"] == pytest.approx(first["p00"]["max_torque_ratio"])
    assert json.loads(record_file.read_text())["motion_time"] == first["p00"]["motion_time"]


def test_a_job_whose_input_went_bad_keeps_no_old_result(tmp_path):
    """The path file of a planned job removed: the row is bad_input and the earlier
    record and plan are gone (no success on disk that today's input does not give)."""
    own = tmp_path / "own_path.toml"
    own.write_text(model_file("paths", "parabolic").read_text())
    jobs = tmp_path / "jobs.toml"
    jobs.write_text(f'[[job]]\nname = "own"\npath = "{own}"\nmethod = "pctom"\n')
    first = batch.run(jobs, tmp_path / "out", workers=1, progress=False)
    assert first.rows[0]["status"] == "success"
    own.unlink()
    row = batch.run(jobs, tmp_path / "out", workers=1, progress=False).rows[0]
    assert row["status"] == "bad_input" and "own_path.toml" in row["message"]
    assert not list((tmp_path / "out" / "plans").iterdir())


@pytest.mark.parametrize("inside", ["summary.csv", "plans/jobs.csv"])
def test_a_job_file_the_batch_would_overwrite_is_refused(tmp_path, capsys, inside):
    out = tmp_path / "out"
    jobs = out / inside
    jobs.parent.mkdir(parents=True)
    jobs.write_text("name,path,method\na,parabolic,pctom\n")
    before = jobs.read_bytes()
    assert cli.main(["batch", str(jobs), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(jobs) in err and "outside --out" in err and "Traceback" not in err
    assert jobs.read_bytes() == before and not (out / "plans" / "a.json").exists()


def _records(plans: Path) -> dict[str, tuple[int, bytes]]:
    return {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in plans.glob("*.json")}


def _complete(plans: Path) -> None:
    """Every file with a final name is whole: records parse, plans load."""
    for p in plans.glob("*.json"):
        record = json.loads(p.read_text())
        if record["status"] == "success":
            assert len(np.load(plans / record["plan"])["t"]) > 1


@pytest.mark.parametrize(
    "sig, workers, method",
    [(signal.SIGINT, 2, "pctom"), (signal.SIGKILL, 2, "pctom"), (signal.SIGINT, 1, "ipopt")],
    ids=["sigint-pool", "sigkill-pool", "sigint-in-ipopt-serial"],
)
def test_interrupt_and_resume(tmp_path, sig, workers, method):
    """Killed after its first result, the batch leaves whole files only; the re-run solves
    exactly the jobs without a record. Serially, the Ctrl-C lands inside Ipopt, which
    catches it and stops with User_Requested_Stop: that is no result to keep either."""
    jobs = _pctom_jobs(tmp_path, 12, method)
    out, plans = tmp_path / "out", tmp_path / "out" / "plans"
    cmd = [sys.executable, "-m", "spctom_casadi.cli", "batch", str(jobs), "--out", str(out)]
    proc = subprocess.Popen([*cmd, "--workers", str(workers), "--quiet"], stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not list(plans.glob("*.json")) and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(sig)
    code = proc.wait(timeout=60)
    assert code == (130 if sig == signal.SIGINT else -signal.SIGKILL)
    _complete(plans)
    done = _records(plans)
    assert 1 <= len(done) < 12  # stopped midway, not run to its end
    result = batch.run(jobs, out, workers=2, progress=False)
    runs = {r["job"]: r["run"] for r in result.rows}
    assert {r["status"] for r in result.rows} == {"success"}  # no result lost
    for name in done:  # no job done twice: earlier records resumed, untouched
        assert runs[name[:-5]] == "resumed"
        assert _records(plans)[name] == done[name]
    assert sum(v == "solved" for v in runs.values()) == 12 - len(done)
    assert not list(plans.glob(".*.tmp-*"))  # what a kill left is cleaned up
    _complete(plans)


def test_a_solve_that_ipopt_interrupted_stops_the_batch_unrecorded(tmp_path, monkeypatch):
    """In this process, Ipopt catches Ctrl-C and stops with User_Requested_Stop (status
    interrupted): the batch must stop there, keeping no record of that job."""
    from spctom_casadi.batch import problem, work

    def interrupted_second(dyn, limits, method, options=None):
        if options["intervals"] == 301:
            return problem.Outcome("interrupted", "User_Requested_Stop", 0.1)
        return problem.solve_problem(dyn, limits, method, options)

    monkeypatch.setattr(work, "solve_problem", interrupted_second)
    jobs = _pctom_jobs(tmp_path, 3)
    with pytest.raises(KeyboardInterrupt):
        batch.run(jobs, tmp_path / "out", workers=1, progress=False)
    assert sorted(p.name for p in (tmp_path / "out" / "plans").iterdir()) == [
        "p00.json", "p00.npz"
    ]  # fmt: skip


def test_dask_local_cluster_gives_the_same_results(first_run, tmp_path):
    """Two worker processes of a LocalCluster, on the fixture's jobs but the three slowest
    (a cluster's start-up already costs seconds): every method, both failures."""
    distributed = pytest.importorskip(
        "distributed", reason="dask.distributed not installed (pip install '.[cluster]')"
    )
    _, result = first_run
    local = rows_by_job(result)
    slowest = ("parabolic-ipopt", "parabolic-high-x10", "ur5-waypoints")
    subset = [j for j in JOBS if j[0] not in slowest]
    jobs = write_jobs(tmp_path, subset)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        on_dask = batch.run(jobs, tmp_path / "out", scheduler=cluster.scheduler_address,
                            progress=False)  # fmt: skip
    assert [r["job"] for r in on_dask.rows] == [name for name, _, _ in subset]
    for remote in on_dask.rows:
        here = local[remote["job"]]
        assert remote["status"] == here["status"] and remote["run"] == "solved"
        if here["status"] == "success":
            # the same code on the same machine, in another process: see above
            assert remote["motion_time"] == pytest.approx(here["motion_time"], rel=1e-9)


# --- job files -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, fragment",
    [
        ('[[job]]\nname = "a"\npath = "parabolic"\n\n[[job]]\nname = "b"\nspeed = 3\n',
         "line 5: unknown key 'speed'"),
        ('[[job]]\nname = "a"\n\n[[job]]\nname = "a"\n', "line 4: job name 'a' repeats line 1"),
        ('[[job]]\nname = "a"\nmethod = "fast"\n', "line 1: job 'a': unknown method 'fast'"),
        ('[[job]]\nname = "a b"\n', "line 1: job name 'a b'"),
        ('[[job]]\nname = "a"\nwaypoints = [[0, 1, 2]]\npath = "line"\n',
         "line 1: problem 'a': give a path or waypoints (exactly one)"),
        # once numpy's "inhomogeneous shape" and "could not convert string to float"
        ('[[job]]\nname = "a"\nwaypoints = [[0, 1], [2]]\n', "line 1: waypoints must be rows"),
        ('[[job]]\nname = "a"\nwaypoints = "0 1; 2 3"\n', "line 1: waypoints must be rows"),
        ('[[job]]\nname = "a"\nwaypoints = [["a", 1], [2, 3]]\n', "line 1: waypoints must be"),
        ('[[job]]\nname = "a"\njerk_scale = inf\n', "line 1: jerk_scale must be a finite"),
    ],
)  # fmt: skip
def test_job_file_errors_name_the_line(tmp_path, text, fragment):
    (tmp_path / "jobs.toml").write_text(text)
    with pytest.raises(ModelFileError, match=re.escape("jobs.toml, " + fragment)):
        read_jobs(tmp_path / "jobs.toml")


@pytest.mark.parametrize(
    "options, fragment",
    [
        ('{ max_time = "x" }', "max_time = 'x': a number"),  # once a Python operator error
        ('{ tolerance = "0.1" }', "tolerance = '0.1': a number"),
        ("{ knots = [0.5, true] }", "knots = [0.5, True]: the entries must be numbers"),
    ],
)
def test_a_jobs_option_of_the_wrong_type_is_named(tmp_path, options, fragment):
    (tmp_path / "jobs.toml").write_text(f'[[job]]\nname = "a"\noptions = {options}\n')
    row = batch.run(tmp_path / "jobs.toml", tmp_path / "out", workers=1, progress=False).rows[0]
    assert row["status"] == "bad_input" and fragment in row["message"]


def test_csv_job_file_reads_like_toml(tmp_path):
    (tmp_path / "jobs.csv").write_text(
        "name,robot,path,waypoints,limits,jerk_scale,method,options\n"
        'a,,line,,low,10,ipopt,"intervals=100; guess=pctom"\n'
        "b,elbow,,0 0.6 -1.4; 0.4 0.2 -1.0,,,pctom,\n"
        "c,,parabolic,,,,ipopt,intervals\n"
    )
    with pytest.raises(ModelFileError, match="jobs.csv, line 4: options: 'intervals'"):
        read_jobs(tmp_path / "jobs.csv")
    (tmp_path / "jobs.csv").write_text(
        "\n".join((tmp_path / "jobs.csv").read_text().split("\n")[:3])
    )
    a, b = read_jobs(tmp_path / "jobs.csv")
    assert a.options == {"intervals": 100, "guess": "pctom"} and a.problem.jerk_scale == 10.0
    assert a.problem.limits == "low" and a.problem.path == "line"
    assert b.problem.waypoints == ((0.0, 0.6, -1.4), (0.4, 0.2, -1.0)) and b.method == "pctom"


# --- the engine ------------------------------------------------------------------------


def _stamp(folder: str, key: str, seconds: float) -> str:
    start = time.time()
    time.sleep(seconds)
    Path(folder, key).write_text(f"{start} {time.time()}")
    return key


def _fail() -> None:
    raise RuntimeError("boom")


def test_engine_starts_a_task_after_the_ones_it_follows(tmp_path):
    """`after` holds a task back until its predecessors finish (the study runner's thesis
    tables after the FTM study), while the other worker goes on; a task's exception comes
    back as its error, not as a crash of the run."""
    tasks = [
        Task("first", _stamp, (str(tmp_path), "first", 0.6)),
        Task("other", _stamp, (str(tmp_path), "other", 0.05)),
        Task("then", _stamp, (str(tmp_path), "then", 0.0), after=("first",)),
        Task("fails", _fail),
    ]
    with Engine(workers=2) as engine:
        outcome = {t.key: (value, error) for t, value, error in engine.run(tasks)}
    assert outcome["first"] == ("first", None) and outcome["then"] == ("then", None)
    assert isinstance(outcome["fails"][1], RuntimeError)
    first_end = float((tmp_path / "first").read_text().split()[1])
    then_start = float((tmp_path / "then").read_text().split()[0])
    assert then_start >= first_end


def _sigterm_disposition() -> str:
    return str(signal.getsignal(signal.SIGTERM))


def test_a_local_worker_dies_on_sigterm_whatever_its_parent_does_with_it():
    """The batch stops its local workers with SIGTERM (engine._terminate). The CLI handles
    SIGTERM itself (a KeyboardInterrupt, exit 143), and a forked worker inherits that: the
    worker took its own termination for a task's failure and waited for the next task, so a
    Ctrl-C'd pool batch exited after 20 s (its join waits 10 s per worker) instead of 0.2 s.
    A worker's SIGTERM is the default action, whatever the parent installed."""
    previous = signal.signal(signal.SIGTERM, lambda *_: None)  # as the CLI's handler does
    try:
        with Engine(workers=2) as engine:
            [(_, value, error)] = list(engine.run([Task("t", _sigterm_disposition)]))
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert error is None and value == str(signal.SIG_DFL)


def _swallow_ctrl_c() -> str:
    """What CasADi and Ipopt may do with a Ctrl-C: catch it and return a failure."""
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1)
    except KeyboardInterrupt:
        return "not_converged"
    return "no signal"


def test_a_ctrl_c_caught_inside_a_serial_task_still_stops_the_run():
    with Engine(workers=1) as engine, pytest.raises(KeyboardInterrupt):
        for _ in engine.run([Task("solve", _swallow_ctrl_c), Task("next", time.sleep, (0,))]):
            pytest.fail("the swallowed Ctrl-C's result reached the caller")


def _crash(folder: str) -> None:
    with open(Path(folder, "attempts"), "a") as fh:
        fh.write("x")
    time.sleep(0.1)  # let the other worker take a task, which the crash then fails too
    os._exit(1)  # as a segfault in a solver would end the worker


def test_a_worker_crash_fails_only_the_task_that_causes_it(tmp_path):
    """A worker that dies breaks the whole pool: the engine takes the tasks that were
    running again in a new pool, a suspect alone, so that only the crashing task (run
    twice: once with others, once alone) reports the crash."""
    tasks = [Task("crash", _crash, (str(tmp_path),))]
    tasks += [Task(f"ok{k}", _stamp, (str(tmp_path), f"ok{k}", 0.2)) for k in range(5)]
    with Engine(workers=2) as engine:
        outcome = {t.key: (value, error) for t, value, error in engine.run(tasks)}
    assert all(outcome[f"ok{k}"] == (f"ok{k}", None) for k in range(5))
    assert outcome["crash"][0] is None and "BrokenProcessPool" in type(outcome["crash"][1]).__name__
    assert (tmp_path / "attempts").read_text() == "xx"


def test_atomic_write_keeps_the_old_content_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "plan.json"
    target.write_bytes(b"old")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError):
        write_atomic(target, b"new content")
    assert target.read_bytes() == b"old" and list(tmp_path.iterdir()) == [target]


def _fake_study(name: str, out: str) -> tuple[str, str, float]:
    """A study's place in the runner: stamps its start and end, returns its section."""
    _stamp(out, name, 0.8 if name == "ftm_grid_sensitivity" else 0.05)
    return name, f"## {name}\n\nbody of {name}\n", 0.0


def _fake_part(ctx, key: str) -> None:
    with open(ctx.out / "runs", "a") as fh:
        fh.write(f"{key}\n")
    _stamp(str(ctx.out), key, 0.3)


def _fake_parts(name: str) -> list:
    """Two parts of the FTM study (one after the other) and one the mesh study shares."""
    from spctom_casadi.studies.common import Part

    shared = Part("shared", _fake_part, ("shared",))
    if name == "ftm_grid_sensitivity":
        return [Part("p1", _fake_part, ("p1",)), Part("p2", _fake_part, ("p2",), ("p1",)), shared]
    return [shared] if name == "mesh_convergence" else []


def test_study_runner_runs_every_study_once_on_the_engine(tmp_path, monkeypatch):
    """`spctom study all` on two local workers: each study once, after its parts (each part
    once, even when two studies list it; a part after the parts it names), the thesis tables
    only after the FTM study whose cached solves they read, every section in the report."""
    from spctom_casadi.studies import runner

    monkeypatch.setattr(runner, "_run_one", _fake_study)  # forked workers inherit it
    monkeypatch.setattr(runner, "_parts", _fake_parts)
    lines = []
    assert runner.run_studies("all", tmp_path, progress=lines.append, workers=2) == 0
    keys = [*runner.STUDIES, "p1", "p2", "shared"]
    stamps = {n: [float(v) for v in (tmp_path / n).read_text().split()] for n in keys}
    assert stamps["thesis_tables"][0] >= stamps["ftm_grid_sensitivity"][1]
    assert stamps["p2"][0] >= stamps["p1"][1]
    for part in ("p1", "p2", "shared"):
        assert stamps["ftm_grid_sensitivity"][0] >= stamps[part][1]
    assert stamps["mesh_convergence"][0] >= stamps["shared"][1]
    assert sorted((tmp_path / "runs").read_text().split()) == ["p1", "p2", "shared"]
    # one progress line per part, counting every task
    total = len(runner.STUDIES) + 3
    assert sum(f"/{total}] " in line for line in lines) == 3, lines
    report = (tmp_path / "report.md").read_text()
    assert all(report.count(f"body of {n}\n") == 1 for n in runner.STUDIES)
    # the run-time table charges each part to the first study listing it (0.3 s each)
    row = next(line for line in report.splitlines() if line.startswith("| ftm_grid_sensitivity"))
    assert row.split("|")[2].strip() == "1"  # p1 + p2 + shared = 0.9 s


def test_parquet_summary_holds_the_csv_rows(first_run):
    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow not installed: no Parquet")
    folder, result = first_run
    table = pq.read_table(folder / "out" / "summary.parquet").to_pylist()
    assert [r["job"] for r in table] == [r["job"] for r in result.rows]
    for row, stored in zip(result.rows, table, strict=True):
        assert stored["status"] == row["status"] and stored["motion_time"] == row["motion_time"]


def test_jobs_on_one_model_share_it_until_its_file_changes(tmp_path):
    """A worker builds the PathDynamics once for jobs that differ in limits, method or
    options; an edited model file is a new model."""
    from spctom_casadi.batch import work
    from spctom_casadi.batch.jobs import Job
    from spctom_casadi.batch.problem import Problem

    path_file = tmp_path / "line.toml"
    builtin = resources.files("spctom_casadi.models") / "paths" / "line.toml"
    path_file.write_text(builtin.read_text())
    a = Job("a", Problem(path=str(path_file), limits="low"), "pctom")
    b = Job("b", Problem(path=str(path_file), limits="high", jerk_scale=2.0), "ipopt")
    first = work.model(a)
    assert work.model(b) is first
    path_file.write_text(path_file.read_text() + "\n# edited\n")
    assert work.model(a) is not first


@pytest.mark.parametrize("value", [1e9, 10**9, 2, "200", True])
def test_a_jobs_grid_size_has_a_bound(value):
    # a batch job's options come from a file and reach the solver as they are: a grid of
    # 1e9 intervals once asked for terabytes; refused naming the option and the bound
    from spctom_casadi.problem.dynamics import PathDynamics

    dyn = PathDynamics(load_robot("elbow"), load_path("parabolic"))
    with pytest.raises(ValueError, match=r"intervals = .*integer from 4 to 5000"):
        solvers.solve("ipopt", dyn, load_limits("elbow", "medium"), intervals=value)


@pytest.mark.parametrize(
    "method, option, value, bound",
    [
        ("ftm", "max_evaluations", 1e12, "integer from 1 to 1000000"),
        ("ftm", "starts", 10**9, "list of 1 to 64"),  # once "'int' object is not iterable"
        ("ftm", "reference_intervals", 10**9, "integer from 10 to 20000"),
        ("ipopt", "max_intervals", 10**9, "integer from 4 to 5000"),
        ("ipopt", "max_backoffs", 1000, "integer from 0 to 20"),
    ],
)
def test_every_size_among_a_jobs_options_has_a_bound(method, option, value, bound):
    # each size sets the work (an FTM of 1e12 evaluations runs for days): refused before
    # any solve, naming the option, the value and the bound
    from spctom_casadi.problem.dynamics import PathDynamics

    dyn = PathDynamics(load_robot("elbow"), load_path("parabolic"))
    with pytest.raises(ValueError, match=rf"{option} = .*{bound}"):
        solvers.solve(method, dyn, load_limits("elbow", "medium"), **{option: value})


def test_jobs_sharing_a_model_report_their_own_path(tmp_path):
    """Two jobs on the same waypoints share one built model (work.model); the path name in
    each row is the waypoints' own (by content), never the other job's name; other
    waypoints get another name."""
    rows = "[[0.1, 0.9, -1.2], [-0.5, 0.9, -1.2], [0.1, 0.6, -1.1]]"
    other = "[[0.1, 0.9, -1.2], [-0.4, 0.9, -1.2], [0.1, 0.6, -1.1]]"
    jobs = tmp_path / "jobs.toml"
    jobs.write_text(
        "".join(
            f'[[job]]\nname = "{n}"\nwaypoints = {w}\nmethod = "pctom"\nlimits = "{lim}"\n'
            for n, w, lim in (("a", rows, "low"), ("b", rows, "high"), ("c", other, "low"))
        )
    )
    got = rows_by_job(batch.run(jobs, tmp_path / "out", workers=1, progress=False))
    assert {r["status"] for r in got.values()} == {"success"}
    assert got["a"]["path"] == got["b"]["path"] != got["c"]["path"]
    assert all(r["path"].startswith("waypoints 3x3 #") for r in got.values())


def test_run_refuses_a_list_that_is_not_of_jobs(tmp_path):
    # a list of names (or file names) once failed with AttributeError deep inside
    with pytest.raises(TypeError, match=r"a list of Job objects.*'parabolic' \(str\)"):
        batch.run(["parabolic", "circular"], tmp_path / "out", progress=False)


SILENT_SERVER = r"""
import socket, sys, threading
from spctom_casadi import cli
from spctom_casadi.batch import engine

engine.CONNECT_SECONDS = 2  # the test's patience, not the default's
srv = socket.socket()
srv.bind(("127.0.0.1", 0))  # loopback only
srv.listen(5)
held = []
threading.Thread(target=lambda: [held.append(srv.accept()) for _ in range(9)], daemon=True).start()
address = sys.argv[1].replace("PORT", str(srv.getsockname()[1]))
sys.exit(cli.main(["batch", sys.argv[2], "--out", sys.argv[3], "--scheduler", address]))
"""


@pytest.mark.parametrize(
    "address, said",
    [
        ("tcp://127.0.0.1:PORT", "no Dask scheduler answered within 2 s"),
        ("nonsense:::", "cannot connect"),
    ],
)
def test_a_scheduler_address_that_is_no_scheduler_is_refused_in_one_line(tmp_path, address, said):
    # an address that answers but is no Dask scheduler hung the batch; a garbage one gave a
    # traceback: exit 2 and one line, in a child process (a hang must not hang the suite)
    jobs = tmp_path / "jobs.toml"
    jobs.write_text('[[job]]\nname = "a"\npath = "parabolic"\nlimits = "medium"\n')
    argv = [sys.executable, "-c", SILENT_SERVER, address, str(jobs), str(tmp_path / "out")]
    run = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr
    assert said in run.stderr and "Traceback" not in run.stderr, run.stderr


@pytest.mark.parametrize(
    "name, text, said",
    [
        ("extra.csv", "name,path\na,parabolic,medium\n", r"line 2: 3 cells for the header's 2"),
        ("twice.csv", "name,path,path\na,parabolic,circular\n", r"line 1: column 'path' repeats"),
        (
            "flag.toml",
            '[[job]]\nname = "a"\npath = "parabolic"\nplan_friction = "no"\n',
            r"line 1: plan_friction must be true or false, got 'no'",
        ),
        (
            "scale.toml",
            '[[job]]\nname = "a"\npath = "parabolic"\njerk_scale = "2"\n',
            r"line 1: jerk_scale must be a finite number, got '2'",
        ),
        (
            "opts.toml",
            '[[job]]\nname = "a"\npath = "parabolic"\noptions = "intervals=50"\n',
            r"line 1: options must be a table",
        ),
    ],
)
def test_a_job_file_value_of_the_wrong_shape_or_type_is_refused(tmp_path, name, text, said):
    # such values were accepted, and some changed the problem silently (a string flag is
    # true; a cell past the header dropped): refused naming the file, the line and the key
    from spctom_casadi.batch.jobs import read_jobs
    from spctom_casadi.errors import ModelFileError

    (tmp_path / name).write_text(text)
    with pytest.raises(ModelFileError, match=rf"{re.escape(name)}, {said}"):
        read_jobs(tmp_path / name)
