"""Study 5: tracking the plans on the SCORBOT's line with a PID and unmodelled friction.

Thesis 4.3 and Chapter 5 (Table 4.11, Fig. 4.16-4.26, Table 5.1): the PCTOM, the SPCTOM with
jerk limits 1000, 100 and 10 N m/s (the thesis's 'high', 'medium', 'low' sets) and, from
Chapter 5, 50 and 20 N m/s, and the thesis's 2.0 s quintic are each tracked by the independent
joint PID of :mod:`spctom_casadi.analysis.simulate` (200 Hz, critically damped, 200 ms rise time,
torque
saturating at 10 N m) on the SCORBOT model plus the friction the planner does not know
(Coulomb 2 N m, viscous 0.2 N m s). SPCTOMs by Ipopt (:mod:`~spctom_casadi.solvers.
transcription`) on N = 400 steps (100 in a quick run), PCTOM on 4000 intervals (1000).

The qualitative result to reproduce (docs/method.md#tracking): with the high jerk limits and
the PCTOM the end-effector leaves the path; the 10 N m/s SPCTOM tracks about as well as the
quintic in clearly shorter time. Tested here as: the PCTOM's and the 1000 and 100 N m/s
SPCTOMs' largest distance to the path is at least twice the 10 N m/s SPCTOM's, and the
10 N m/s SPCTOM's largest Cartesian error is within 25 % of the quintic's (or smaller) in a
motion time at least 20 % shorter.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from spctom_casadi.studies.common import StudyContext, main_for, problem, problem_limits

from spctom_casadi.analysis import plots
from spctom_casadi.analysis.simulate import TrackingResult, simulate_tracking
from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.solvers.quintic import solve_quintic
from spctom_casadi.trajectory import Trajectory

TITLE = "Tracking: PID-controlled SCORBOT with friction"
PATH = "line"
QUINTIC_SECONDS = 2.0  # the thesis's quintic on the line (Table 4.11)


@dataclass(frozen=True)
class Case:
    """One planned motion: its label (legend and table), solver, limit set, jerk limit."""

    label: str
    method: str
    limits: str
    jerk: str


CASES = (  # labels as in the plots' method colours: pctom red, quintic purple
    Case("pctom", "pctom", "high", "∞"),
    Case("spctom 1000", "ipopt", "high", "1000"),
    Case("spctom 100", "ipopt", "medium", "100"),
    Case("spctom 50", "ipopt", "j50", "50"),
    Case("spctom 20", "ipopt", "j20", "20"),
    Case("spctom 10", "ipopt", "low", "10"),
    Case("quintic", "quintic", "low", "(none; 10 checked)"),
)
TORQUE_CASES = ("pctom", "spctom 10")  # the two of Fig. 4.22-4.26 drawn in full

# Thesis Table 4.11 (planned motion time, simulation) and Table 5.1 (experiment: motion
# time, max tracking error [cm], RMS joint errors [deg]); Table 5.1 labels 1000 N m/s
# 'SPCTOM 1' and 100 'SPCTOM 2' (Chapter 4 the other way round); its quintic's "jerk limit"
# column reads 7, presumably the quintic's peak jerk.
THESIS = {
    "pctom": (0.59, 4.0, 14.0, 17.5, 3.1, 15.8),
    "spctom 1000": (0.70, 4.0, 13.4, 17.2, 2.8, 14.8),
    "spctom 100": (0.735, 4.0, 12.5, 15.9, 2.6, 14.8),
    "spctom 10": (1.5, 1.5, 3.1, 2.6, 1.9, 1.5),
    "quintic": (2.0, 2.0, 2.5, 2.3, 1.8, 1.4),
}


def plan(ctx: StudyContext, case: Case) -> Trajectory | PlanningError:
    """The case's plan, through the study cache (shared with jerk_convergence)."""
    if case.method == "pctom":
        return ctx.solve("pctom", PATH, case.limits, intervals=1000 if ctx.quick else 4000)
    if case.method == "quintic":  # the thesis's 2.0 s, checked against the low set
        # not through solvers.solve (certified plans only): the quintic is simulated whatever
        # it does; a quintic that breaks its limits comes back with status limits_violated
        traj = solve_quintic(
            problem(PATH),
            problem_limits(PATH, case.limits),
            duration=QUINTIC_SECONDS,
            allow_violation=True,
        )
        if traj.status != Status.SUCCESS:
            ctx.progress(f"tracking: the {QUINTIC_SECONDS} s quintic is {traj.status}")
        return traj
    return ctx.solve("ipopt", PATH, case.limits, intervals=100 if ctx.quick else 400)


def track(ctx: StudyContext) -> dict[str, tuple[Trajectory, TrackingResult]]:
    """Plan and simulate every case (a failed plan is reported and left out)."""
    out = {}
    for case in CASES:
        traj = plan(ctx, case)
        if isinstance(traj, PlanningError):
            ctx.progress(f"tracking: {case.label}: no plan ({traj})")
            continue
        ctx.progress(f"tracking: simulating {case.label}")
        out[case.label] = (traj, replace(simulate_tracking(traj), method=case.label))
    return out


