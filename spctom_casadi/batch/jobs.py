"""Batch jobs and the job files that list them (TOML or CSV).

TOML: an optional ``[defaults]`` table, then one ``[[job]]`` table per problem::

    [defaults]
    method = "ipopt"

    [[job]]
    name = "parabolic-medium"        # unique; names the plan files
    path = "parabolic"               # built-in name or .toml file, or:
    # waypoints = [[0.0, 0.6, -1.4], [0.4, 0.2, -1.0], [0.8, 0.5, -1.6]]
    robot = "elbow"                  # built-in, .toml or .urdf (with tip = "tool0")
    limits = "medium"                # a set of limits_file (default: the robot's file)
    jerk_scale = 10.0
    options = { intervals = 100 }    # keywords of the solver (spctom_casadi.solvers.solve)

CSV: a header row of the same keys, one job a row; empty cells take the defaults,
``waypoints`` is ``q11 q12 q13; q21 q22 q23`` (rows split by ``;``) and ``options`` is
``intervals=100; guess=pctom``. Relative .toml and .urdf paths are taken from the job file's
folder. Every error names the file and the line.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import re
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path as FsPath
from typing import Any

import spctom_casadi
from spctom_casadi.batch.problem import Problem
from spctom_casadi.errors import ModelFileError
from spctom_casadi.model import files
from spctom_casadi.solvers import METHODS

PROBLEM_KEYS = (
    "path", "robot", "tip", "waypoints", "branch", "plan_friction", "limits", "limits_file",
    "jerk_scale", "tool_speed", "tool_acceleration", "check_position_limits",
)  # fmt: skip
JOB_KEYS = ("name", "method", "options", *PROBLEM_KEYS)
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
JOB_TABLE = re.compile(r"\s*\[\[\s*job\s*\]\]\s*(#.*)?$")


@dataclass(frozen=True)
class Job:
    """One problem of a batch, its solver (``method``) and the solver's keyword options."""

    name: str
    problem: Problem
    method: str = "ipopt"
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not NAME.fullmatch(self.name):
            raise ValueError(f"job name {self.name!r}: use letters, digits, '.', '_' or '-'")
        if self.method not in METHODS:
            raise ValueError(f"job {self.name!r}: unknown method {self.method!r} ({METHODS})")

    @classmethod
    def from_fields(cls, fields: dict[str, Any]) -> Job:
        unknown = sorted(set(fields) - set(JOB_KEYS))
        if unknown:
            raise ValueError(f"unknown key {unknown[0]!r}; keys: {', '.join(JOB_KEYS)}")
        if not fields.get("name"):
            raise ValueError("every job needs a name")
        _check_types(fields)
        kw = {k: fields[k] for k in PROBLEM_KEYS if fields.get(k) not in (None, "")}
        if "waypoints" in kw:
            kw["waypoints"] = tuple(tuple(float(v) for v in row) for row in kw["waypoints"])
            kw.setdefault("path", None)
        problem = Problem(name=str(fields["name"]), **kw)
        options = dict(fields.get("options") or {})
        return cls(str(fields["name"]), problem, fields.get("method") or "ipopt", options)

    def fingerprint(self) -> str:
        """A digest of everything the result depends on: the job's fields, the text of every
        file it reads and the package version (ModelFileError if a file is missing)."""
        payload = {
            "job": asdict(self),
            "sources": {
                k: hashlib.sha256(text.encode()).hexdigest()
                for k, text in self.problem.sources().items()
            },
            "version": spctom_casadi.__version__,
        }
        text = json.dumps(payload, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()


# What each key holds: a file's value of another type (TOML's plan_friction = "no", a string
# and so true) must not change the problem silently
BOOLEAN_KEYS = ("plan_friction", "check_position_limits")
NUMBER_KEYS = ("jerk_scale", "tool_speed", "tool_acceleration")
TEXT_KEYS = ("name", "method", "path", "robot", "tip", "branch", "limits", "limits_file")


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _is_rows(value) -> bool:
    rows = value if isinstance(value, list | tuple) else None
    if not rows or not all(isinstance(r, list | tuple) and r for r in rows):
        return False
    return len({len(r) for r in rows}) == 1 and all(_is_number(v) for r in rows for v in r)


def _check_types(fields: dict[str, Any]) -> None:
    """ValueError naming the key and the type it needs, for a value of another type."""

    def bad(key: str, needs: str) -> ValueError:
        return ValueError(f"{key} must be {needs}, got {fields[key]!r}")

    for key, value in fields.items():
        if value is None:
            continue
        if key in BOOLEAN_KEYS and not isinstance(value, bool):
            raise bad(key, "true or false")
        if key in NUMBER_KEYS and not _is_number(value):
            raise bad(key, "a finite number")
        if key == "waypoints" and not _is_rows(value):
            raise bad(key, "rows of numbers of one length ([[q11, q12], [q21, q22], ...])")
        if key in TEXT_KEYS and not isinstance(value, str):
            raise bad(key, "a string")
        if key == "options" and not isinstance(value, dict):
            raise bad(key, "a table (options = { intervals = 100 })")


def read_jobs(path: str | FsPath) -> list[Job]:
    """The jobs of a TOML or CSV job file (ModelFileError naming the file and line)."""
    path = FsPath(path)
    if not path.is_file():
        raise ModelFileError(f"no such job file: {path}")
    text = files.read_text(path, "job file")
    if path.suffix == ".toml":
        entries = _toml_entries(path, text)
    elif path.suffix == ".csv":
        try:
            entries = _csv_entries(text)
        except ValueError as err:
            raise ModelFileError(f"{path}, {err}") from err
    else:
        raise ModelFileError(f"{path}: a job file is .toml or .csv")
    jobs, lines = [], {}
    for line, fields in entries:
        try:
            job = Job.from_fields(_resolved(fields, path.parent))
        except (ValueError, TypeError) as err:
            raise ModelFileError(f"{path}, {_where(line)}: {err}") from err
        if job.name in lines:
            raise ModelFileError(
                f"{path}, {_where(line)}: job name {job.name!r} repeats {_where(lines[job.name])}"
            )
        lines[job.name] = line
        jobs.append(job)
    if not jobs:
        raise ModelFileError(f"{path}: no jobs")
    return jobs


def _where(line: int | str) -> str:
    return f"line {line}" if isinstance(line, int) else line


def _toml_entries(path: FsPath, text: str) -> list[tuple[int | str, dict]]:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ModelFileError(f"{path}: {err}") from err
    extra = sorted(set(data) - {"defaults", "job"})
    if extra:
        raise ModelFileError(f"{path}: unknown table {extra[0]!r} (use [defaults] and [[job]])")
    jobs, defaults = data.get("job", []), data.get("defaults", {})
    if not isinstance(jobs, list) or not all(isinstance(j, dict) for j in jobs):
        raise ModelFileError(f"{path}: 'job' must be [[job]] tables")
    starts = [i for i, ln in enumerate(text.splitlines(), 1) if JOB_TABLE.match(ln)]
    if len(starts) != len(jobs):  # inline tables: no line to name, count the jobs instead
        starts = [f"job {k + 1}" for k in range(len(jobs))]
    return [(line, defaults | job) for line, job in zip(starts, jobs, strict=True)]


def _csv_entries(text: str) -> list[tuple[int, dict]]:
    rows = csv.DictReader(text.splitlines())
    header = [h.strip() for h in rows.fieldnames or []]
    repeated = next((h for h in header if header.count(h) > 1), None)
    if repeated is not None:  # a dict keeps one of them: the other column would be lost
        raise ValueError(f"line 1: column {repeated!r} repeats in the header")
    out = []
    for row in rows:
        line = rows.line_num
        if None in row:  # cells past the header's columns (a stray comma, a shifted row)
            raise ValueError(
                f"line {line}: {len(header) + len(row[None])} cells for the header's "
                f"{len(header)} columns"
            )
        fields = {k.strip(): (v or "").strip() for k, v in row.items()}
        try:
            fields["waypoints"] = _waypoints_cell(fields.get("waypoints", ""))
            fields["options"] = _options_cell(fields.get("options", ""))
            for key, kind in (
                ("jerk_scale", float),
                ("tool_speed", float),
                ("tool_acceleration", float),
                ("plan_friction", _boolean),
                ("check_position_limits", _boolean),
            ):
                try:
                    fields[key] = kind(fields[key]) if fields.get(key) else None
                except ValueError as err:
                    raise ValueError(f"{key}: {err}") from err
        except ValueError as err:
            fields = {"name": fields.get("name"), "_error": str(err)}
        out.append((line, fields))
    return out


def _waypoints_cell(cell: str):
    if not cell:
        return None
    rows = [row.replace(",", " ").split() for row in cell.split(";")]
    try:
        return [[float(v) for v in row] for row in rows]
    except ValueError:
        raise ValueError(
            f"waypoints must be rows of numbers (q11 q12; q21 q22), got {cell!r}"
        ) from None


def _options_cell(cell: str) -> dict:
    """``key=value; key=value``, each value read as a TOML value (or else as a string)."""
    options = {}
    for item in filter(None, (x.strip() for x in cell.split(";"))):
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ValueError(f"options: {item!r} is not key=value")
        try:
            options[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            options[key.strip()] = value.strip()
    return options


def _boolean(cell: str) -> bool:
    low = cell.lower()
    if low not in ("true", "false", "yes", "no", "1", "0"):
        raise ValueError(f"{cell!r} is not true or false")
    return low in ("true", "yes", "1")


def _resolved(fields: dict, folder: FsPath) -> dict:
    """Relative model files are the job file's neighbours (absolute, for remote workers)."""
    if "_error" in fields:
        raise ValueError(fields["_error"])
    out = dict(fields)
    for key in ("path", "robot", "limits_file"):
        value = out.get(key)
        if isinstance(value, str) and FsPath(value).suffix in (".toml", ".urdf"):
            out[key] = str((folder / value).resolve())
    return out
