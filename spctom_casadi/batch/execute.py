"""``spctom batch`` and :func:`spctom_casadi.batch.run`: every job of a list, solved once.

Resuming: a job whose record carries today's input fingerprint (job fields, model file
texts, package version) is not solved again: a failure stays a failure, a success is
re-certified by the dense check on its stored plan (a worker's task too) and solved again
only if that fails; the row reports the plan's own figures, not a possibly edited record.
So a re-run after Ctrl-C or a crash does only what is left. A job whose input went bad loses
its earlier record and plan.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from spctom_casadi.batch.engine import Engine, Task
from spctom_casadi.batch.jobs import Job, read_jobs
from spctom_casadi.batch.store import Store, summary_row, writes_to
from spctom_casadi.batch.work import BAD_INPUT, ERROR, JobResult, run_job
from spctom_casadi.errors import Status


@dataclass
class Batch:
    """The outcome of :func:`run`: one summary row per job (job order), and the files."""

    rows: list[dict]
    files: list[Path]

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.rows if r["status"] != "success"]

    def counts(self) -> str:
        resumed = sum(r["run"] == "resumed" for r in self.rows)
        return (
            f"{len(self.rows)} jobs: {len(self.rows) - len(self.failed)} planned, "
            f"{len(self.failed)} without a plan ({resumed} results from an earlier run)"
        )


def run(
    jobs: str | Path | list[Job],
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler=None,
    retry_failed: bool = False,
    force: bool = False,
    progress: bool = True,
) -> Batch:
    """Solve every job (a job file or a list of :class:`Job`) into ``out``.

    ``workers``: local processes (default: every core; 1 runs in this process);
    ``scheduler``: a Dask scheduler address or ``distributed.Client`` instead;
    ``retry_failed``: solve again the jobs whose last result was a failure; ``force``: solve
    everything again. On Ctrl-C the summary of what is done is written and
    KeyboardInterrupt re-raised.
    """
    job_file = Path(jobs) if isinstance(jobs, str | Path) else None
    jobs = read_jobs(jobs) if job_file is not None else list(jobs)
    stray = next((j for j in jobs if not isinstance(j, Job)), None)
    if stray is not None:
        raise TypeError(
            f"batch.run takes a job file or a list of Job objects (batch.Job(name, problem)), "
            f"got {stray!r} ({type(stray).__name__}) in the list"
        )
    names = [j.name for j in jobs]
    if len(set(names)) < len(names):  # a name is a job's identity: its files, its resume
        repeated = next(n for n in names if names.count(n) > 1)
        raise ValueError(f"job name {repeated!r} appears more than once")
    _check_inputs_outside(out, jobs, job_file)
    store = Store(out)
    store.remove_temporaries()
    rows: dict[str, dict] = {}
    tasks = []
    for job in _grouped_by_model(jobs):
        task, row = _plan(job, store, retry_failed, force, remote=scheduler is not None)
        if task is None:
            rows[job.name] = row
        else:
            tasks.append(task)
    bar = _bar(len(jobs), len(rows), progress)
    _advance(bar, rows, step=0)
    try:
        with Engine(workers, scheduler) as engine:
            for task, result, error in engine.run(tasks):
                rows[task.key] = _finish(task, result, error, store)
                _advance(bar, rows)
    finally:
        bar.close()
        ordered = [rows.get(j.name) or summary_row(j.name, None, "not run") for j in jobs]
        files = store.write_summary(ordered)
    return Batch(ordered, files)


def _check_inputs_outside(out: str | Path, jobs: list[Job], job_file: Path | None) -> None:
    """ValueError for a job file or model file that the batch's own outputs would overwrite
    (a summary file, or anything in the plans folder)."""
    inputs = [("job file", job_file)] if job_file is not None else []
    for job in jobs:
        p = job.problem
        fields = {"robot": p.robot, "path": p.path, "limits_file": p.limits_file}
        inputs += [(f"job {job.name!r}: {k}", v) for k, v in fields.items()]
    for what, name in inputs:
        if name is not None and Path(name).is_file() and writes_to(out, name):
            raise ValueError(
                f"{what} {name} is where the batch writes its outputs ({out}/summary.* "
                "and plans/): keep inputs outside --out"
            )


def _plan(job: Job, store: Store, retry_failed: bool, force: bool, remote: bool):
    """(task to run, None), or (None, summary row) for a job that needs no work. A plan to
    re-certify goes to a local worker as its file name (a remote one gets the bytes)."""
    try:
        fingerprint = job.fingerprint()
    except (ValueError, OSError) as err:  # a model file is missing: reported, retried next run
        store.forget(job.name)
        return None, summary_row(job.name, {"status": BAD_INPUT, "message": str(err)}, "solved")
    record = None if force else store.record(job.name)
    previous = None
    if record is not None and record.get("fingerprint") == fingerprint:
        if record.get("status") != "success" and not retry_failed:
            return None, summary_row(job.name, record, "resumed")
        if record.get("status") == "success":
            previous = store.plan(job.name) if remote else store.plan_file(job.name)
    return Task(job.name, run_job, (job, fingerprint, previous)), None


def _finish(task: Task, result: JobResult | None, error, store: Store) -> dict:
    if error is not None:  # the worker died or the cluster lost it: not recorded, retried
        record = {"status": ERROR, "message": f"worker: {type(error).__name__}: {error}"}
        return summary_row(task.key, record, "solved")
    if result.resumed:
        return summary_row(task.key, store.resumed(task.key, result.record), "resumed")
    if result.status == Status.INTERRUPTED:  # Ipopt took this process's Ctrl-C: stop here
        raise KeyboardInterrupt
    store.write(result)
    return summary_row(task.key, result.record, "solved")


def _grouped_by_model(jobs: list[Job]) -> list[Job]:
    """Jobs of one model next to each other (in order of first appearance), so that a
    worker's model cache serves them in turn."""
    first: dict[tuple, int] = {}
    for j in jobs:
        first.setdefault(j.problem.model_key(), len(first))
    return sorted(jobs, key=lambda j: first[j.problem.model_key()])


def _bar(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(
        total=total, initial=initial, unit="job", desc="batch", disable=not enabled,
        file=sys.stderr, dynamic_ncols=True,
    )  # fmt: skip


def _advance(bar, rows: dict[str, dict], step: int = 1) -> None:
    failed = sum(r["status"] != "success" for r in rows.values())
    bar.set_postfix_str(f"done {len(rows) - failed}, failed {failed}", refresh=False)
    bar.update(step)