HEADERS = [
    "trajectory",
    "jerk limit [N m/s]",
    "motion time [s]",
    "arrival within 2 cm [s]",
    "max Cartesian error [cm]",
    "max distance to path [cm]",
    "RMS error 1 [deg]",
    "RMS error 2 [deg]",
    "RMS error 3 [deg]",
    "peak planned torque rate, 200 Hz [N m/s]",
    "saturated share of samples",
]
THESIS_HEADERS = [
    "trajectory",
    "Table 4.11 planned time [s]",
    "Table 5.1 motion time [s]",
    "Table 5.1 max error [cm]",
    "RMS 1 [deg]",
    "RMS 2 [deg]",
    "RMS 3 [deg]",
]


def table_rows(runs: dict[str, tuple[Trajectory, TrackingResult]]) -> list[list]:
    """Table 5.1's measures per case; the peak planned rate is max_j |ΔT_j| / T at 200 Hz
    (a controller's view: the PCTOM's torque jumps show, 20 N m per sample at most)."""
    jerk = {c.label: c.jerk for c in CASES}
    rows = []
    for label, (traj, res) in runs.items():
        m = res.measures()
        rows.append(
            [
                label if traj.status == Status.SUCCESS else f"{label} ({traj.status})",
                jerk[label],
                m["motion_time"],
                m["arrival_time"],
                m["max_cartesian_error_cm"],
                m["max_path_error_cm"],
                *m["rms_joint_error_deg"],
                max(m["peak_planned_torque_rate"]),
                m["saturated_fraction"],
            ]
        )
    return rows


def _figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def tool_path_figure(runs: dict[str, tuple[Trajectory, TrackingResult]]) -> Figure:
    """The tool in the path's (y, z) plane (x = 0.4 m throughout), and its distance to the
    path against its progress along it: where and by how much it leaves the path."""
    fig = _figure((13, 5.6))
    ax_p, ax_d = fig.subplots(1, 2, width_ratios=(1.0, 1.25))
    results = [res for _, res in runs.values()]
    p0, p1 = results[0].position_des[0], results[0].position_des[-1]
    ax_p.plot(
        100 * np.array([p0[1], p1[1]]),
        100 * np.array([p0[2], p1[2]]),
        color="black",
        lw=4.0,
        alpha=0.3,
        label="the path (4.5)",
    )
    for k, res in enumerate(results):
        color = _color(res.method, k, results)
        ax_p.plot(100 * res.position[:, 1], 100 * res.position[:, 2], color=color, lw=1.4)
        progress = (res.position - p0) @ (p1 - p0) / float((p1 - p0) @ (p1 - p0))
        ax_d.plot(
            progress,
            100 * res.path_error,
            color=color,
            lw=1.5,
            label=f"{res.method}: max {100 * res.path_error.max():.2f} cm, "
            f"plan {res.motion_time:.3f} s",
        )
    ax_p.set(
        xlabel="y [cm]", ylabel="z [cm]", title="tool in the y-z plane (x = 40 cm)", aspect="equal"
    )
    ax_p.legend(loc="upper left", fontsize="small", frameon=False)
    ax_d.set(
        xlabel="progress along the line (projection of the tool, 0 = start, 1 = end)",
        ylabel="distance to the path [cm]",
        title="distance of the tool to the path",
    )
    for ax in (ax_p, ax_d):
        ax.grid(alpha=0.3)
    ax_d.legend(loc="upper left", fontsize="small", frameon=False)
    fig.suptitle(
        "Where the tool leaves the line: PID at 200 Hz, SCORBOT with unmodelled "
        "friction (thesis Fig. 4.21); the run lasts the plan + 0.5 s"
    )
    return fig


def _color(label: str, k: int, results: list) -> str:
    """The colour plots.tracking gives the k-th of these results (the same in every figure):
    the method's own colour, else the k-th of the other colours."""
    return plots.METHOD_COLORS.get(label) or plots.OTHER_COLORS[k % len(plots.OTHER_COLORS)]


def torques_figure(runs: dict[str, tuple[Trajectory, TrackingResult]]) -> Figure:
    """Planned (thin) and commanded, saturated (thick) torques per joint for the cases of
    TORQUE_CASES (thesis Fig. 4.22-4.26), the 10 N m limits dashed."""
    cases = [c for c in TORQUE_CASES if c in runs]
    n = runs[cases[0]][1].q.shape[1]
    fig = _figure((6.5 * len(cases), 2.3 * n + 1.2))
    axs = fig.subplots(n, len(cases), sharex="col", squeeze=False)
    labels = list(runs)
    for c, label in enumerate(cases):
        traj, res = runs[label]
        color = _color(label, labels.index(label), [r for _, r in runs.values()])
        for j in range(n):
            ax = axs[j, c]
            ax.plot(res.t, res.torque_planned[:, j], color="black", lw=1.0, label="planned")
            ax.step(
                res.t,
                res.torque[:, j],
                where="post",
                color=color,
                lw=1.8,
                label="commanded by the PID (saturated)",
            )
            for lim in (traj.limits.torque_min[j], traj.limits.torque_max[j]):
                ax.axhline(lim, color="0.35", label="torque limit ±10 N m", **plots.LIMIT)
            ax.axvline(res.motion_time, color=color, ls=":", lw=1.0)
            ax.set(ylabel=f"T{j + 1} [N m]", title=f"{label}, joint {j + 1}")
            ax.grid(alpha=0.3)
        axs[-1, c].set_xlabel("time t [s] (dotted: end of the plan)")
    handles, names = axs[0, 0].get_legend_handles_labels()
    keep = dict(zip(names, handles, strict=True))
    fig.legend(
        list(keep.values()),
        list(keep),
        loc="outside lower center",
        ncols=3,
        fontsize="small",
        frameon=False,
    )
    fig.suptitle("Planned and commanded torques (thesis Fig. 4.22-4.26)")
    return fig


