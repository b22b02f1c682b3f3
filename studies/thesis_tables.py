"""Study 2: the thesis's Tables 4.3-4.7 and 4.11, side by side with this project's PCTOM,
FTM (the thesis's own method) and Ipopt SPCTOM, with the phase-plane and torque figures
(Figs. 4.1-4.14)."""

from __future__ import annotations

import sys

from spctom_casadi.studies.common import (
    ROBOT_OF,
    THESIS_PCTOM,
    THESIS_SPCTOM,
    StudyContext,
    main_for,
    problem_limits,
)
from spctom_casadi.studies.ftm_grid_sensitivity import CASES, THESIS_GRID

from spctom_casadi.analysis import plots
from spctom_casadi.errors import PlanningError

TITLE = "Thesis tables: PCTOM, FTM and Ipopt SPCTOM per path and jerk set"
TABLE_43 = [(0.036, 0.344), (0.216, 0.932), (0.492, 0.697), (0.752, 0.955), (0.956, 0.497)]
SETS = ("medium", "high", "low")
IPOPT_N = 200  # the same solves as the FTM study's, shared through the cache


def _time(result) -> float | None:
    return None if isinstance(result, PlanningError) else result.motion_time


def _ftm(ctx: StudyContext, path: str, knots, limits: str):
    """The FTM study's default ('jerk' end model) run of this case: one solve, cached."""
    kw = {"knots": list(knots), "intervals": THESIS_GRID[ROBOT_OF[path]], "end_model": "jerk"}
    return ctx.solve("ftm", path, limits, **kw)


def _spctom_rows(ctx: StudyContext, cases, sets) -> tuple[list, dict]:
    rows, plans = [], {}
    for path, count, knots in cases:
        for name in sets:
            thesis = THESIS_SPCTOM[(path, count, name)]
            ftm = None if ctx.quick else _ftm(ctx, path, knots, name)
            ipopt = ctx.solve("ipopt", path, name, **({"intervals": 100} if ctx.quick else {}))
            plans[(path, count, name)] = (ftm, ipopt)
            t_f, t_i = _time(ftm) if ftm is not None else None, _time(ipopt)
            rows.append(
                [
                    path,
                    count,
                    name,
                    thesis,
                    t_f,
                    None if t_f is None else t_f / thesis,
                    t_i,
                    None if t_i is None else t_i / thesis,
                    _worst(ftm),
                    _worst(ipopt),
                ]
            )
    return rows, plans


def _worst(traj) -> float | None:
    if traj is None or isinstance(traj, PlanningError):
        return None
    return (traj.check_result or traj.check()).worst


def _pctom_rows(ctx: StudyContext, paths) -> tuple[list, dict]:
    rows, plans = [], {}
    for path in paths:
        traj = ctx.solve("pctom", path, None, intervals=1000)
        plans[path] = traj
        rows.append(
            [
                path,
                THESIS_PCTOM[path],
                traj.motion_time,
                traj.motion_time / THESIS_PCTOM[path],
                len(traj.info.switching_points),
            ]
        )
    return rows, plans


def _switching_rows(ctx: StudyContext) -> list:
    traj = ctx.solve("pctom", "parabolic", None, intervals=250)  # the thesis's grid
    ours = traj.info.switching_points
    return [
        [f"{ts:.3f}", f"{tsd:.3f}", f"{s:.3f}", f"{sd:.4f}", f"{s - ts:+.3f}", f"{sd - tsd:+.4f}"]
        for (ts, tsd), (s, sd) in zip(TABLE_43, ours, strict=False)
    ]


def _figures(ctx: StudyContext, pctom: dict, plans: dict, cases) -> str:
    md = []
    for path, count, _ in cases:
        trajs = [pctom[path]]
        for name in SETS:
            for t in plans.get((path, count, name), ()):
                if t is not None and not isinstance(t, PlanningError):
                    trajs.append(t)
        lims = [problem_limits(path, n) for n in SETS if (path, count, n) in plans]
        fig = plots.phase_plane(trajs, smvlc_limits=lims)
        md.append(ctx.figure(fig, f"phase_{path}_{count}knots"))
        medium = [
            t
            for t in plans.get((path, count, "medium"), ())
            if t is not None and not isinstance(t, PlanningError)
        ]
        if medium:
            md.append(
                ctx.figure(
                    plots.torques([pctom[path], *medium]), f"torques_{path}_{count}knots_medium"
                )
            )
    return "\n\n".join(md)


def run(ctx: StudyContext) -> str:
    cases = CASES[:1] + CASES[-1:] if ctx.quick else CASES
    sets = ("medium",) if ctx.quick else SETS
    paths = sorted({c[0] for c in cases})
    p_rows, pctom = _pctom_rows(ctx, paths)
    s_rows, plans = _spctom_rows(ctx, cases, sets)
    md = [
        "### PCTOM (torque limits only; 1000 intervals)\n",
        ctx.table(
            "pctom_times", ["path", "thesis [s]", "ours [s]", "ratio", "switching points"], p_rows
        ),
        "\n### Parabolic switching points, thesis grid (250 intervals), vs Table 4.3\n",
        ctx.table(
            "switching_points",
            ["thesis s", "thesis sd", "ours s", "ours sd", "ds", "dsd"],
            _switching_rows(ctx),
        ),
        f"\n### SPCTOM: thesis (Tables 4.4-4.7, 4.11) vs FTM ('jerk' end model, thesis "
        f"grids) vs Ipopt (N = {IPOPT_N})\n",
        ctx.table(
            "spctom_times",
            [
                "path",
                "knots",
                "jerk set",
                "thesis [s]",
                "FTM [s]",
                "FTM / thesis",
                "Ipopt [s]",
                "Ipopt / thesis",
                "FTM worst ratio",
                "Ipopt worst ratio",
            ],
            s_rows,
        ),
        "\nThe Ipopt column does not depend on the knots (it is the same problem); it is "
        "repeated for the circular path's two knot choices. Worst ratios are the dense "
        "check's (1 = on a limit). The FTM's per-start times, the literal 'linear' end "
        "model and the grid study are in the FTM section.\n",
        _figures(ctx, pctom, plans, cases),
    ]
    return "\n".join(md)


if __name__ == "__main__":
    main_for(sys.modules[__name__])
