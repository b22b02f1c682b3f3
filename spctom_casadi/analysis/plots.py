"""Figures for engineers: phase plane, pseudo-acceleration, torques, tracking, convergence.

Every function takes the project's objects and returns a :class:`matplotlib.figure.Figure`;
the single-panel ones (:func:`phase_plane`, :func:`pseudo_acceleration`, :func:`convergence`)
also draw into a given ``ax``. Figures are built on the Agg canvas without pyplot, so nothing
is ever shown, no global figure registry fills up and the user's backend is left alone.
:func:`save` writes a PNG at 150 dpi.

Conventions, the same in every figure:
- limits (torque, torque rate, VLC, SMVLC, ratio +-1) are dashed lines; nothing else is;
- a method has one colour everywhere (:data:`METHOD_COLORS`; a second trajectory of the same
  method gets a darker shade); in single-trajectory panels a joint has one colour
  (:data:`JOINT_COLORS`, a palette distinct from the method colours);
- units on every axis; titles name the robot, the path, the method and the limit set;
  legends sit outside the data (right of a single panel, in a strip below a multi-panel one).

Thesis figures: phase plane 2.2, 2.11, 3.3; pseudo-acceleration 2.3; torques 2.4, 4.1;
tracking 4.21.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from pathlib import Path as FsPath

import numpy as np
from matplotlib import colors as mcolors
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from spctom_casadi.atomic import atomic_write
from spctom_casadi.problem import curves
from spctom_casadi.problem.limits import KIND, Limits, limit_ratio
from spctom_casadi.trajectory import Trajectory

DPI = 150
METHOD_COLORS = {"pctom": "#d62728", "ipopt": "#1f77b4", "ftm": "#2ca02c", "quintic": "#9467bd"}
OTHER_COLORS = ("#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f")
JOINT_COLORS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02")  # Dark2
CURVE_COLORS = ("#ff7f00", "#01665e", "#f781bf", "#999999")  # SMVLCs, one per jerk set
LIMIT = {"ls": "--", "lw": 1.1}
RATE_CLIP = 3.0  # PCTOM rate axes: +-3x the largest jerk limit of the other trajectories
PLOT_KIND = {"torque": "torque", "jerk": "torque_rate"}  # the panels' names of limit kinds
UNITS = {name: KIND[kind].units for name, kind in PLOT_KIND.items()}
S_AXIS, T_AXIS = "path parameter s [-]", "time t [s]"
SWITCH = {"marker": "o", "ls": "none", "mfc": "white", "mew": 1.6, "ms": 7}  # PCTOM switches
KNOT = {"marker": "s", "ls": "none", "mec": "black", "ms": 6}  # FTM knots


# ---------------------------------------------------------------------------- helpers


FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg"}  # what a figure file may be


def figure_format(path) -> str:
    """The format a figure file's suffix names (:data:`FORMATS`), or ValueError."""
    suffix = FsPath(path).suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(
            f"--plot {path}: a figure file ends in {', '.join(FORMATS)}, not {suffix or '(none)'!r}"
        )
    return FORMATS[suffix]


def save(fig: Figure, path, fmt: str | None = None) -> FsPath:
    """Write ``fig`` at :data:`DPI` in ``fmt`` (default: the one ``path``'s suffix names),
    creating the folder; returns the path. Atomic: a failed or interrupted save leaves no
    partial file."""
    path = FsPath(path)
    fmt = fmt or figure_format(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, "wb") as fh:
        fig.savefig(fh, dpi=DPI, format=fmt)
    return path


def _figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _axes(ax: Axes | None, size: tuple[float, float]) -> tuple[Figure, Axes]:
    if ax is None:
        fig = _figure(size)
        return fig, fig.add_subplot()
    try:  # the root Figure, also when ax lives in a SubFigure (matplotlib >= 3.10)
        return ax.get_figure(root=True), ax
    except TypeError:
        return ax.figure, ax


def _as_list(objs) -> list:
    return list(objs) if isinstance(objs, list | tuple) else [objs]


def _shade(color, k: int) -> tuple:
    """The k-th repeat of a colour: 35 % darker per repeat (k = 0 is the colour itself)."""
    return tuple(np.array(mcolors.to_rgb(color)) * 0.65**k)


def _color(method: str, k: int, repeat: int) -> tuple:
    return _shade(METHOD_COLORS.get(method) or OTHER_COLORS[k % len(OTHER_COLORS)], repeat)


