"""Study: the thesis's method (spline + FTM) against its grid, and the thesis's Tables 4.4-4.7
and 4.11.

1. One fixed spline (elbow, parabolic path, medium limits, the knots of Table 4.3, x fixed at
   about the optimum) on uniform s grids of 100 .. 10000 intervals, both end models: its
   motion time (A-8..A-10) and worst torque and torque-rate ratios at the nodes (A-11..A-14).
   The 'linear' time diverges like ln(N) (1 / k_0 + 1 / |k_f|) (docs/method.md#motion-time); the
   'jerk' time converges to integral ds / sd, computed here by Gauss-Legendre quadrature after
   the substitution s = u^3 / (u^3 + (1 - u)^3), which makes the integrand finite at both ends.
2. The optimum as the grid is refined: the FTM re-run on each grid of 100 .. 3000 intervals
   from the optimum of the thesis's grid (250 intervals; knots and normalizers kept), both
   end models. (Not 10000: one evaluation there costs 40x one on the thesis's grid, and that
   one run took longer than the rest of the study on two cores; the fixed spline of 1.
   covers 10000.)
3. The thesis's cases on the thesis's grids (250 intervals for the elbow, 100 for the SCORBOT):
   the full multi-start (four starts, three restarts) per limit set and end model, per-start
   times as in Tables 4.4-4.6, best times next to the thesis's (Tables 4.7, 4.11) and Ipopt's.

    python -m spctom_casadi.studies.ftm_grid_sensitivity [OUT] [--quick]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from spctom_casadi.studies.common import (
    ROBOT_OF,
    THESIS_SPCTOM,
    Part,
    StudyContext,
    problem,
    problem_limits,
    solve_part,
)

from spctom_casadi.errors import PlanningError
from spctom_casadi.solvers.ftm.method import normalizers, reference_pctom
from spctom_casadi.solvers.ftm.phase_spline import PhaseSpline, SplineProblem
from spctom_casadi.trajectory import Trajectory

TITLE = "The thesis's method (spline + FTM): grid sensitivity and Tables 4.4-4.7, 4.11"
GRIDS, QUICK_GRIDS = (100, 300, 1000, 3000, 10000), (100, 300)  # the fixed spline's
REFINED_GRIDS = (100, 300, 1000, 3000)  # the refined optimum's (module docstring, 2.)
END_MODELS = ("linear", "jerk")
TABLE_4_3 = (0.036, 0.216, 0.492, 0.752, 0.956)  # parabolic PCTOM switching points
X_FIXED = np.array([0.4, 0.55, 0.7, 0.55, 0.75, 0.5, 0.35])  # near the 250-grid optimum
THESIS_GRID = {"elbow": 250, "scorbot": 100}  # docs/method.md#end-slopes
CASES = (  # (path, number of knots, knots): Tables 4.4, 4.5, 4.6, 4.11
    ("parabolic", 5, TABLE_4_3),
    ("circular", 1, (0.496,)),
    ("circular", 3, (0.248, 0.496, 0.748)),
    ("line", 3, (0.25, 0.49, 0.75)),
)
SETS = ("medium", "high", "low")


def fixed_problem(end_model: str, grid: int) -> SplineProblem:
    """The parabolic medium problem with the thesis's knots and normalizers (250 grid)."""
    dyn, lim = problem("parabolic"), problem_limits("parabolic", "medium")
    scale = normalizers(reference_pctom(dyn, lim, 250), np.array(TABLE_4_3), 1 / 250)
    return SplineProblem(
        dyn, lim, PhaseSpline(TABLE_4_3, end_model), scale, grid, cancel_mode=end_model == "jerk"
    )


