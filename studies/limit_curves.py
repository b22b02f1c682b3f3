"""Study 1: the velocity limit curves and the admissible states of the elbow's paths.

Reproduces thesis Fig. 2.11 (VLC (2.47), JL-VLC (2.53-2.56) and SMVLC (2.57) for the three jerk
sets of Table 2.2) on the parabolic path (2.1), and the same on the circular path (4.2); and
Fig. 2.6, 2.8 and 2.10 (the limiting surfaces in (s, sd, sdd)) as contour maps over (s, sd) of
the width of the admissible sdd interval:

- torque only (Fig. 2.6): [sdd_min_T, sdd_max_T] (2.45-2.46), vanishing on the VLC;
- jerk only (Fig. 2.8): [sdd_min_J, sdd_max_J] (2.53-2.54), vanishing on the JL-VLC;
- both (Fig. 2.10): the intersection (2.58), vanishing on the SMVLC.

Every curve comes from :mod:`spctom_casadi.problem.curves` (exact elimination, no sampling in sdd).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from spctom_casadi.studies.common import StudyContext, main_for, problem, problem_limits

from spctom_casadi.analysis.plots import CURVE_COLORS, LIMIT, limits_text
from spctom_casadi.problem import curves

TITLE = "Path and model: velocity limit curves"
SETS = ("medium", "high", "low")
FIGURE_PATHS = ("parabolic", "circular")
TABLE_PATHS = ("parabolic", "circular", "line")
SLICE_S = 0.3  # the s of the (sd, sdd) slice: on the parabolic path the high set binds there
BINDS = 0.01  # "the jerk limits bind" where the SMVLC lies > 1 % below the VLC


@dataclass
class LimitCurves:
    """VLC, and per jerk set the JL-VLC without torque limits and the SMVLC, on a grid of s."""

    path: str
    s: np.ndarray
    vlc: np.ndarray
    jl_vlc: dict[str, np.ndarray]
    smvlc: dict[str, np.ndarray]


def limit_curves(path: str, n_s: int) -> LimitCurves:
    """The curves of Fig. 2.11 on ``n_s`` equally spaced s.

    The JL-VLC with the torque bounds on sdd is the SMVLC itself (sd_max_J never exceeds the
    VLC then), so the JL-VLC drawn apart is the jerk rows alone (2.53-2.56).
    """
    s = np.linspace(0.0, 1.0, n_s)
    co = problem(path).evaluate(s)
    vlc = curves.sd_max_T(co, problem_limits(path, "medium"))
    jl, sm = {}, {}
    for name in SETS:
        lim = problem_limits(path, name)
        jl[name] = curves.sd_max_J(co, lim, with_torque=False)
        sm[name] = curves.smvlc(co, lim)
    return LimitCurves(path, s, vlc, jl, sm)


def _figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _axis_top(lc: LimitCurves) -> float:
    """Top of the sd axis: 1.3 x the highest SMVLC (the circle's VLC reaches ~34 1/s where
    the arm is stretched; drawing it whole would flatten everything else)."""
    return 1.3 * max(float(np.nanmax(v)) for v in lc.smvlc.values())


def curves_figure(all_curves: list[LimitCurves]) -> Figure:
    """One panel per path: VLC (black), per set JL-VLC (dotted) and SMVLC (dashed)."""
    fig = _figure((7.0 * len(all_curves), 5.2))
    axs = fig.subplots(1, len(all_curves), squeeze=False)[0]
    for ax, lc in zip(axs, all_curves, strict=True):
        ax.plot(lc.s, lc.vlc, color="black", label="VLC (2.47), torque only", **LIMIT)
        for k, name in enumerate(SETS):
            color, jerk = CURVE_COLORS[k], limits_text(problem_limits(lc.path, name))
            jerk = jerk.split("jerk ")[-1]
            ax.plot(
                lc.s,
                lc.jl_vlc[name],
                color=color,
                ls=":",
                lw=1.3,
                label=f"JL-VLC (2.53-2.56), {name} jerk {jerk}, no torque limits",
            )
            ax.plot(
                lc.s,
                lc.smvlc[name],
                color=color,
                lw=2.0,
                ls="--",
                label=f"SMVLC (2.57), {name} jerk {jerk}",
            )
        top = _axis_top(lc)
        peak = float(np.nanmax(lc.vlc))
        cut = f" (axis cut: VLC peaks at {peak:.1f} 1/s)" if peak > top else ""
        ax.set(
            xlim=(0, 1),
            ylim=(0, top),
            xlabel="path parameter s [-]",
            ylabel="pseudo-velocity ṡ [1/s]",
            title=f"elbow, {lc.path} path{cut}",
        )
        ax.grid(alpha=0.3)
    handles, labels = axs[0].get_legend_handles_labels()
    fig.legend(
        handles, labels, loc="outside lower center", ncols=2, fontsize="small", frameon=False
    )
    fig.suptitle(
        "Velocity limit curves for the three jerk sets (thesis Fig. 2.11); torque ±140/140/50 N m"
    )
    return fig


def sdd_interval(co, sd: np.ndarray, lim, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Admissible sdd at (s, sd) pairs: 'torque' (2.45-2.46), 'jerk' (2.53-2.54) or 'both'
    (2.58). The jerk interval is the Fourier-Motzkin elimination of sddd from (2.48),
    :func:`spctom_casadi.problem.curves.jerk_sdd_bounds` (the constraint rows themselves)."""
    t_lo, t_hi = curves.sdd_bounds(co, sd, lim)
    if kind == "torque":
        return t_lo, t_hi
    j_lo, j_hi = curves.jerk_sdd_bounds(co, sd, lim)
    if kind == "jerk":
        return j_lo, j_hi
    return np.maximum(j_lo, t_lo), np.minimum(j_hi, t_hi)


