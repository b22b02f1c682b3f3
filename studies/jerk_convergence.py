"""Study 3: the SPCTOM tends to the PCTOM as the jerk limits grow; the peak torque rates.

SPCTOM by direct transcription (Ipopt, :mod:`spctom_casadi.solvers.transcription`) for the high
jerk set of each robot multiplied by k = 1, 3, 10, 30, 100, 1000, on N = 400 equal time steps,
against the PCTOM time (torque limits only, the lower bound on every SPCTOM time,
docs/method.md#problem). The PCTOM of :mod:`spctom_casadi.solvers.pctom` is conservative by O(ds)
(both one-sided torques at every node within the limits), so its reference is the Richardson
extrapolation ``2 T(4000) - T(2000)`` of the times on 4000 and 2000 intervals. The Ipopt time
is first order in 1/N too once the jerk limits no longer bind (the jump of sdd spread over one
step), which the full run shows at k = 1000 with N = 800 and 1600.

Peak torque rates (thesis Fig. 4.5, 4.11: the PCTOM's about two orders of magnitude above the
high-limit SPCTOM's). The PCTOM torque jumps at its switching points, so its rate is infinite
there and any finite "peak jerk" is a property of a sampling. Two are reported, both
``max_k |T(t_{k+1}) - T(t_k)| / (t_{k+1} - t_k)`` per joint, of the 4000-interval PCTOM:

- at a controller's 200 Hz, ``t_k = k / 200 s`` (``traj.resample(200)``; the end sample that
  resample appends is dropped when nearer than one period, as a controller never sees it);
- on the thesis's s grid, ``s_k = k / 250`` (elbow) or ``k / 100`` (SCORBOT)
  (docs/method.md#end-slopes), t_k the PCTOM's own times there (nodes of its 4000-interval grid).

The SPCTOM's peak is its analytic max |dT/dt| on the dense resampling (``torque_rate``).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import NullLocator
from spctom_casadi.studies.common import (
    ROBOT_OF,
    THESIS_PCTOM,
    THESIS_SPCTOM,
    Part,
    StudyContext,
    main_for,
    solve_part,
)

from spctom_casadi.analysis import plots
from spctom_casadi.errors import PlanningError
from spctom_casadi.trajectory import Trajectory

TITLE = "Convergence to the PCTOM as the jerk limits grow"
PATHS = ("parabolic", "circular", "line")
SCALES, QUICK_SCALES = (1, 3, 10, 30, 100, 1000), (1, 10, 1000)
FTM_SCALES = (1, 10)
REFINED = (800, 1600)  # full run: k = 1000 on finer grids (first-order convergence in 1/N)
PCTOM_GRIDS, QUICK_PCTOM_GRIDS = (2000, 4000), (1000, 2000)  # both multiples of 250 and 100
THESIS_S_GRID = {"elbow": 250, "scorbot": 100}  # intervals of the thesis's s grid
RATE_HZ = 200.0
THESIS_KNOTS = {"parabolic": 5, "circular": 3, "line": 3}  # the thesis's best SPCTOM per path
# ... and the FTM knots that give them (Tables 4.3, 4.6, 4.11; as in studies/thesis_tables.py,
# so that the two studies share the cached k = 1 solves)
FTM_KNOTS = {"parabolic": "pctom", "circular": "pctom+midpoints", "line": [0.25, 0.49, 0.75]}


@dataclass
class PathRun:
    """Everything one path contributes: PCTOMs, SPCTOMs per scale, FTM, refined grids."""

    path: str
    pctom: dict[int, Trajectory]
    ipopt: dict[float, Trajectory | PlanningError]
    intervals: int
    ftm: dict[float, Trajectory | PlanningError | str] = field(default_factory=dict)
    refined: dict[int, Trajectory | PlanningError] = field(default_factory=dict)

    @property
    def fine(self) -> Trajectory:
        """The PCTOM on the finer grid (4000 intervals; 2000 in a quick run)."""
        return self.pctom[max(self.pctom)]

    @property
    def t_pctom(self) -> float:
        """Richardson extrapolation 2 T(4000) - T(2000) of the O(ds) PCTOM times."""
        coarse, fine = (self.pctom[n].motion_time for n in sorted(self.pctom))
        return 2 * fine - coarse

    def t_ipopt(self, scale: float) -> float:
        r = self.ipopt[scale]
        return r.motion_time if isinstance(r, Trajectory) else float("nan")


def _time(result) -> float:
    return result.motion_time if isinstance(result, Trajectory) else float("nan")


def _solves(path: str, quick: bool) -> dict[str, dict]:
    """The arguments (method, path, limits, scale, options) of every solve of one path, by
    role and key: the PCTOMs per grid, the SPCTOM per scale, the FTM at scales 1 and 10 and
    the refined grids (the last two in a full run only)."""
    scales, N = (QUICK_SCALES, 100) if quick else (SCALES, 400)
    grids = QUICK_PCTOM_GRIDS if quick else PCTOM_GRIDS
    out = {
        "pctom": {n: ("pctom", path, "high", 1.0, {"intervals": n}) for n in grids},
        "ipopt": {k: ("ipopt", path, "high", float(k), {"intervals": N}) for k in scales},
    }
    if not quick:
        out["ftm"] = {
            k: ("ftm", path, "high", float(k), {"knots": FTM_KNOTS[path]}) for k in FTM_SCALES
        }
        out["refined"] = {n: ("ipopt", path, "high", 1000.0, {"intervals": n}) for n in REFINED}
    return out


def parts() -> list[Part]:
    """Every solve of the full run as a part (studies/runner.py spreads them over the workers)."""
    return [
        solve_part(m, p, lim, k, **kw)
        for path in PATHS
        for role in _solves(path, False).values()
        for m, p, lim, k, kw in role.values()
    ]


def solve_path(ctx: StudyContext, path: str) -> PathRun:
    """The PCTOMs, the SPCTOM per scale, FTM at scales 1 and 10 and the refined grids."""
    ctx.progress(f"jerk_convergence: {path}")
    got = {
        role: {key: ctx.solve(m, p, lim, k, **kw) for key, (m, p, lim, k, kw) in args.items()}
        for role, args in _solves(path, ctx.quick).items()
    }
    for r in got["pctom"].values():
        if isinstance(r, PlanningError):
            raise r  # no reference, no study: the PCTOM solves every thesis case
    N = 100 if ctx.quick else 400
    run = PathRun(path, got["pctom"], got["ipopt"], N)
    run.ftm, run.refined = got.get("ftm", {}), got.get("refined", {})
    return run


def _ftm_cell(run: PathRun, scale: float) -> str | float:
    if scale not in FTM_SCALES:
        return None
    r = run.ftm.get(scale, "FTM: skipped (quick run)")
    if isinstance(r, PlanningError):
        return f"FTM: {r.status.value}"
    return r.motion_time if isinstance(r, Trajectory) else r


def time_rows(run: PathRun) -> list[list]:
    """Table rows: scale, N, T_ipopt, T_ipopt / T_pctom (extrapolated), T_ftm, Ipopt status."""
    cases = [(k, run.intervals, r) for k, r in run.ipopt.items()]
    cases += [(1000, n, r) for n, r in run.refined.items()]
    rows = []
    for k, n, r in cases:
        ftm = _ftm_cell(run, k) if n == run.intervals else None
        rows.append([run.path, f"{k:g}", n, _time(r), _time(r) / run.t_pctom, ftm, _status(r)])
    return rows


def _status(result) -> str:
    return "success" if isinstance(result, Trajectory) else result.status.value


def reference_rows(run: PathRun) -> list[list]:
    """PCTOM times on both grids, their extrapolation, the thesis's; Ipopt's own at k = 1000."""
    coarse, fine = (run.pctom[n].motion_time for n in sorted(run.pctom))
    thesis = THESIS_SPCTOM.get((run.path, THESIS_KNOTS[run.path], "high"))
    ipopt = [_time(run.refined[n]) for n in REFINED] if run.refined else []
    extrapolated = 2 * ipopt[1] - ipopt[0] if ipopt else None
    return [[run.path, coarse, fine, run.t_pctom, THESIS_PCTOM[run.path], thesis, extrapolated]]


def _peak_rate(t: np.ndarray, torque: np.ndarray) -> np.ndarray:
    """max_k |T_{k+1} - T_k| / (t_{k+1} - t_k) per joint (the module doc's definition)."""
    return np.max(np.abs(np.diff(torque, axis=0)) / np.diff(t)[:, None], axis=0)


def pctom_rate_200hz(traj: Trajectory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_k, |dT/dt| per step, per joint) on the 200 Hz samples, the short last step dropped."""
    smp = traj.resample(RATE_HZ)
    t, tq = smp.t, smp.torque
    if t.size > 2 and t[-1] - t[-2] < (1 - 1e-9) / RATE_HZ:
        t, tq = t[:-1], tq[:-1]
    return t[:-1], np.abs(np.diff(tq, axis=0)) / np.diff(t)[:, None], _peak_rate(t, tq)


def pctom_rate_s_grid(traj: Trajectory, intervals: int) -> np.ndarray:
    """Peak finite-difference rate on the s grid s_k = k / intervals (PCTOM nodes there)."""
    n_grid = traj.s.size - 1
    if n_grid % intervals:
        raise ValueError(f"the PCTOM grid {n_grid} is no multiple of {intervals}")
    t = traj.t[:: n_grid // intervals]
    return _peak_rate(t, traj.sample(t).torque)


def rate_rows(run: PathRun) -> list[list]:
    """Per joint: the high jerk limit, the PCTOM's two sampled peaks, and the peak |dT/dt| of
    the high-limit SPCTOM by Ipopt and by FTM (the thesis's Fig. 4.5 compares with its FTM
    plan) with the ratios; the cap is the largest 200 Hz ratio the torque range allows."""
    spctom, pctom = run.ipopt[min(run.ipopt)], run.fine
    if not isinstance(spctom, Trajectory):
        return []
    peak_i = _peak_analytic(spctom)
    ftm = run.ftm.get(min(FTM_SCALES))
    peak_f = _peak_analytic(ftm) if isinstance(ftm, Trajectory) else None
    p200 = pctom_rate_200hz(pctom)[2]
    pgrid = pctom_rate_s_grid(pctom, THESIS_S_GRID[ROBOT_OF[run.path]])
    lim = spctom.limits
    cap = (lim.torque_max - lim.torque_min) * RATE_HZ / peak_i
    rows = []
    for j in range(lim.n):
        by_ftm = [None] * 3
        if peak_f is not None:
            by_ftm = [peak_f[j], p200[j] / peak_f[j], pgrid[j] / peak_f[j]]
        row = [lim.jerk_max[j], p200[j], pgrid[j], peak_i[j], p200[j] / peak_i[j]]
        row += [pgrid[j] / peak_i[j], cap[j], *by_ftm]
        rows.append([run.path, j + 1, *(None if v is None else float(v) for v in row)])
    return rows


def _peak_analytic(traj: Trajectory) -> np.ndarray:
    """max |dT/dt| per joint on the dense resampling (the plan's own torque rate)."""
    return np.max(np.abs(traj.dense().torque_rate), axis=0)


def _figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def times_figure(runs: list[PathRun]) -> Figure:
    """Excess of the motion time over the PCTOM's, T / T_pctom - 1, against the jerk scale
    (log-log), one row per path: the decay to the grid floor, the finer grids, FTM."""
    fig = _figure((10, 3.4 * len(runs)))
    for ax, run in zip(fig.subplots(len(runs), 1, squeeze=False)[:, 0], runs, strict=True):
        ks = list(run.ipopt)
        title = (
            f"{ROBOT_OF[run.path]}, {run.path} path: SPCTOM time over the PCTOM's "
            f"{run.t_pctom:.5f} s (2 T({max(run.pctom)}) - T({min(run.pctom)}))"
        )
        plots.convergence(
            ks,
            {"ipopt": [_excess(run, run.t_ipopt(k)) for k in ks]},
            None,
            "scale k of the high jerk set [-]",
            "T / T_pctom - 1 [-] (log)",
            title=title,
            ax=ax,
        )
        _extra_points(ax, run)
    return fig


def _excess(run: PathRun, t: float) -> float:
    return t / run.t_pctom - 1.0


def _extra_points(ax, run: PathRun) -> None:
    """Labels with the numbers, the fine-grid PCTOM, refined Ipopt grids, FTM; new legend."""
    for line in ax.get_lines():  # the line plots.convergence drew
        first = run.t_ipopt(min(run.ipopt))
        line.set_label(f"SPCTOM, ipopt N = {run.intervals} (k = 1: {first:.5f} s)")
    fine, red = run.fine.motion_time, plots.METHOD_COLORS["pctom"]
    label = f"PCTOM on {max(run.pctom)} intervals: {fine:.5f} s"
    ax.axhline(_excess(run, fine), color=red, ls=":", lw=1.0, label=label)
    for k, (n, r) in enumerate(run.refined.items()):
        style = {"marker": "v^"[k % 2], "ls": "none", "color": plots.OTHER_COLORS[k]}
        label = f"ipopt N = {n}, k = 1000: {_time(r):.5f} s"
        ax.plot([1000], [_excess(run, _time(r))], **style, label=label)
    ftm = {k: r.motion_time for k, r in run.ftm.items() if isinstance(r, Trajectory)}
    if ftm:
        label = "FTM (thesis method): " + ", ".join(f"{t:.4f} s" for t in ftm.values())
        excess = [_excess(run, t) for t in ftm.values()]
        ax.plot(list(ftm), excess, "s", label=label, color=plots.METHOD_COLORS["ftm"])
    ax.set_yscale("log")
    ax.relim()
    ax.autoscale(axis="y")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)


PCTOM_STYLE = {"ls": ":", "lw": 1.2, "color": plots.METHOD_COLORS["pctom"]}
SPCTOM_STYLE = {"lw": 1.4, "color": plots.METHOD_COLORS["ipopt"]}


def rates_figure(runs: list[PathRun]) -> Figure:
    """|dT/dt| against time, log scale, a joint per row and a path per column: the PCTOM
    sampled at 200 Hz (dotted) and the high-limit SPCTOM (solid), its jerk limit dashed."""
    n = max(run.fine.dynamics.n for run in runs)
    fig = _figure((5.5 * len(runs), 2.4 * n + 1.4))
    axs = fig.subplots(n, len(runs), squeeze=False)
    for c, run in enumerate(runs):
        t, rate, _ = pctom_rate_200hz(run.fine)
        sp = run.ipopt[min(run.ipopt)]
        d = sp.dense() if isinstance(sp, Trajectory) else None
        for j in range(rate.shape[1]):
            ax = axs[j, c]
            label = "PCTOM, |ΔT|/Δt at 200 Hz"
            ax.step(t, np.maximum(rate[:, j], 1e-2), where="post", label=label, **PCTOM_STYLE)
            if d is not None:
                rate_j = np.maximum(np.abs(d.torque_rate[:, j]), 1e-2)
                ax.plot(d.t, rate_j, label="SPCTOM high, |dT/dt|", **SPCTOM_STYLE)
                limit = sp.limits.jerk_max[j]
                ax.axhline(limit, color="0.35", label="high jerk limit", **plots.LIMIT)
            ax.set_yscale("log")
            ax.yaxis.set_minor_locator(NullLocator())  # decades suffice; minor ticks cost ~1 s
            ax.set_ylim(1.0, 3 * float(np.max(rate)))
            ax.set(ylabel="|dT/dt| [N m/s]", title=f"{run.path} path, joint {j + 1}")
            ax.grid(alpha=0.3)
        axs[-1, c].set_xlabel("time t [s]")
    handles, labels = axs[0, 0].get_legend_handles_labels()
    kw = {"loc": "outside lower center", "ncols": 3, "fontsize": "small", "frameon": False}
    fig.legend(handles, labels, **kw)
    fig.suptitle(
        f"Torque rates (log): PCTOM on {max(runs[0].pctom)} intervals, sampled at "
        "200 Hz, against the high-limit SPCTOM (thesis Fig. 4.5, 4.11)"
    )
    return fig


TIME_HEADERS = "path, scale k, N, T_ipopt [s], T_ipopt / T_pctom, T_ftm [s], Ipopt status"
REF_HEADERS = (
    "path, T_pctom coarse (2000) [s], T_pctom fine (4000) [s], T_pctom extrapolated "
    "2 fine - coarse [s], thesis PCTOM [s], thesis SPCTOM high [s], Ipopt k=1000 "
    "extrapolated [s]"
)
RATE_HEADERS = (
    "path, joint, high jerk limit [N m/s], PCTOM peak @200 Hz, PCTOM peak @thesis "
    "s grid, Ipopt SPCTOM peak, ratio @200 Hz, ratio @s grid, cap of the ratio "
    "@200 Hz, FTM SPCTOM peak, FTM ratio @200 Hz, FTM ratio @s grid"
)


def run(ctx: StudyContext) -> str:
    """Solve every path, write the three tables and two figures, and say what they show."""
    runs = [solve_path(ctx, p) for p in PATHS]
    rows = [r for run in runs for r in time_rows(run)]
    times = ctx.table("jerk_convergence_times", TIME_HEADERS.split(", "), _five(rows))
    rows = [r for run in runs for r in reference_rows(run)]
    ref = ctx.table("jerk_convergence_reference", REF_HEADERS.split(", "), _five(rows))
    rate_data = [r for run in runs for r in rate_rows(run)]
    rates = ctx.table("jerk_convergence_peak_rates", RATE_HEADERS.split(", "), rate_data)
    fig_t = ctx.figure(times_figure(runs), "jerk_convergence_times")
    fig_r = ctx.figure(rates_figure(runs), "jerk_convergence_rates")
    parts = [_time_text(runs), fig_t, times, ref, _rate_text(rate_data), fig_r, rates]
    return "\n\n".join(parts) + "\n"


def _five(rows: list[list]) -> list[list]:
    """Floats to 5 decimals: the times differ in the 4th digit (the tables' default 4 g)."""
    return [[f"{v:.5f}" if isinstance(v, float) else v for v in r] for r in rows]


def _time_text(runs: list[PathRun]) -> str:
    """What the times show, with the numbers."""
    parts = []
    for run in runs:
        k0, k1 = min(run.ipopt), max(run.ipopt)
        parts.append(
            f"{run.path} {run.t_ipopt(k0) / run.t_pctom:.4f} at k = {k0:g} and "
            f"{run.t_ipopt(k1) / run.t_pctom:.4f} at k = {k1:g}"
        )
    text = (
        f"SPCTOM time over the PCTOM time (extrapolated to ds -> 0) with N = "
        f"{runs[0].intervals} Ipopt steps: " + "; ".join(parts) + ". "
    )
    text += (
        "From k = 10-30 on the curve is flat: there the jerk limits no longer bind and "
        "what is left is the O(1/N) error of spreading a PCTOM jump of s̈ over one time "
        "step. "
    )
    full = [run for run in runs if run.refined]
    if full:
        pairs = "; ".join(
            f"{run.path} {reference_rows(run)[0][-1]:.5f} s against {run.t_pctom:.5f} s"
            for run in full
        )
        text += (
            f"Extrapolating the k = 1000 Ipopt times on N = {REFINED[0]} and "
            f"{REFINED[1]} the same way gives {pairs}: the SPCTOM tends to the PCTOM. "
        )
    text += _ftm_text(runs)
    return text


def _ftm_text(runs: list[PathRun]) -> str:
    """FTM at k = 1 and 10 against the thesis and Ipopt, or why it is missing."""
    cells = {run.path: [_ftm_cell(run, k) for k in FTM_SCALES] for run in runs}
    if not any(isinstance(c, float) for cs in cells.values() for c in cs):
        note = next((c for cs in cells.values() for c in cs if isinstance(c, str)), "not run")
        return f"FTM at k = 1 and 10: {note.split(': ', 1)[-1]} in this run."
    parts = []
    for run in runs:
        f1, f10 = (c if isinstance(c, float) else float("nan") for c in cells[run.path])
        thesis = THESIS_SPCTOM.get((run.path, THESIS_KNOTS[run.path], "high"))
        parts.append(
            f"{run.path} {f1:.4f} s (thesis {thesis}, Ipopt "
            f"{run.t_ipopt(min(run.ipopt)):.4f}) and {f10:.4f} s at k = 10"
        )
    return (
        "FTM (the thesis's spline method with its knots) with the high set: "
        + "; ".join(parts)
        + ". Ten times the jerk limits gain the spline little or "
        "nothing: its few cubic pieces, not the jerk limits, set its time."
    )


def _spans(rows: list[list], i200: int, igrid: int) -> str:
    """'path: a-bx at 200 Hz, c-dx on the s grid; ...' over the joints of each path."""
    by_path: dict[str, list] = {}
    for r in rows:
        if r[i200] is not None:
            by_path.setdefault(r[0], []).append(r)
    return "; ".join(
        f"{p}: {min(r[i200] for r in rs):.0f}-{max(r[i200] for r in rs):.0f}x at 200 Hz, "
        f"{min(r[igrid] for r in rs):.0f}-{max(r[igrid] for r in rs):.0f}x on the s grid"
        for p, rs in by_path.items()
    )


def _order(ratio: float) -> str:
    return "two orders of magnitude" if ratio >= 50 else "one order of magnitude"


def _rate_text(rows: list[list]) -> str:
    """The peak-rate comparison against thesis Fig. 4.5 / 4.11, with its definition."""
    if not rows:
        return "No SPCTOM with the high jerk limits was solved: no peak-rate comparison."
    text = (
        "Peak torque rate of the PCTOM over that of the high-limit SPCTOM, per joint. The "
        "PCTOM's rate is infinite at its torque jumps, so its peak is defined by a "
        "sampling: max |ΔT|/Δt between consecutive 200 Hz samples, or between the "
        "thesis's s-grid points (250 intervals on the elbow, 100 on the SCORBOT); the "
        "SPCTOM's is its analytic max |dT/dt|. Against the Ipopt SPCTOM: "
        + _spans(rows, 6, 7)
        + ". "
    )
    worst_i = max(max(r[6], r[7]) for r in rows)
    ftm = [r for r in rows if r[10] is not None]
    if ftm:
        worst_f = max(max(r[10], r[11]) for r in ftm)
        text += (
            f"Against the FTM SPCTOM (the thesis's own comparison): {_spans(ftm, 10, 11)}"
            f". So the sampled PCTOM peaks lie about {_order(worst_f)} above the FTM "
            f"plan's (largest ratio {worst_f:.0f}) and {_order(worst_i)} above the "
            f"Ipopt plan's (largest {worst_i:.0f}); the thesis saw two orders. "
        )
    else:
        text += (
            f"So the sampled PCTOM peaks lie about {_order(worst_i)} above the Ipopt "
            f"plan's (largest ratio {worst_i:.0f}); the thesis saw two orders (against "
            f"its FTM plan; FTM is not in this run). "
        )
    caps = [r[8] for r in rows]
    return text + (
        f"The ratios are properties of the sampling, not of the plans: a PCTOM rate sampled "
        f"at 200 Hz cannot exceed the torque range times 200 Hz, so against an SPCTOM that "
        f"rides its jerk limit the 200 Hz ratio is capped ({min(caps):.0f}-{max(caps):.0f}x "
        f"per joint, 'cap' column), and every ratio grows without bound as the sampling is "
        f"refined. (The filled bands of the Ipopt curves are stretches where a torque rides "
        f"its limit: the transcription pins it at each step's check points and it bows "
        f"slightly between them, so its rate swings within every step, far below the jerk "
        f"limit.)"
    )


if __name__ == "__main__":
    main_for(sys.modules[__name__])
