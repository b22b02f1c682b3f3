"""``spctom study NAME|all``: run studies (in parallel processes) and write ``report.md``."""

from __future__ import annotations

import importlib
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

STUDIES = (
    "limit_curves",
    "thesis_tables",
    "mesh_convergence",
    "jerk_convergence",
    "ftm_grid_sensitivity",
    "tracking",
)
# Two lanes, one process each, for the 2 cores: the FTM study first and the thesis tables
# after it (they share its FTM solves through the disk cache); the rest in the other lane.
LANES = (
    ("ftm_grid_sensitivity", "thesis_tables"),
    ("jerk_convergence", "mesh_convergence", "tracking", "limit_curves"),
)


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


def _run_lane(names: tuple[str, ...], out: str) -> list[tuple[str, str, float]]:
    return [_run_one(n, out) for n in names]


def run_studies(name: str, out: Path, progress=print, workers: int = 2) -> int:
    """Run one study or all of them; the report embeds every figure and table."""
    names = STUDIES if name == "all" else (name,)
    unknown = [n for n in names if n not in STUDIES]
    if unknown:
        raise ValueError(f"unknown study {unknown[0]!r}; choose one of {STUDIES} or 'all'")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if len(names) == 1 or workers == 1:
        results = [_run_one(n, str(out)) for n in names]
    else:
        with ProcessPoolExecutor(max_workers=len(LANES)) as pool:
            done = dict(
                r
                for lane in pool.map(_run_lane, LANES, [str(out)] * len(LANES))
                for r in ((x[0], x) for x in lane)
            )
        results = [done[n] for n in STUDIES]
    total = time.perf_counter() - t0
    sections = "".join(text for _, text, _ in results)
    timing = "".join(f"| {n} | {s:.0f} |\n" for n, _, s in results)
    report = (
        f"# spctom_casadi studies\n\n{sections}\n## Run time\n\n| study | seconds |\n"
        f"|---|---|\n{timing}| all (wall) | {total:.0f} |\n"
    )
    target = out / ("report.md" if name == "all" else f"{name}.md")
    target.write_text(report)
    progress(f"wrote {target} ({total:.0f} s)")
    return 0