def width_map(path: str, name: str, kind: str, n_s: int, n_sd: int, top: float):
    """(s grid, sd grid, width of the admissible sdd interval [1/s^2], NaN where empty)."""
    s, sd = np.linspace(0.0, 1.0, n_s), np.linspace(0.0, top, n_sd)
    S, SD = np.meshgrid(s, sd)
    co = problem(path).evaluate(S.ravel())
    lo, hi = sdd_interval(co, SD.ravel(), problem_limits(path, name), kind)
    with np.errstate(invalid="ignore"):
        w = np.where(lo <= hi, hi - lo, np.nan)
    return S, SD, w.reshape(S.shape)


PANELS = (  # (kind, jerk set, thesis figure)
    ("torque", "medium", "Fig. 2.6: torque only (2.45-2.46)"),
    ("jerk", "medium", "Fig. 2.8: jerk only (2.53-2.54), medium jerk"),
    ("both", "medium", "Fig. 2.10a: both (2.58), medium jerk"),
    ("both", "high", "Fig. 2.10b: both (2.58), high jerk"),
    ("both", "low", "both (2.58), low jerk"),
)


def surfaces_figure(lc: LimitCurves, n_s: int, n_sd: int) -> Figure:
    """Contours of the sdd interval width over (s, sd) (Fig. 2.6/2.8/2.10 seen from above),
    log colour scale; the curve where the width vanishes drawn on top."""
    top = _map_top(lc)
    fig = _figure((16, 8.8))
    axs = fig.subplots(2, 3).ravel()
    norm = LogNorm(1e-2, 1e3)  # widths below 0.01 1/s^2 are the rim; above 1e3 near sd = 0
    levels = np.logspace(-2, 3, 11)
    for ax, (kind, name, title) in zip(axs, PANELS, strict=False):
        S, SD, W = width_map(lc.path, name, kind, n_s, n_sd, top)
        cs = ax.contourf(S, SD, np.clip(W, 1e-2, 1e3), levels=levels, norm=norm, cmap="viridis")
        edge = {"torque": lc.vlc, "jerk": lc.jl_vlc[name], "both": lc.smvlc[name]}[kind]
        ax.plot(lc.s, edge, color="black", lw=0.8, ls="--")
        ax.set(
            xlim=(0, 1), ylim=(0, top), title=title, xlabel="path parameter s [-]", ylabel="ṡ [1/s]"
        )
    fig.colorbar(
        cs,
        ax=axs[:5].tolist(),
        label="width of the admissible s̈ interval [1/s²] (white: none)",
        shrink=0.8,
    )
    _slice_panel(axs[5], lc, s0=SLICE_S)
    fig.suptitle(
        f"Admissible states, elbow on the {lc.path} path: the limiting surfaces of "
        "Fig. 2.6-2.10 seen from above (dashed: where the interval closes)"
    )
    return fig


def _map_top(lc: LimitCurves) -> float:
    """Top of the sd axis of the maps: the VLC, or 1.2 x the highest of the other edges drawn
    where the VLC shoots up (the circle, 34 1/s where the arm is stretched)."""
    others = max(np.nanmax(lc.jl_vlc["medium"]), *(np.nanmax(v) for v in lc.smvlc.values()))
    return float(min(1.1 * np.nanmax(lc.vlc), 1.2 * others))


def _slice_panel(ax, lc: LimitCurves, s0: float, n_sd: int = 600) -> None:
    """The admissible sdd against sd at one s: torque only (outline), both per jerk set."""
    co = problem(lc.path).evaluate(np.full(n_sd, s0))
    top = 1.05 * float(curves.sd_max_T(co, problem_limits(lc.path, "medium"))[0])
    sd = np.linspace(0.0, top, n_sd)
    for name in ("high", "medium", "low"):  # nested sets (larger limits): largest first
        lo, hi = sdd_interval(co, sd, problem_limits(lc.path, name), "both")
        ok = lo <= hi
        ax.fill_between(
            sd[ok],
            lo[ok],
            hi[ok],
            color=CURVE_COLORS[SETS.index(name)],
            lw=0,
            label=f"torque and {name} jerk (2.58)",
        )
    lo, hi = sdd_interval(co, sd, problem_limits(lc.path, "medium"), "torque")
    ok = np.flatnonzero(lo <= hi)
    edge = np.r_[lo[ok], hi[ok][::-1], lo[ok][:1]]
    ax.plot(
        np.r_[sd[ok], sd[ok][::-1], sd[ok][:1]],
        edge,
        color="black",
        label="torque only (2.45-2.46)",
        **LIMIT,
    )
    ax.set(
        xlabel="ṡ [1/s]", ylabel="s̈ [1/s²]", xlim=(0, top), title=f"admissible (ṡ, s̈) at s = {s0:g}"
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="upper right")