def run(ctx: StudyContext) -> str:
    """Plan, simulate, tabulate, draw; say whether the thesis's result is reproduced."""
    runs = track(ctx)
    rows = table_rows(runs)
    table = ctx.table("tracking_measures", HEADERS, rows)
    thesis = ctx.table("tracking_thesis", THESIS_HEADERS, [[k, *v] for k, v in THESIS.items()])
    results = [res for _, res in runs.values()]
    figs = [
        ctx.figure(plots.tracking(results), "tracking_errors"),
        ctx.figure(tool_path_figure(runs), "tracking_tool_path"),
        ctx.figure(torques_figure(runs), "tracking_torques"),
    ]
    return (
        "\n\n".join(
            [
                _text(rows),
                table,
                "Thesis (Table 4.11 simulation, Table 5.1 experiment on the real robot):",
                thesis,
                *figs,
            ]
        )
        + "\n"
    )


def verdict(rows: list[list]) -> dict[str, bool]:
    """The module doc's tests of the qualitative result, from the table rows."""
    by = {r[0]: r for r in rows}
    low, q = by.get("spctom 10"), by.get("quintic")
    if low is None or q is None:
        return {}
    leave = all(by[k][5] >= 2 * low[5] for k in ("pctom", "spctom 1000", "spctom 100") if k in by)
    return {
        "fast plans leave the path": leave,
        "10 N m/s tracks like the quintic": low[4] <= 1.25 * q[4],
        "10 N m/s clearly faster": low[2] <= 0.8 * q[2],
    }


FAST = ("pctom", "spctom 1000", "spctom 100")


def _text(rows: list[list]) -> str:
    """What the table shows and whether the thesis's qualitative result is reproduced."""
    by, v = {r[0]: r for r in rows}, verdict(rows)
    if not v:
        return "The 10 N m/s SPCTOM or the quintic has no plan: nothing to compare."
    fast = [k for k in FAST if k in by]
    low, q = by["spctom 10"], by["quintic"]
    slow20 = f" (the 20 N m/s SPCTOM: {by['spctom 20'][4]:.2f} cm)" if "spctom 20" in by else ""
    return (
        "Largest distance of the tool to the path: "
        + ", ".join(f"{k} {by[k][5]:.2f} cm" for k in fast)
        + f", against {low[5]:.2f} cm for the 10 N m/s SPCTOM and {q[5]:.2f} cm for the "
        f"quintic. The fast plans saturate an actuator on "
        + " / ".join(f"{by[k][10]:.0%}" for k in fast)
        + f" of the 200 Hz samples, the 10 N m/s SPCTOM on {low[10]:.0%} and the quintic on "
        f"{q[10]:.0%}. The 10 N m/s SPCTOM's largest Cartesian error is {low[4]:.2f} cm "
        f"against the quintic's {q[4]:.2f} cm, in {low[2]:.3f} s instead of {q[2]:.1f} s "
        f"({1 - low[2] / q[2]:.0%} shorter). For these slow plans the error is mostly the lag "
        f"of joint 3 that Coulomb friction leaves the PID (RMS {low[8]:.1f} and {q[8]:.1f} "
        f"deg on joint 3), so a little more jerk costs nothing{slow20}. The thesis's "
        f"qualitative result (the PCTOM and the high-jerk SPCTOMs leave the path; the "
        f"10 N m/s SPCTOM tracks about as well as the quintic in clearly shorter time) is "
        f"**{'reproduced' if all(v.values()) else 'not reproduced'}**: "
        + "; ".join(f"{k}: {'yes' if b else 'no'}" for k, b in v.items())
        + " (criteria: every fast plan's largest distance to the path at least twice the "
        "10 N m/s SPCTOM's; its Cartesian error at most 1.25 x the quintic's; its time at most "
        "0.8 x the quintic's). The thesis gives no numbers for its simulation (Fig. 4.21); "
        "its experiment on the real robot (Table 5.1) has the same ordering with larger "
        "errors: " + " / ".join(f"{THESIS[k][2]:.1f}" for k in FAST) + " cm for the PCTOM / "
        f"1000 / 100 N m/s against {THESIS['spctom 10'][2]:.1f} cm for the 10 N m/s SPCTOM "
        f"and {THESIS['quintic'][2]:.1f} cm for the quintic."
    )


if __name__ == "__main__":
    main_for(sys.modules[__name__])
