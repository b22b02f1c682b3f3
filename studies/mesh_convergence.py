"""Study: mesh convergence of the Ipopt transcription, T(N) for N = 50 ... 1600 (issue 4)."""

from __future__ import annotations

import sys

from spctom_casadi.studies.common import Part, StudyContext, main_for, solve_part

from spctom_casadi.analysis import plots
from spctom_casadi.errors import PlanningError

TITLE = "Ipopt transcription: mesh convergence T(N)"
GRIDS = (50, 100, 200, 400, 800, 1600)
QUICK_GRIDS = (25, 50)
CASES = (("parabolic", "medium"), ("circular", "medium"), ("line", "medium"))


def parts() -> list[Part]:
    """Every solve of the full run as a part (studies/runner.py spreads them over the workers)."""
    return [solve_part("ipopt", path, lim, intervals=N) for path, lim in CASES for N in GRIDS]


def _rows(ctx: StudyContext, path: str, limits: str, grids) -> list[list]:
    rows, last = [], None
    for N in grids:
        r = ctx.solve("ipopt", path, limits, intervals=N)
        if isinstance(r, PlanningError):
            rows.append([path, limits, N, str(r.status), None, None, None, None, None])
            continue
        info, T = r.info, r.motion_time
        change = None if last is None else (T - last) / T
        rows.append(
            [
                path,
                limits,
                N,
                T,
                change,
                info.ipopt_iterations,
                info.build_seconds,
                info.solve_seconds,
                (r.check_result or r.check()).worst,
            ]
        )
        last = T
    return rows


def _orders(rows: list[list]) -> str:
    out = []
    for path in dict.fromkeys(r[0] for r in rows):
        ch = [abs(r[4]) for r in rows if r[0] == path and isinstance(r[4], float)]
        ratios = [f"{a / b:.2f}" for a, b in zip(ch, ch[1:], strict=False) if b > 0]
        out.append(f"{path}: {', '.join(ratios) or 'n/a'}")
    return "; ".join(out)


def run(ctx: StudyContext) -> str:
    grids = QUICK_GRIDS if ctx.quick else GRIDS
    cases = CASES[-1:] if ctx.quick else CASES
    rows = [row for path, lim in cases for row in _rows(ctx, path, lim, grids)]
    table = ctx.table(
        "mesh_convergence",
        [
            "path",
            "limits",
            "N",
            "T [s]",
            "relative change",
            "Ipopt iterations",
            "build [s]",
            "solve [s]",
            "worst ratio",
        ],
        rows,
    )
    series = {}
    for p, lim in cases:
        ts = [r[3] if isinstance(r[3], float) else float("nan") for r in rows if r[0] == p]
        series[f"{p} {lim}"] = [t / ts[-1] for t in ts]
    fig = plots.convergence(
        list(grids),
        series,
        1.0,
        "intervals N",
        f"T(N) / T({grids[-1]})",
        reference_label=f"N = {grids[-1]}",
        title="Ipopt SPCTOM: motion time against the grid",
    )
    text = (
        "The motion time falls as the grid N is refined (the default pseudo-jerk, linear in "
        "each interval and continuous, on a finer grid is a larger set of motions). Ratio of "
        "successive changes per path (2 means first order in the step, 4 second order; the "
        "default is second order, docs/method.md#direct-transcription): "
        f"{_orders(rows)}. Solve times include the dense "
        "check. The NLP is built from mapped CasADi Functions (no Python loop over the "
        "intervals), so its build time grows far slower than its solve time."
    )
    return f"{table}\n{text}\n\n{ctx.figure(fig, 'mesh_convergence')}\n"


if __name__ == "__main__":
    main_for(sys.modules[__name__])
