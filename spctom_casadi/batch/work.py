"""A batch job on a worker: build (or reuse) the model, then solve, or re-certify a plan
that an earlier run left.

Every failure is a :class:`JobResult` with a status and a message, never an exception: bad
input (``bad_input``, what ``spctom solve`` exits 2 for), no plan (the solver's status, exit
3), or an unexpected error (``error``, with the exception's type). Results carry the plan as
NPZ bytes (:meth:`Trajectory.save`), so the client writes every file and a remote worker
needs no shared disk.

Model sharing: a worker keeps the :class:`PathDynamics` of the last few (robot, path)
pairs, so jobs that differ only in limits, method or options build the model once. The cache
is per thread (Dask workers may run several threads; a PathDynamics fills lazy caches as it
is used), and keyed by the text of the model files too, so an edited file is rebuilt.
"""

from __future__ import annotations

import io
import threading
import time
import traceback
import zipfile
from collections import OrderedDict
from dataclasses import dataclass, field

from spctom_casadi.batch.jobs import Job
from spctom_casadi.batch.problem import failure_report, solve_problem
from spctom_casadi.errors import PlanningError
from spctom_casadi.problem.dynamics import PathDynamics
from spctom_casadi.solvers import planned_limits
from spctom_casadi.trajectory import Trajectory

BAD_INPUT, ERROR = "bad_input", "error"
MODELS_KEPT = 4
_local = threading.local()


@dataclass
class JobResult:
    """What a worker returns: the job's record (its JSON report) and its plan (NPZ bytes)."""

    name: str
    status: str
    message: str = ""
    record: dict = field(default_factory=dict)
    plan: bytes | None = None
    resumed: bool = False  # an earlier run's plan, re-certified here

    @property
    def ok(self) -> bool:
        return self.status == "success"


def run_job(job: Job, fingerprint: str, previous: bytes | str | None = None) -> JobResult:
    """Solve ``job`` (or re-certify ``previous``, the plan of an earlier run with the same
    fingerprint: NPZ bytes or file name); never raises."""
    t0 = time.perf_counter()
    try:
        return _run(job, fingerprint, previous)
    except _BadInput as bad:  # ModelFileError, PathError, fields or options: CLI exit 2
        return _failure(job, fingerprint, BAD_INPUT, str(bad.__cause__), t0)
    except Exception as err:  # a bug or an unforeseen input: a result, not a batch crash
        detail = traceback.format_exception_only(type(err), err)[-1].strip()
        return _failure(job, fingerprint, ERROR, detail, t0)


class _BadInput(Exception):
    """Input that ``spctom solve`` rejects with exit status 2 (the cause is the error)."""


def _run(job: Job, fingerprint: str, previous: bytes | str | None) -> JobResult:
    try:  # ModelFileError and PathError are ValueErrors; bad options are TypeErrors
        dyn = model(job)
        limits = job.problem.limits_for(dyn)
        if previous is not None:
            earlier = _recertified(previous, dyn, planned_limits(job.method, limits))
            if earlier is not None:
                return JobResult(job.name, "success", record=earlier.report(), resumed=True)
        outcome = solve_problem(dyn, limits, job.method, job.options)
    except (TypeError, ValueError) as err:
        raise _BadInput from err
    meta = {"job": job.name, "fingerprint": fingerprint, "wall_seconds": outcome.seconds}
    if not outcome.ok:
        record = failure_report(dyn, limits, job.method, outcome) | meta
        return JobResult(job.name, outcome.status, outcome.message, record)
    buffer = io.BytesIO()
    outcome.trajectory.save(buffer)
    record = outcome.trajectory.report() | meta | {"plan": f"{job.name}.npz"}
    return JobResult(job.name, outcome.status, "", record, buffer.getvalue())


def model(job: Job) -> PathDynamics:
    """The job's PathDynamics, shared with earlier jobs of this thread on the same model."""
    cache = getattr(_local, "models", None)
    if cache is None:
        cache = _local.models = OrderedDict()
    problem = job.problem
    key = (problem.model_key(), tuple(sorted(problem.sources().items())))
    if key not in cache:
        cache[key] = problem.dynamics()
        while len(cache) > MODELS_KEPT:
            cache.popitem(last=False)
    cache.move_to_end(key)
    return cache[key]


def _recertified(plan: bytes | str, dyn: PathDynamics, limits) -> Trajectory | None:
    """The earlier plan if it passes the dense check against today's model and limits."""
    try:
        source = io.BytesIO(plan) if isinstance(plan, bytes) else plan
        return Trajectory.load(source, dyn, limits).certified()
    except (PlanningError, ValueError, KeyError, OSError, EOFError, zipfile.BadZipFile):
        return None  # violated, or a damaged file: solve again


def _failure(job: Job, fingerprint: str, status: str, message: str, t0: float) -> JobResult:
    record = {
        "job": job.name,
        "fingerprint": fingerprint,
        "method": job.method,
        "status": status,
        "message": message,
        "wall_seconds": time.perf_counter() - t0,
    }
    return JobResult(job.name, status, message, record)