def minima_rows(lc: LimitCurves) -> list[list]:
    """Per curve: its minimum and where, its mean, and (SMVLC) where the jerk limits bind."""
    rows = [[lc.path, "VLC", *_minimum(lc.s, lc.vlc), float(np.nanmean(lc.vlc)), 0.0, 0.0]]
    for name in SETS:
        sm = lc.smvlc[name]
        drop = 1.0 - sm / lc.vlc
        rows.append(
            [
                lc.path,
                f"SMVLC {name}",
                *_minimum(lc.s, sm),
                float(np.nanmean(sm)),
                float(np.mean(drop > BINDS)),
                float(np.nanmax(drop)),
            ]
        )
    for name in SETS:
        jl = lc.jl_vlc[name]
        rows.append(
            [
                lc.path,
                f"JL-VLC {name} (no torque)",
                *_minimum(lc.s, jl),
                float(np.nanmean(jl)),
                None,
                None,
            ]
        )
    return rows


def _minimum(s: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    k = int(np.nanargmin(v))
    return float(v[k]), float(s[k])


def run(ctx: StudyContext) -> str:
    """Figures of the curves and the admissible states, and the table of minima."""
    n_s, n_map = (201, (61, 41)) if ctx.quick else (1001, (241, 161))
    ctx.progress("curves: limit curves")
    lcs = {p: limit_curves(p, n_s) for p in TABLE_PATHS}
    md = [ctx.figure(curves_figure([lcs[p] for p in FIGURE_PATHS]), "curves_vlc_smvlc")]
    ctx.progress("curves: admissible-state maps")
    md += [
        ctx.figure(surfaces_figure(lcs[p], *n_map), f"curves_admissible_{p}") for p in FIGURE_PATHS
    ]
    headers = [
        "path",
        "curve",
        "min ṡ [1/s]",
        "at s",
        "mean ṡ [1/s]",
        f"share of s > {BINDS:.0%} below VLC",
        "max drop below VLC",
    ]
    rows = [r for p in TABLE_PATHS for r in minima_rows(lcs[p])]
    table = ctx.table("curves_minima", headers, rows)
    return _text(lcs) + "\n\n" + md[0] + "\n\n" + table + "\n" + "\n\n".join(md[1:]) + "\n"


def _text(lcs: dict[str, LimitCurves]) -> str:
    """The 3-6 sentences, with the numbers read off the curves."""
    par, cir = lcs["parabolic"], lcs["circular"]
    row = {n: (minima_rows(par)[1 + k], minima_rows(cir)[1 + k]) for k, n in enumerate(SETS)}
    vmin = _minimum(par.s, par.vlc)
    return (
        f"The first figure is thesis Fig. 2.11 for the elbow: on the parabolic path the VLC "
        f"(torque only) has its minimum {vmin[0]:.3f} 1/s at s = {vmin[1]:.2f}, and the SMVLC "
        f"lies more than 1 % below it on {row['low'][0][5]:.0%} of the path with the low jerk "
        f"limits, {row['medium'][0][5]:.0%} with the medium and {row['high'][0][5]:.0%} with "
        f"the high ones (circular path: {row['low'][1][5]:.0%}, {row['medium'][1][5]:.0%}, "
        f"{row['high'][1][5]:.0%}). So, as the thesis says, the low set determines the SMVLC "
        f"almost entirely; the high set still cuts the parabolic SMVLC by up to "
        f"{row['high'][0][6]:.0%}, and it does so by the interplay of the two limits: the "
        f"jerk rows alone (dotted JL-VLC) never go below "
        f"{np.nanmin(par.jl_vlc['high']):.2f} 1/s there. The SMVLC minima are "
        f"{row['medium'][0][2]:.3f} / {row['high'][0][2]:.3f} / {row['low'][0][2]:.3f} 1/s "
        f"(medium / high / low) on the parabolic and {row['medium'][1][2]:.3f} / "
        f"{row['high'][1][2]:.3f} / {row['low'][1][2]:.3f} 1/s on the circular path. The "
        f"contour maps show, per (s, ṡ), how wide the admissible s̈ interval is (the vertical "
        f"gap between the surfaces of Fig. 2.6, 2.8, 2.10); the jerk-only interval is "
        f"unbounded at ṡ = 0 (no jerk row bounds s̈ at rest) and closes on the JL-VLC, the "
        f"combined one closes on the SMVLC."
    )


if __name__ == "__main__":
    main_for(sys.modules[__name__])