def method_styles(trajs: Sequence[Trajectory]) -> list[tuple[tuple, str]]:
    """(colour, legend label) per trajectory: the method's colour, shaded for repeats."""
    out, methods = [], [t.method for t in trajs]
    for k, tr in enumerate(trajs):
        label = f"{tr.method} [{tr.limits.name}]: {tr.motion_time:.3f} s"
        out.append((_color(tr.method, k, methods[:k].count(tr.method)), label))
    return out


def _fmt(lo: np.ndarray, hi: np.ndarray, unit: str) -> str:
    if np.allclose(lo, -hi):
        return "±" + "/".join(f"{v:g}" for v in hi) + f" {unit}"
    return ", ".join(f"[{a:g}, {b:g}]" for a, b in zip(lo, hi, strict=True)) + f" {unit}"


def _bounds(lim: Limits, kind: str) -> tuple[np.ndarray, np.ndarray]:
    return KIND[PLOT_KIND.get(kind, kind)].bounds(lim)


# Characters per line of the summary's title: a "large" title fits ~160 on its 15 inches
# (a 6-axis arm's limits with joint velocities and tool speed run to ~200)
TITLE_WIDTH = 120


def limits_text(lim: Limits) -> str:
    """E.g. "'medium': torque ±140/140/50 N m, jerk ±500/500/100 N m/s" (every kind the
    limits bound, limits.KINDS)."""
    parts = [f"{k.label} {_fmt(*k.bounds(lim), k.units)}" for k in lim.kinds]
    return f"'{lim.name}': " + ", ".join(parts)


def _case(trajs: Sequence[Trajectory]) -> str:
    dyn = trajs[0].dynamics
    return f"{dyn.robot.name}, {dyn.path.name} path"


def _finish(ax: Axes, xlabel: str, ylabel: str, title: str, legend: bool = False, **kw) -> None:
    """Axis labels (with units), title, grid, and optionally the legend right of the axes."""
    ax.set(xlabel=xlabel, ylabel=ylabel, title=title, **kw)
    ax.grid(alpha=0.3)
    if legend:
        _legend(ax)


