"""What every study shares: the output folder, cached problems and solutions, tables."""

from __future__ import annotations

import csv
import hashlib
import json
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field, is_dataclass
from functools import cache
from pathlib import Path

from spctom_casadi import (
    Limits,
    PathDynamics,
    __version__,
    load_limits,
    load_path,
    load_robot,
    solvers,
)
from spctom_casadi.atomic import atomic_write
from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.model.files import model_file

# Thesis figures (docs/method.md#thesis-numbers), keyed by (path, knots, limit set).
from spctom_casadi.trajectory import Trajectory

THESIS_PCTOM = {"parabolic": 1.72, "circular": 1.07, "line": 0.59}
THESIS_SPCTOM = {
    ("parabolic", 5, "medium"): 2.74,
    ("parabolic", 5, "high"): 1.91,
    ("parabolic", 5, "low"): 3.92,
    ("circular", 1, "medium"): 2.13,
    ("circular", 1, "high"): 1.57,
    ("circular", 1, "low"): 2.90,
    ("circular", 3, "medium"): 1.97,
    ("circular", 3, "high"): 1.29,
    ("circular", 3, "low"): 2.72,
    ("line", 3, "medium"): 0.735,
    ("line", 3, "high"): 0.70,
    ("line", 3, "low"): 1.5,
}
ROBOT_OF = {"parabolic": "elbow", "circular": "elbow", "line": "scorbot"}


@dataclass
class StudyContext:
    """Output folder (figures, tables, cache) and a progress printer."""

    out: Path
    quick: bool = False
    log: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.out = Path(self.out)
        for sub in ("figures", "tables", "cache"):
            (self.out / sub).mkdir(parents=True, exist_ok=True)

    def progress(self, message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    def figure(self, fig, name: str) -> str:
        """Save a figure; return the Markdown that embeds it (path relative to report.md)."""
        from spctom_casadi.analysis import plots

        plots.save(fig, self.out / "figures" / f"{name}.png")
        import matplotlib.pyplot as plt

        plt.close(fig)
        return f"![{name}](figures/{name}.png)"

    def table(self, name: str, headers: list[str], rows: list[list]) -> str:
        """Write CSV and Markdown tables; return the Markdown."""
        with atomic_write(self.out / "tables" / f"{name}.csv", newline="") as fh:
            csv.writer(fh).writerows([headers, *rows])
        md = "| " + " | ".join(headers) + " |\n|" + "---|" * len(headers) + "\n"
        md += "".join("| " + " | ".join(_fmt(v) for v in r) + " |\n" for r in rows)
        with atomic_write(self.out / "tables" / f"{name}.md") as fh:
            fh.write(md)
        return md

    def solve(
        self, method: str, path: str, limits: str | None, scale: float = 1.0, **kwargs
    ) -> Trajectory | PlanningError:
        """A solve, cached on disk by its arguments, the model files' contents and the package
        version (studies share solutions); a cached plan is re-certified before it is used.
        A solver's failure is cached too (its status and message), so that a study reading
        the result of a :class:`Part` that failed does not solve it a second time."""
        dyn, lim = problem(path), problem_limits(path, limits, scale)
        cache = self.out / "cache" / (solve_key(method, path, limits, scale, kwargs) + ".npz")
        failed = cache.with_suffix(".error.json")
        cached = self._cached(cache, dyn, lim)
        cached = _cached_error(failed) if cached is None else cached
        if cached is not None:
            return cached
        self.progress(f"  solving {method} {path} {limits} x{scale:g} {kwargs or ''}")
        try:
            traj = solvers.solve(method, dyn, lim, **kwargs)
        except PlanningError as err:
            with atomic_write(failed) as fh:
                json.dump({"status": err.status.value, "message": err.message}, fh)
            return err
        traj.save(cache)
        return traj

    def _cached(self, cache: Path, dyn: PathDynamics, lim: Limits) -> Trajectory | None:
        """The cached plan, re-certified; None (with a warning) when it is absent, unreadable
        (a truncated file) or fails the certificate (a tampered or stale file)."""
        if not cache.exists():
            return None
        try:
            traj = Trajectory.load(cache, dyn, lim)
            if is_dataclass(traj.info):
                return traj.certified()
            reason = "written before the typed diagnostics"
        except (OSError, EOFError, KeyError, ValueError, zipfile.BadZipFile) as err:
            reason = f"unreadable ({type(err).__name__}: {err})"
        except PlanningError as err:
            reason = f"not certified ({err})"
        self.progress(f"  warning: cache {cache} {reason}; solving again")
        cache.unlink(missing_ok=True)
        return None


def _cached_error(file: Path) -> PlanningError | None:
    """The cached failure of a solve, or None when there is none (or it is unreadable)."""
    try:
        record = json.loads(file.read_text())
        return PlanningError(Status(record["status"]), record["message"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def solve_key(method: str, path: str, limits: str | None, scale: float, kwargs: dict) -> str:
    """The cache key of a solve: its arguments, the model files' contents, the version."""
    key = json.dumps(
        [method, path, limits, scale, sorted(kwargs.items()), model_digest(path), __version__],
        default=str,
    )
    return hashlib.sha1(key.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Part:
    """A piece of a study that runs as its own task on the batch engine, before the study:
    ``fn(ctx, *args)`` (a module-level function, so that a worker can be sent it), after the
    parts named in ``after``. Its results reach the study through the disk cache of
    :meth:`StudyContext.solve`, so a study computes the same with or without its parts
    (``spctom study`` runs them on both cores; ``python -m`` runs the study alone)."""

    key: str
    fn: Callable
    args: tuple = ()
    after: tuple[str, ...] = ()
    label: str = ""  # what the progress lines call it


def _solve_part(ctx: StudyContext, method, path, limits, scale, kwargs) -> None:
    ctx.solve(method, path, limits, scale, **kwargs)


def solve_part(
    method: str, path: str, limits: str | None, scale: float = 1.0, after=(), **kwargs
) -> Part:
    """The :class:`Part` of one ``ctx.solve(method, path, limits, scale, **kwargs)``, keyed by
    its cache key (two studies listing the same solve share one task)."""
    key = solve_key(method, path, limits, scale, kwargs)
    label = f"{method} {path} {limits} x{scale:g} {kwargs or ''}".rstrip()
    return Part(key, _solve_part, (method, path, limits, scale, kwargs), tuple(after), label)


@cache
def problem(path: str) -> PathDynamics:
    return PathDynamics(load_robot(ROBOT_OF[path]), load_path(path))


def model_digest(path: str) -> str:
    """SHA-1 of the robot, path and limits files of a thesis case: a changed file is a new
    problem, whatever its name."""
    robot = ROBOT_OF[path]
    files = [model_file("robots", robot), model_file("paths", path), model_file("limits", robot)]
    return hashlib.sha1(b"".join(f.read_bytes() for f in files)).hexdigest()


def problem_limits(path: str, name: str | None, scale: float = 1.0) -> Limits:
    lim = load_limits(ROBOT_OF[path], name)
    return lim.scale_jerk(scale) if scale != 1.0 else lim


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1e4 else f"{v:.3e}"
    return "" if v is None else str(v)


def main_for(module) -> None:
    """``python -m spctom_casadi.studies.NAME [OUT]``: run one study alone."""
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "results")
    ctx = StudyContext(out)
    text = f"## {module.TITLE}\n\n" + module.run(ctx)
    name = module.__spec__.name if module.__spec__ else module.__name__  # "__main__" under -m
    with atomic_write(out / f"{name.rsplit('.', 1)[-1]}.md") as fh:
        fh.write(text)
    print(f"wrote {out}")