def integral_time(pr: SplineProblem, x: np.ndarray, n: int = 4000) -> float:
    """integral_0^1 ds / sd of the curve (finite for the 'jerk' model) by Gauss-Legendre on
    s = u^3 / (u^3 + (1 - u)^3), sd ~ s^(2/3) making the integrand finite at u = 0, 1."""
    g, w = np.polynomial.legendre.leggauss(64)
    edges = np.linspace(0.0, 1.0, n // 64 + 1)
    u = ((edges[:-1, None] + edges[1:, None]) + np.outer(np.diff(edges), g)).ravel() / 2
    wu = np.outer(np.diff(edges) / 2, w).ravel()
    den = u**3 + (1 - u) ** 3
    s, dsdu = np.clip(u**3 / den, 0.0, 1 - 1e-15), 3 * u**2 * (1 - u) ** 2 / den**2  # sd(1) = 0
    return float(np.sum(wu * dsdu / pr.spline(pr.scale * x, s)))


def fixed_rows(grids) -> list[list]:
    rows = []
    for model in END_MODELS:
        for n in grids:
            pr = fixed_problem(model, n)
            m = pr.motion(X_FIXED)
            rt, rj = pr.ratios(m)
            rows.append(
                [
                    model,
                    n,
                    m.time,
                    float(rt.max()),
                    float(rj.max()),
                    float(m.sdd[0]),
                    float(m.end_jump),
                ]
            )
    return rows


REFINED_KW = {"knots": list(TABLE_4_3), "reference_intervals": 250, "restarts": 0}


def refined(ctx: StudyContext, model: str, n: int) -> Trajectory | PlanningError | None:
    """The FTM on ``n`` intervals from the 250-grid optimum of the table run (parabolic,
    medium, ``model``; its knots and normalizers kept); None if that run has no optimum."""
    best = ctx.solve("ftm", "parabolic", "medium", **_table_kw(*_TABLE_PARABOLIC[model]))
    if not isinstance(best, Trajectory):
        return None
    x0 = [float(v) for v in best.info.x]
    kw = REFINED_KW | {"intervals": n, "starts": [x0], "end_model": model}
    return ctx.solve("ftm", "parabolic", "medium", **kw)


def _refined_part(ctx: StudyContext, model: str, n: int) -> None:
    refined(ctx, model, n)


def refined_rows(ctx: StudyContext, grids, models) -> list[list]:
    """The FTM from the 250-grid optimum on each grid (knots and normalizers of the 250 grid),
    for the end ``models`` whose table runs include that optimum."""
    rows = []
    for model in models:
        for n in grids:
            tr = refined(ctx, model, n)
            if tr is None:
                continue
            if isinstance(tr, PlanningError):
                rows.append([model, n, f"{tr.status.value}", None, None, None, None])
                continue
            info = tr.info
            rows.append(
                [
                    model,
                    n,
                    tr.motion_time,
                    info.x[0],
                    info.x[-1],
                    info.evaluations,
                    info.solve_seconds,
                ]
            )
    return rows


def _ipopt(ctx: StudyContext, path: str, name: str) -> float | None:
    r = ctx.solve("ipopt", path, name)
    return r.motion_time if isinstance(r, Trajectory) else None


def variants(quick: bool) -> list[tuple]:
    """(path, knots count, knots, end model label, solve_ftm keywords) of every table run."""
    if quick:
        return [
            ("line", 3, CASES[-1][2], "jerk", {"starts": [0.5, 0.9], "restarts": 1, "tol": 1e-3})
        ]
    out = [(path, p, knots, m, {}) for path, p, knots in CASES for m in END_MODELS]
    # the jerk blends span half the way to the nearest knot: 0.248 for the single knot, which
    # reshapes a quarter of the path at each end; the same with the blends cut to 0.05
    out.insert(4, ("circular", 1, (0.496,), "jerk, blend 0.05", {"blend": 0.05}))
    return out


def _table_kw(path: str, knots, label: str, extra: dict) -> dict:
    grid = THESIS_GRID[ROBOT_OF[path]]
    return {"knots": list(knots), "intervals": grid, "end_model": label.split(",")[0]} | extra


_TABLE_PARABOLIC = {m: ("parabolic", TABLE_4_3, m, {}) for m in END_MODELS}


def _table_cases(quick: bool) -> list[tuple]:
    """(path, knots count, limit set, end model label, solve_ftm keywords) of every table run."""
    return [
        (path, p, name, label, _table_kw(path, knots, label, extra))
        for path, p, knots, label, extra in variants(quick)
        for name in (SETS[:1] if quick else SETS)
    ]


def table_runs(ctx: StudyContext, quick: bool) -> list[dict]:
    """The full multi-start for every case, limit set and end model (cached by ctx.solve)."""
    return [
        {
            "path": path,
            "p": p,
            "set": name,
            "model": label,
            "grid": kw["intervals"],
            "result": ctx.solve("ftm", path, name, **kw),
            "thesis": THESIS_SPCTOM[(path, p, name)],
            "ipopt": _ipopt(ctx, path, name),
        }
        for path, p, name, label, kw in _table_cases(quick)
    ]


def parts() -> list[Part]:
    """The study's solves as parts (studies/runner.py runs them on every worker first): the
    table runs with their Ipopt references, then the refined grids, each after its table run."""
    out, ipopt = [], {}
    for path, _, name, _, kw in _table_cases(False):
        out.append(solve_part("ftm", path, name, **kw))
        ipopt.setdefault((path, name), solve_part("ipopt", path, name))
    firsts = {
        m: solve_part("ftm", "parabolic", "medium", **_table_kw(*_TABLE_PARABOLIC[m])).key
        for m in END_MODELS
    }
    refined_parts = [
        Part(f"ftm_refined:{m}:{n}", _refined_part, (m, n), (firsts[m],), f"ftm refined {m} N={n}")
        for m in END_MODELS
        for n in sorted(REFINED_GRIDS, reverse=True)  # the longest first: the workers end together
    ]
    return out + list(ipopt.values()) + refined_parts


def _is_first(run: dict) -> bool:
    """The parabolic medium table run of an end model: where the refined grids start from."""
    return (run["path"], run["set"], run["model"]) in [
        ("parabolic", "medium", m) for m in END_MODELS
    ]


def table_rows(runs: list[dict]) -> list[list]:
    """path, knots, limits, end model, grid, T, thesis, T/thesis - 1, Ipopt, T/Ipopt, per-start
    times of the four starts and of the three restarts (Tables 4.4-4.6)."""
    rows = []
    for r in runs:
        res, head = r["result"], [r["path"], r["p"], r["set"], r["model"], r["grid"]]
        if not isinstance(res, Trajectory):
            rows.append(head + [res.status.value, r["thesis"], None, r["ipopt"], None, None, None])
            continue
        t, info = res.motion_time, res.info
        starts = " / ".join(f"{v:.3f}" for v in info.start_times)
        restarts = " / ".join(f"{v:.3f}" for v in info.restart_times)
        ratio = t / r["ipopt"] if r["ipopt"] else None
        rows.append(
            head + [t, r["thesis"], t / r["thesis"] - 1, r["ipopt"], ratio, starts, restarts]
        )
    return rows


def run(ctx: StudyContext) -> str:
    """The three tables, with the numbers the text quotes read off them."""
    grids = QUICK_GRIDS if ctx.quick else GRIDS
    ctx.progress("ftm grid study: thesis tables")
    runs = table_runs(ctx, ctx.quick)
    headers = [
        "path",
        "knots",
        "limits",
        "end model",
        "grid",
        "T [s]",
        "thesis [s]",
        "T / thesis - 1",
        "Ipopt [s]",
        "T / Ipopt",
        "starts [s]",
        "restarts [s]",
    ]
    md3 = ctx.table("ftm_thesis_tables", headers, table_rows(runs))
    ctx.progress("ftm grid study: fixed spline")
    fixed = fixed_rows(grids)
    md1 = ctx.table(
        "ftm_fixed_spline",
        [
            "end model",
            "grid N",
            "T [s]",
            "max torque ratio",
            "max jerk ratio",
            "sdd_0 [1/s^2]",
            "sdd jump at N-1",
        ],
        fixed,
    )
    exact = integral_time(fixed_problem("jerk", 100), X_FIXED)
    md2 = ctx.table(
        "ftm_refined_optimum",
        ["end model", "grid N", "T_opt [s]", "x_0 (slope)", "x_f (slope)", "motions", "seconds"],
        refined_rows(
            ctx,
            QUICK_GRIDS if ctx.quick else REFINED_GRIDS,
            [r["model"] for r in runs if _is_first(r)],
        ),
    )
    return _text(fixed, exact) + md1 + "\n" + md2 + "\n" + md3


def _text(fixed: list[list], exact: float) -> str:
    lin = {r[1]: r[2] for r in fixed if r[0] == "linear"}
    jrk = {r[1]: r[2] for r in fixed if r[0] == "jerk"}
    lo, hi = min(lin), max(lin)
    k0, kf = fixed_problem("linear", 100).scale[[0, -1]] * X_FIXED[[0, -1]]
    growth = np.log(hi / lo) * (1 / k0 + 1 / -kf)
    return (
        f"One fixed spline (parabolic, medium, x = {np.round(X_FIXED, 2).tolist()}): with the "
        f"thesis's linear ends its motion time goes from {lin[lo]:.3f} s ({lo} intervals) to "
        f"{lin[hi]:.3f} s ({hi}), +{lin[hi] - lin[lo]:.3f} s, where ln({hi}/{lo}) "
        f"(1/k_0 + 1/|k_f|) = {growth:.3f} s predicts the divergence of integral ds / sd at "
        f"sd ~ k s; with the jerk ends (sd ~ s^(2/3)) it goes from {jrk[lo]:.3f} s to "
        f"{jrk[hi]:.3f} s, converging to the integral {exact:.4f} s. The torque-rate ratio of "
        f"the literal steps ('linear') moves with the grid through the parasitic mode of A-10 "
        f"(spctom_casadi.solvers.ftm.phase_spline); the 'jerk' model starts without it.\n\n"
    )


def main(out_dir="results", quick: bool = False) -> str:
    """Run the study into ``out_dir``; write and return its Markdown."""
    ctx = StudyContext(Path(out_dir), quick=quick)
    text = f"## {TITLE}\n\n" + run(ctx)
    (ctx.out / "ftm_grid_sensitivity.md").write_text(text)
    print(text)
    return text


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(args[0] if args else "results", quick="--quick" in sys.argv)