def _legend(ax: Axes) -> None:
    """A legend right of the axes (outside the data)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)


def _strip_legend(fig: Figure, axes, ncols: int = 4) -> None:
    """One legend below the figure for all ``axes``, each label once."""
    seen: dict[str, object] = {}
    for ax in axes:
        if ax.get_legend() is not None:
            ax.get_legend().remove()
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    fig.legend(
        list(seen.values()),
        list(seen),
        loc="outside lower center",
        ncols=ncols,
        fontsize="small",
        frameon=False,
    )


def _unique(limit_sets: Sequence[Limits], kind: str) -> list[tuple[Limits, list[int]]]:
    """Distinct (min, max) pairs of ``kind`` ('torque' or 'jerk') and who shares each."""
    groups: list[tuple[Limits, list[int]]] = []
    for i, lim in enumerate(limit_sets):
        if kind == "jerk" and not lim.has_jerk:
            continue
        key = np.concatenate(_bounds(lim, kind))
        for ref, members in groups:
            if np.array_equal(np.concatenate(_bounds(ref, kind)), key):
                members.append(i)
                break
        else:
            groups.append((lim, [i]))
    return groups


def _has_torque_jumps(traj: Trajectory) -> bool:
    """Bang-bang in sdd (PCTOM): sddd = 0 and sdd jumping at the nodes, so the torque jumps."""
    jumps = bool(np.all(traj.sddd == 0)) and bool(np.any(np.diff(traj.sdd) != 0))
    return traj.method == "pctom" or jumps


# ------------------------------------------------------------------------ phase plane


def phase_plane(
    trajs,
    *,
    vlc: bool = True,
    smvlc_limits: list[Limits] | None = None,
    switching_points: bool = True,
    knots=None,
    grid: int = 1001,
    ax: Axes | None = None,
) -> Figure:
    """The (s, sd) phase plane (thesis Fig. 2.2, 2.11, 3.3).

    Draws the VLC (2.47) of every distinct torque-limit set of ``trajs``, the SMVLC (2.57) of
    each set in ``smvlc_limits``, each trajectory's sd(s) from ``traj.dense()``, its PCTOM
    switching points (``PctomInfo.switching_points``) and its FTM knots (``FtmInfo.knots``, or
    the (s, sd) list given as ``knots``; ``knots=False`` hides them), the curves on ``grid``
    equally spaced s. The sd axis is cut (:func:`_phase_top`) where the VLC shoots up (an
    actuator that barely bounds sd: the circular path's VLC reaches ~34 1/s).
    """
    trajs = _as_list(trajs)
    fig, ax = _axes(ax, (10, 5))
    s = np.linspace(0.0, 1.0, grid)
    co, drawn = trajs[0].dynamics.evaluate(s), []
    for lim, _ in _unique([t.limits for t in trajs], "torque") if vlc else []:
        drawn.append(curves.sd_max_T(co, lim))
        label = f"VLC (2.47), torque {_fmt(*_bounds(lim, 'torque'), 'N m')}"
        ax.plot(s, drawn[-1], color="black", gid="vlc", label=label, **LIMIT)
    for k, lim in enumerate(smvlc_limits or []):
        drawn.append(curves.smvlc(co, lim))
        label = f"SMVLC (2.57), jerk {_fmt(*_bounds(lim, 'jerk'), 'N m/s')}"
        ax.plot(s, drawn[-1], color=CURVE_COLORS[k % 4], gid="smvlc", label=label, **LIMIT)
    fastest = 0.0
    for tr, (color, label) in zip(trajs, method_styles(trajs), strict=True):
        d = tr.dense()
        # the bang-bang PCTOM is the lower bound others approach: thin and on top, so a close
        # SPCTOM does not hide it
        pc = tr.method == "pctom"
        ax.plot(
            d.s,
            d.sd,
            color=color,
            lw=1.2 if pc else 2.0,
            zorder=4 if pc else 2,
            label=label,
            gid="trajectory",
        )
        fastest = max(fastest, float(np.max(d.sd)))
        _phase_points(ax, tr, color, switching_points, knots)
    title = f"Phase plane: {_case(trajs)}, {', '.join(t.method for t in trajs)}"
    top = _phase_top(fastest, drawn)
    _finish(ax, S_AXIS, "pseudo-velocity ṡ [1/s]", title, True, xlim=(0, 1), ylim=(0, top))
    return fig


def _phase_top(fastest: float, drawn: list[np.ndarray]) -> float:
    """Top of the sd axis: the whole limit curves when they stay below twice the larger of
    the fastest trajectory and their median, else that cap; 10 % headroom."""
    if not drawn or not np.any(np.isfinite(np.concatenate(drawn))):
        return 1.1 * fastest if fastest > 0 else 1.0
    c = np.concatenate(drawn)
    c = c[np.isfinite(c)]
    return 1.1 * max(fastest, min(float(c.max()), 2 * max(fastest, float(np.median(c)))))


def _phase_points(ax: Axes, tr: Trajectory, color, switching: bool, knots) -> None:
    """Markers for the PCTOM switching points and the FTM knots of one trajectory."""
    sw = getattr(tr.info, "switching_points", None) if switching else None
    if sw:
        p = np.asarray(sw, float)
        label = f"{tr.method} switching points ({len(p)})"
        ax.plot(p[:, 0], p[:, 1], mec=color, gid="switching", label=label, **SWITCH)
    kn = getattr(tr.info, "knots", None) if knots is None else (knots or None)
    if kn is not None and len(kn):
        p = np.asarray(kn, float)
        label = f"{tr.method} knots ({len(p)})"
        ax.plot(p[:, 0], p[:, 1], color=color, gid="knots", label=label, **KNOT)


def pseudo_acceleration(trajs, *, bounds: bool = False, ax: Axes | None = None) -> Figure:
    """sdd along s (thesis Fig. 2.3). With ``bounds``, the torque bounds on sdd (2.45-2.46)
    at each trajectory's own (s, sd), dashed: a PCTOM rides one or the other."""
    trajs = _as_list(trajs)
    fig, ax = _axes(ax, (10, 4))
    sdds = []
    for tr, (color, label) in zip(trajs, method_styles(trajs), strict=True):
        d = tr.dense()
        sdds.append(d.sdd)
        ax.plot(d.s, d.sdd, color=color, lw=1.6, label=label, gid="trajectory")
        if bounds:
            lo, hi = curves.sdd_bounds(tr.dynamics.evaluate(d.s), d.sd, tr.limits)
            kw = {"color": color, "alpha": 0.6, "gid": "bound", **LIMIT}
            ax.plot(d.s, lo, label=f"{tr.method}: torque bounds on s̈ (2.45-2.46)", **kw)
            ax.plot(d.s, hi, **kw)
    ax.axhline(0.0, color="0.6", lw=0.8)
    if bounds:  # the bounds run far off where inactive: keep the trajectories in focus
        ax.set_ylim(*_padded(sdds, 0.5))
    title = f"Pseudo-acceleration: {_case(trajs)}"
    _finish(ax, S_AXIS, "pseudo-acceleration s̈ [1/s²]", title, True, xlim=(0, 1))
    return fig


def _padded(arrays: list[np.ndarray], pad: float) -> tuple[float, float]:
    """The range of ``arrays`` widened by ``pad`` x its span on both sides."""
    lo, hi = min(float(np.min(a)) for a in arrays), max(float(np.max(a)) for a in arrays)
    span = hi - lo if hi > lo else 1.0
    return lo - pad * span, hi + pad * span


# ---------------------------------------------------------------------------- torques


def torques(trajs, *, rates: bool = True) -> Figure:
    """Torque (and torque rate) of every joint against time (thesis Fig. 2.4, 4.1).

    n rows; columns torque [N m] and, with ``rates``, torque rate [N m/s], from
    ``traj.dense()`` (both one-sided values at the nodes, so torque jumps show as vertical
    strokes). Each trajectory's limits are dashed: grey when all share them, else in the
    trajectory's colour. A PCTOM's torque jumps make its rate infinite at the switches; the
    samples hold only the finite part between them, and the rate axes are clipped
    (:func:`_clip_rates`) so that the smooth trajectories stay readable.
    """
    trajs, styles = _as_list(trajs), method_styles(_as_list(trajs))
    n, kinds = trajs[0].dynamics.n, ("torque", "jerk") if rates else ("torque",)
    fig = _figure((6.5 * len(kinds) + 1, 2.3 * n + 1.2))
    axs = fig.subplots(n, len(kinds), sharex=True, squeeze=False)
    for tr, (color, label) in zip(trajs, styles, strict=True):
        d = tr.dense()
        for c, values in enumerate((d.torque, d.torque_rate)[: len(kinds)]):
            for j in range(n):
                axs[j, c].plot(d.t, values[:, j], color=color, lw=1.5, label=label)
    for c, kind in enumerate(kinds):
        _limit_lines(axs[:, c], trajs, styles, kind)
        for j, ax in enumerate(axs[:, c]):
            name, sym = ("torque", "τ") if c == 0 else ("torque rate", "dτ/dt")
            ax.set_ylabel(f"{sym} [{UNITS[kind]}]")
            ax.set_title(f"joint {j + 1} {name}", fontsize="medium")
            ax.grid(alpha=0.3)
    if rates:
        _clip_rates(axs[:, 1], trajs)
    for ax in axs[-1]:
        ax.set_xlabel(T_AXIS)
    _strip_legend(fig, axs.ravel(), ncols=2)
    what = "torques and torque rates" if rates else "torques"
    fig.suptitle(f"Joint {what}: {_case(trajs)}; {' vs '.join(t.method for t in trajs)}")
    return fig


def _limit_lines(axs, trajs, styles, kind: str) -> None:
    """Dashed lines at each distinct min and max of ``kind`` ('torque' or 'jerk')."""
    for lim, members in _unique([t.limits for t in trajs], kind):
        color = "0.35" if len(members) == len(trajs) else styles[members[0]][0]
        lo, hi = _bounds(lim, kind)
        label = f"'{lim.name}' {kind} limits ({_fmt(lo, hi, UNITS[kind])})"
        for j, ax in enumerate(axs):
            ax.axhline(hi[j], color=color, gid=f"{kind}_max", label=label, **LIMIT)
            ax.axhline(lo[j], color=color, gid=f"{kind}_min", **LIMIT)


def _clip_rates(axs, trajs) -> None:
    """Where a trajectory jumps in torque, clip the rate axes to +-RATE_CLIP x the largest
    jerk limit of the other trajectories or, if none has any, use a symlog scale (linear up
    to the joint's largest torque limit per second); the panel titles say so."""
    jumps = [t.method for t in trajs if _has_torque_jumps(t)]
    if not jumps:
        return
    others = [t.limits for t in trajs if not _has_torque_jumps(t) and t.limits.has_jerk]
    for j, ax in enumerate(axs):
        if others:
            y = RATE_CLIP * max(max(-lim.jerk_min[j], lim.jerk_max[j]) for lim in others)
            ax.set_ylim(-y, y)
            note = f"axis clipped at ±{RATE_CLIP:g}x the largest jerk limit"
        else:
            lim = trajs[0].limits
            ax.set_yscale("symlog", linthresh=max(-lim.torque_min[j], lim.torque_max[j]))
            note = "symlog axis"
        title = f"joint {j + 1} torque rate ({note})\n{jumps[0]}: infinite at its torque jumps"
        ax.set_title(title + " (not drawn)", fontsize="medium")


# ---------------------------------------------------------------------------- summary


def summary(traj: Trajectory, *, jerk_limits: Limits | None = None) -> Figure:
    """One 2x2 picture of a plan (README, ``spctom solve --plot``): the phase plane (with the
    SMVLC of its own jerk limits), sdd(s) (with the torque bounds for a plan without jerk
    limits), and the signed torque and torque-rate ratios of every joint against time. A plan
    without jerk limits (PCTOM) shows its rates against ``jerk_limits`` if given, else in
    N m/s on a symlog axis."""
    fig = _figure((15, 9.5))
    axs = fig.subplots(2, 2)
    lim, d = traj.limits, traj.dense()
    phase_plane(traj, smvlc_limits=[lim] if lim.has_jerk else None, ax=axs[0, 0])
    pseudo_acceleration(traj, bounds=not lim.has_jerk, ax=axs[0, 1])
    for ax in axs[0]:
        ax.set_title(ax.get_title().split(":")[0])  # the suptitle names the case
    _ratio_panel(axs[1, 0], d.t, d.torque, lim, "torque")
    jl = lim if lim.has_jerk else jerk_limits
    if jl is not None:
        _ratio_panel(axs[1, 1], d.t, d.torque_rate, jl, "jerk")
    else:
        _raw_rates(axs[1, 1], d.t, d.torque_rate, lim)
    _strip_legend(fig, axs.ravel())
    c = traj.check_result or traj.check()
    jerk = "no jerk limits" if c.max_jerk_ratio is None else f"jerk {c.max_jerk_ratio:.3f}"
    worst = f"worst ratios: torque {c.max_torque_ratio:.3f}, {jerk}"
    head = textwrap.fill(f"{traj.method}: {_case([traj])}, limits {limits_text(lim)}", TITLE_WIDTH)
    fig.suptitle(f"{head}\nmotion time {traj.motion_time:.4f} s; {worst}", fontsize="large")
    return fig


def _signed_ratio(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per joint, ``limit_ratio`` signed by the side of mid-range: -1 and +1 are the limits."""
    out = np.empty_like(values)
    for j in range(values.shape[1]):
        r = limit_ratio(values[:, [j]], lo[j : j + 1], hi[j : j + 1])
        out[:, j] = np.sign(2 * values[:, j] - (hi[j] + lo[j])) * r
    return out


def _ratio_panel(ax: Axes, t, values, lim: Limits, kind: str) -> None:
    lo, hi = _bounds(lim, kind)
    r = _signed_ratio(values, lo, hi)
    for j in range(values.shape[1]):
        ax.plot(t, r[:, j], color=JOINT_COLORS[j % 6], lw=1.4, label=f"joint {j + 1}")
    label = f"'{lim.name}' {kind} limits ({_fmt(lo, hi, UNITS[kind])})"
    ax.axhline(1.0, color="0.35", gid="ratio_limit", label=label, **LIMIT)
    ax.axhline(-1.0, color="0.35", gid="ratio_limit", **LIMIT)
    peak, what = float(np.max(np.abs(r))), "torque" if kind == "torque" else "torque rate"
    top = 1.15 * max(peak, 1.0)
    title = f"{what.capitalize()} / limit, signed (worst {peak:.3f})"
    _finish(ax, T_AXIS, f"{what} / limit [-]", title, ylim=(-top, top))


def _raw_rates(ax: Axes, t, rates, lim: Limits) -> None:
    for j in range(rates.shape[1]):
        ax.plot(t, rates[:, j], color=JOINT_COLORS[j % 6], lw=1.4, label=f"joint {j + 1}")
    ax.set_yscale("symlog", linthresh=float(np.max(lim.torque_max)))
    title = "Torque rate (no jerk limits; infinite at torque jumps, not drawn)"
    _finish(ax, T_AXIS, "torque rate dτ/dt [N m/s] (symlog)", title)


# --------------------------------------------------------------------------- tracking


def tracking(results, *, title: str | None = None) -> Figure:
    """Desired vs simulated joint angles and the Cartesian tracking error (thesis Fig. 4.21).

    ``results``: one :class:`~spctom_casadi.analysis.simulate.TrackingResult` or a list (one colour
    per
    method). Uses its ``t`` [s], ``q_des`` and ``q`` (K+1, n) [rad], ``cartesian_error``
    (K+1,) [m] and, when present, ``path_error`` (the tool's distance to the path [m]),
    ``method``, ``motion_time`` (the end of the plan: a dotted vertical line) and ``gains``.
    """
    results = _as_list(results)
    n, methods = results[0].q.shape[1], [getattr(r, "method", "run") for r in results]
    fig = _figure((14, 2.2 * n + 1.4))
    left, right = fig.subfigures(1, 2, width_ratios=(1.1, 1.0))
    axq = left.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    with_path = all(hasattr(r, "path_error") for r in results)
    axe = right.subplots(2 if with_path else 1, 1, sharex=True, squeeze=False)[:, 0]
    for k, (res, method) in enumerate(zip(results, methods, strict=True)):
        _tracking_run(axq, axe, res, _color(method, k, methods[:k].count(method)), method)
    for j, ax in enumerate(axq):
        _finish(ax, "", f"q{j + 1} [deg]", f"joint {j + 1}: desired (thin), simulated (thick)")
    _finish(axe[0], "", "|p - p_des| [cm]", "Cartesian tracking error (to the desired point)")
    if with_path:
        _finish(axe[1], "", "distance [cm]", "distance of the tool to the path")
    for ax in (axq[-1], axe[-1]):
        ax.set_xlabel(T_AXIS)
    axe[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    gains = getattr(results[0], "gains", None)
    rate = f" at {gains.rate_hz:g} Hz" if gains is not None else ""
    fig.suptitle(title or f"PID tracking{rate}: {', '.join(methods)} (dotted: end of plan)")
    return fig


def _tracking_run(axq, axe, res, color, method: str) -> None:
    for j, ax in enumerate(axq):
        ax.plot(res.t, np.degrees(res.q_des[:, j]), color=color, lw=0.9, alpha=0.7, gid="desired")
        ax.plot(res.t, np.degrees(res.q[:, j]), color=color, lw=2.2, gid="simulated")
    peak = 100 * float(np.max(res.cartesian_error))
    label = f"{method}: max {peak:.2f} cm"
    axe[0].plot(
        res.t, 100 * res.cartesian_error, color=color, lw=1.6, gid="cartesian_error", label=label
    )
    if len(axe) > 1:
        axe[1].plot(res.t, 100 * res.path_error, color=color, lw=1.6, gid="path_error")
    end = getattr(res, "motion_time", None)
    for ax in (*axq, *axe) if end is not None else ():
        ax.axvline(end, color=color, ls=":", lw=1.0, gid="motion_end")


# ------------------------------------------------------------------------ convergence


def convergence(
    xs,
    ys_by_method: dict,
    reference: float | None = None,
    xlabel: str = "",
    ylabel: str = "",
    *,
    reference_label: str = "PCTOM",
    title: str | None = None,
    logx: bool = True,
    ax: Axes | None = None,
) -> Figure:
    """y against x per method (e.g. SPCTOM time against jerk scale), log x by default, with
    ``reference`` (e.g. the PCTOM time, a lower bound on every SPCTOM time) dashed."""
    fig, ax = _axes(ax, (8, 4.5))
    for k, (method, ys) in enumerate(ys_by_method.items()):
        ax.plot(xs, ys, "o-", color=_color(method, k, 0), lw=1.6, ms=5, label=method)
    if reference is not None:
        label = f"{reference_label}: {reference:.4g}"
        ax.axhline(reference, color=METHOD_COLORS["pctom"], gid="reference", label=label, **LIMIT)
    if logx:
        ax.set_xscale("log")
    if len(xs) <= 12:  # label the studied values themselves, not the decades
        ax.set_xticks(xs, labels=[f"{x:g}" for x in xs])
        ax.minorticks_off()
    ys = [np.asarray(y, float) for y in ys_by_method.values()]
    ax.set_ylim(*_padded(ys + ([np.array([reference])] if reference is not None else []), 0.08))
    _finish(ax, xlabel, ylabel, title or f"{ylabel} against {xlabel}", True)
    return fig
