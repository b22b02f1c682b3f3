"""``spctom study NAME|all``: run studies on the batch engine and write ``report.md``."""

from __future__ import annotations

import importlib
import time
from pathlib import Path

from spctom_casadi.batch.engine import Engine, Task

STUDIES = (
    "limit_curves",
    "thesis_tables",
    "mesh_convergence",
    "jerk_convergence",
    "ftm_grid_sensitivity",
    "tracking",
)
# The thesis tables read the FTM study's multi-starts from the disk cache of
# studies/common.py: they start once it is done rather than solve them a second time.
AFTER = {"thesis_tables": ("ftm_grid_sensitivity",)}
# Longest first, so that the shorter studies fill the other workers meanwhile.
LONGEST_FIRST = ("ftm_grid_sensitivity", "jerk_convergence", "mesh_convergence")


def _run_one(name: str, out: str) -> tuple[str, str, float]:
    from spctom_casadi.studies.common import StudyContext

    module = importlib.import_module(f"spctom_casadi.studies.{name}")
    t0 = time.perf_counter()
    ctx = StudyContext(Path(out))
    ctx.progress(f"study {name}: started")
    body = module.run(ctx)
    seconds = time.perf_counter() - t0
    ctx.progress(f"study {name}: done in {seconds:.0f} s")
    return name, f"## {module.TITLE}\n\n{body}\n", seconds


def _parts(name: str) -> list:
    """The study's parts (:class:`~spctom_casadi.studies.common.Part`: its solves, each a task
    of its own, so that one long study spreads over every worker); [] if it lists none."""
    module = importlib.import_module(f"spctom_casadi.studies.{name}")
    return list(module.parts()) if hasattr(module, "parts") else []


def _run_part(fn, args: tuple, out: str) -> float:
    from spctom_casadi.studies.common import StudyContext

    t0 = time.perf_counter()
    fn(StudyContext(Path(out)), *args)
    return time.perf_counter() - t0


def _tasks(names, out: str) -> tuple[list[Task], dict[str, str], dict[str, str]]:
    """Every study's parts (one task per distinct solve), then the studies, each after its
    parts; a label per task key for the progress lines, and the study each part is charged
    to (the first that lists it)."""
    order = [n for n in LONGEST_FIRST if n in names] + [n for n in names if n not in LONGEST_FIRST]
    parts: dict[str, Task] = {}
    studies, labels, owners = [], {n: f"study {n}" for n in names}, {}
    for name in order:
        own = _parts(name)
        for p in own:
            parts.setdefault(p.key, Task(p.key, _run_part, (p.fn, p.args, out), p.after))
            labels.setdefault(p.key, f"{name}: {p.label or p.key}")
            owners.setdefault(p.key, name)
        after = AFTER.get(name, ()) + tuple(p.key for p in own)
        studies.append(Task(name, _run_one, (name, out), after))
    return [*parts.values(), *studies], labels, owners


def _run_on_engine(names, out: str, workers: int | None, scheduler, progress, part_seconds):
    """(name, result) of every study as it finishes, a progress line per finished part (its
    seconds added to ``part_seconds`` of its study); a task's error is raised."""
    tasks, labels, owners = _tasks(names, out)
    with Engine(min(workers or 2, len(tasks)), scheduler) as engine:
        for done, (task, result, error) in enumerate(engine.run(tasks), start=1):
            if error is not None:
                raise RuntimeError(f"{labels[task.key]} failed: {error}") from error
            if task.key in names:
                yield task.key, result
            else:
                part_seconds[owners[task.key]] += result
                progress(f"[{done}/{len(tasks)}] {labels[task.key]}: {result:.0f} s")


def run_studies(
    name: str, out: Path, progress=print, workers: int | None = 2, scheduler=None
) -> int:
    """Run one study or all of them on the batch engine (``workers`` local processes, or
    the Dask ``scheduler``); the report embeds every figure and table."""
    names = STUDIES if name == "all" else (name,)
    unknown = [n for n in names if n not in STUDIES]
    if unknown:
        raise ValueError(f"unknown study {unknown[0]!r}; choose one of {STUDIES} or 'all'")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    parts = dict.fromkeys(names, 0.0)
    results = dict(_run_on_engine(names, str(out), workers, scheduler, progress, parts))
    results = [results[n] for n in names]
    total = time.perf_counter() - t0
    sections = "".join(text for _, text, _ in results)
    timing = "".join(f"| {n} | {parts[n]:.0f} | {s:.0f} |\n" for n, _, s in results)
    report = (
        f"# spctom_casadi studies\n\n{sections}\n## Run time\n\n"
        "| study | its solves [s] (summed over the workers) | the study itself [s] |\n"
        f"|---|---|---|\n{timing}| all (wall) | | {total:.0f} |\n"
    )
    target = out / ("report.md" if name == "all" else f"{name}.md")
    target.write_text(report)
    progress(f"wrote {target} ({total:.0f} s)")
    return 0
