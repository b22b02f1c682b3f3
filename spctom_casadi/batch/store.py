"""A batch's output folder: one record and one plan per job, and the summary table.

    OUT/plans/JOB.json   the job's record: the ``spctom solve --json`` report (or the failure
                         report), with the job's input fingerprint and wall time
    OUT/plans/JOB.npz    the certified plan (:meth:`Trajectory.save`), for successes only
    OUT/summary.csv      one row per job (and summary.parquet when pyarrow is importable)

Every file is written whole or not at all: to a temporary file in the same folder, then
``os.replace`` (atomic on POSIX and Windows). The record is written last, so a job counts as
done only once its plan is on disk; a crash leaves at most a stray temporary file, which the
next run removes.
"""

from __future__ import annotations

import csv
import io
import json
import os
import uuid
from pathlib import Path

from spctom_casadi.batch.work import JobResult

TEMPORARY = ".*.tmp-*"
COLUMNS = (
    "job", "robot", "path", "limits", "method", "status", "motion_time", "max_torque_ratio",
    "max_jerk_ratio", "worst_ratio", "wall_seconds", "run", "message", "plan",
)  # fmt: skip


def write_atomic(path: Path, data: bytes) -> None:
    """``path`` holds either its old content or all of ``data``, never a part."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def writes_to(out: str | Path, path: str | Path) -> bool:
    """Whether a batch into ``out`` writes (or removes) ``path``: its summaries and plans."""
    target, out = Path(path).resolve(), Path(out).resolve()
    return target.parent == out / "plans" or target in (
        out / "summary.csv",
        out / "summary.parquet",
    )


class Store:
    """The output folder of a batch (created if missing)."""

    def __init__(self, out: str | Path) -> None:
        self.out = Path(out)
        self.plans = self.out / "plans"
        self.plans.mkdir(parents=True, exist_ok=True)

    def remove_temporaries(self) -> int:
        """Delete what an interrupted write left; the number deleted."""
        stray = [*self.plans.glob(TEMPORARY), *self.out.glob(TEMPORARY)]
        for p in stray:
            p.unlink(missing_ok=True)
        return len(stray)

    def record(self, name: str) -> dict | None:
        try:
            return json.loads((self.plans / f"{name}.json").read_text())
        except (OSError, ValueError):
            return None

    def plan_file(self, name: str) -> str | None:
        npz = self.plans / f"{name}.npz"
        return str(npz) if npz.is_file() else None

    def plan(self, name: str) -> bytes | None:
        try:
            return (self.plans / f"{name}.npz").read_bytes()
        except OSError:
            return None

    def forget(self, name: str) -> None:
        """Remove the job's record, then its plan: an earlier result that today's input no
        longer gives is not left beside the new row."""
        (self.plans / f"{name}.json").unlink(missing_ok=True)
        (self.plans / f"{name}.npz").unlink(missing_ok=True)

    def resumed(self, name: str, report: dict) -> dict:
        """The record of a job resumed from its plan: the stored one if it agrees with the
        plan's own report (the re-certification's), else rebuilt from that report, so that
        an edited or stale record is not what the summary shows."""
        stored = self.record(name) or {}
        if _agrees(stored, report):
            return stored
        record = json.loads(json.dumps(stored | report, default=str))
        write_atomic(self.plans / f"{name}.json", json.dumps(record, indent=2).encode())
        return record

    def write(self, result: JobResult) -> None:
        """The plan (if any), then the record that makes the job count as done."""
        npz = self.plans / f"{result.name}.npz"
        if result.plan is not None:
            write_atomic(npz, result.plan)
        else:
            npz.unlink(missing_ok=True)  # no stale plan beside a failure record
        text = json.dumps(result.record, indent=2, default=str)
        write_atomic(self.plans / f"{result.name}.json", text.encode())

    def write_summary(self, rows: list[dict]) -> list[Path]:
        """summary.csv (and summary.parquet if pyarrow is importable); the files written."""
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        written = [self.out / "summary.csv"]
        write_atomic(written[0], buffer.getvalue().encode())
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            return written
        sink = pa.BufferOutputStream()
        pq.write_table(pa.Table.from_pylist(rows), sink)
        written.append(self.out / "summary.parquet")
        write_atomic(written[1], sink.getvalue().to_pybytes())
        return written


def summary_row(name: str, record: dict | None, run: str) -> dict:
    """One summary row from a job's record (``run``: solved, resumed, not run)."""
    r = record or {}
    ratios = r.get("ratios") or {}
    return {
        "job": name,
        **{k: r.get(k) for k in ("robot", "path", "limits", "method", "motion_time")},
        "status": r.get("status", "not run"),
        "max_torque_ratio": r.get("max_torque_ratio"),
        "max_jerk_ratio": r.get("max_jerk_ratio"),
        "worst_ratio": max(ratios.values()) if ratios else None,
        "wall_seconds": r.get("wall_seconds"),
        "run": run,
        "message": r.get("message", ""),
        "plan": r.get("plan"),
    }


RATIO_AGREEMENT = 1e-6  # a plan's ratios re-evaluated by another route (compiled or not,
# the path's code built or not) differ by round-off, ~1e-8; an edit is far larger


def _agrees(stored: dict, report: dict) -> bool:
    """The stored record says what the plan's report says: the same motion time, status,
    method and grid exactly, the same worst ratios to round-off."""
    exact = ("motion_time", "status", "method", "intervals", "robot", "path", "limits")
    if any(stored.get(k) != report.get(k) for k in exact):
        return False

    def worst(record: dict) -> dict:
        kinds = {k: record.get(k) for k in ("max_torque_ratio", "max_jerk_ratio")}
        return (record.get("ratios") or {}) | {k: v for k, v in kinds.items() if v is not None}

    ratios, given = worst(report), worst(stored)
    if set(ratios) != set(given) or any(not isinstance(v, float) for v in given.values()):
        return False
    return all(abs(given[k] - v) <= RATIO_AGREEMENT for k, v in ratios.items())
