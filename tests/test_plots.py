"""Tests for the figures in spctom_casadi.analysis.plots (thesis Fig. 2.2-2.4, 2.11, 3.3, 4.1,
4.21).

The figures are checked through their artists: which lines exist (each carries a ``gid``),
what data they hold and where the limits sit. Expected values come from the thesis's tables
(limits: Table 2.2 / 4.2, five parabolic switching points: Table 4.3), from closed forms (the
quintic's peaks, eqs. 4.8-4.9) or from an independent bisection (the VLC), never from the
plotting code itself. Only one test renders a PNG: drawing costs about a second per figure.
"""

import importlib.util
import math
import sys
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import matplotlib.colors as mcolors
import numpy as np
import pytest

if importlib.util.find_spec("spctom_casadi") is None:  # running from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spctom_casadi import load_limits  # noqa: E402
from spctom_casadi.analysis import plots  # noqa: E402
from spctom_casadi.analysis.simulate import simulate_tracking  # noqa: E402
from spctom_casadi.solvers.ftm.method import FtmInfo
from spctom_casadi.solvers.pctom import solve_pctom  # noqa: E402
from spctom_casadi.solvers.quintic import solve_quintic  # noqa: E402

# Table 2.2 / 4.2: the elbow's torque limits and medium jerk limits (symmetric, N m and N m/s)
ELBOW_TORQUE = np.array([140.0, 140.0, 50.0])
ELBOW_MEDIUM_JERK = np.array([500.0, 500.0, 100.0])
QUINTIC_T = 6.0  # above the 5.60 s the medium jerk limits allow a quintic on this path


@pytest.fixture(scope="module")
def medium():
    return load_limits("elbow", "medium")


@pytest.fixture(scope="module")
def quintic(pd_parabolic, medium):
    return solve_quintic(pd_parabolic, medium, duration=QUINTIC_T, intervals=100)


@pytest.fixture(scope="module")
def pctom(pd_parabolic, medium):
    return solve_pctom(pd_parabolic, medium, intervals=250)  # the thesis's elbow grid, ds = 0.004


def lines(ax, gid):
    return [ln for ln in ax.get_lines() if ln.get_gid() == gid]


def dashed_levels(ax):
    """The y levels of the horizontal dashed lines of an axes."""
    out = []
    for ln in ax.get_lines():
        y = np.asarray(ln.get_ydata(), float)
        if ln.get_linestyle() == "--" and y.size == 2 and y[0] == y[1]:
            out.append(float(y[0]))
    return sorted(out)


def vlc_by_bisection(co, i, lim, iters=200):
    """Largest sd at s_i for which the per-joint sdd intervals of (2.42) still intersect.

    Independent of spctom_casadi.problem.curves: each joint gives A sdd in [lo - B x - G, hi - B x
    - G]
    with x = sd^2; the feasible x form an interval (a projection of a polygon) that holds
    x = 0 on this path, so bisection on x finds its upper end.
    """
    A, B, G = co.A[i], co.B[i], co.Cg[i]

    def ok(x):
        a, b = (lim.torque_min - B * x - G) / A, (lim.torque_max - B * x - G) / A
        return np.max(np.minimum(a, b)) <= np.min(np.maximum(a, b))

    lo, hi = 0.0, 1e4
    assert ok(lo) and not ok(hi)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return math.sqrt(lo)


def test_phase_plane_draws_vlc_smvlc_trajectories_and_switching_points(pctom, quintic, medium):
    fig = plots.phase_plane([pctom, quintic], smvlc_limits=[medium])
    (ax,) = fig.axes
    (vlc,) = lines(ax, "vlc")  # both plans share the torque limits: one VLC
    assert len(lines(ax, "smvlc")) == 1 and len(lines(ax, "trajectory")) == 2
    assert vlc.get_linestyle() == "--" and lines(ax, "smvlc")[0].get_linestyle() == "--"
    s, y = vlc.get_xdata(), vlc.get_ydata()
    co = pctom.dynamics.evaluate(s)
    for i in (100, 400, 700, 950):  # 200 halvings of [0, 1e4]: far below 1e-9 in sd
        assert y[i] == pytest.approx(vlc_by_bisection(co, i, medium), rel=1e-9)
    # the quintic's sd peaks at 15 / (8 t_q) (4.8); the mean-jerk cubic is exact at nodes
    q_line = lines(ax, "trajectory")[1]
    assert np.max(q_line.get_ydata()) == pytest.approx(15 / (8 * QUINTIC_T), rel=1e-4)
    (sw,) = lines(ax, "switching")
    assert len(sw.get_xdata()) == 5  # Table 4.3: five switching points on the parabolic path
    np.testing.assert_allclose(np.c_[sw.get_xdata(), sw.get_ydata()], pctom.info.switching_points)
    assert ax.get_ylim()[1] > np.max(pctom.sd)  # the whole PCTOM is in view
    assert "elbow" in ax.get_title() and "parabolic" in ax.get_title()


def test_phase_plane_knots_and_options(quintic):
    with_knots = replace(quintic, info=FtmInfo(end_model="jerk", knots=[(0.25, 0.2), (0.75, 0.2)]))
    ax = plots.phase_plane(with_knots).axes[0]
    (kn,) = lines(ax, "knots")
    np.testing.assert_array_equal(kn.get_xdata(), [0.25, 0.75])
    ax = plots.phase_plane(with_knots, knots=False, vlc=False).axes[0]
    assert not lines(ax, "knots") and not lines(ax, "vlc")
    ax = plots.phase_plane(quintic, knots=[(0.5, 0.1)]).axes[0]
    assert len(lines(ax, "knots")) == 1


def test_pseudo_acceleration(pctom, quintic):
    ax = plots.pseudo_acceleration([pctom, quintic], bounds=True).axes[0]
    pc, qu = lines(ax, "trajectory")
    # the quintic's sdd peaks at (10 / sqrt 3) / t_q^2 (4.9); sampled 8 times per 0.06 s
    # interval, the peak is missed by at most (sdd''' / 2) (h/16)^2 ~ 1e-5 relative
    peak = 10 / math.sqrt(3) / QUINTIC_T**2
    assert np.max(qu.get_ydata()) == pytest.approx(peak, rel=1e-4)
    # a rest-to-rest PCTOM leaves s = 0 on its largest admissible sdd (2.46): bang-bang
    lo, hi = lines(ax, "bound")[:2]
    assert pc.get_ydata()[0] == pytest.approx(hi.get_ydata()[0], rel=1e-9)
    assert lo.get_ydata()[0] < pc.get_ydata()[0]
    assert len(lines(ax, "bound")) == 4  # lower and upper for each plan


def test_torques_limit_lines_at_the_table_values(pctom, quintic):
    fig = plots.torques([pctom, quintic])
    axs = np.array(fig.axes).reshape(3, 2)
    for j in range(3):
        torque_ax, rate_ax = axs[j]
        assert len([ln for ln in torque_ax.get_lines() if ln.get_linestyle() == "-"]) == 2
        assert dashed_levels(torque_ax) == [-ELBOW_TORQUE[j], ELBOW_TORQUE[j]]  # shared
        assert dashed_levels(rate_ax) == [-ELBOW_MEDIUM_JERK[j], ELBOW_MEDIUM_JERK[j]]  # quintic
        # the PCTOM's torque jumps: rate axis clipped at 3x the quintic's jerk limit
        assert rate_ax.get_ylim() == pytest.approx(
            (-3 * ELBOW_MEDIUM_JERK[j], 3 * ELBOW_MEDIUM_JERK[j])
        )
        assert "clipped" in rate_ax.get_title() and "infinite" in rate_ax.get_title()
        assert "N m" in torque_ax.get_ylabel() and "N m/s" in rate_ax.get_ylabel()
    assert "time" in axs[-1, 0].get_xlabel() and "[s]" in axs[-1, 0].get_xlabel()


def test_torques_without_rates_and_pctom_alone(pctom):
    assert len(plots.torques(pctom, rates=False).axes) == 3
    axs = np.array(plots.torques(pctom).axes).reshape(3, 2)
    # no jerk limits anywhere: no dashed rate lines and a symlog rate axis
    assert all(dashed_levels(ax) == [] for ax in axs[:, 1])
    assert all(ax.get_yscale() == "symlog" for ax in axs[:, 1])


def test_a_method_keeps_its_colour_across_figures(pctom, quintic):
    want = mcolors.to_rgb(plots.METHOD_COLORS["pctom"])
    got = [
        lines(plots.phase_plane([quintic, pctom]).axes[0], "trajectory")[1].get_color(),
        lines(plots.pseudo_acceleration([pctom]).axes[0], "trajectory")[0].get_color(),
        plots.torques([quintic, pctom]).axes[0].get_lines()[1].get_color(),
    ]
    assert all(mcolors.to_rgb(c) == pytest.approx(want) for c in got)
    # a second plan of the same method is told apart
    a, b = plots.method_styles([pctom, pctom])
    assert a[0] != b[0]


def test_summary_of_a_jerk_limited_plan(quintic):
    fig = plots.summary(quintic)
    assert len(fig.axes) == 4
    phase, _, torque_ax, rate_ax = fig.axes
    assert len(lines(phase, "vlc")) == 1 and len(lines(phase, "smvlc")) == 1
    d = quintic.dense()
    joints = [ln for ln in torque_ax.get_lines() if ln.get_linestyle() == "-"]
    for j, ln in enumerate(joints):  # symmetric limits: the ratio is T / T_max
        np.testing.assert_allclose(ln.get_ydata(), d.torque[:, j] / ELBOW_TORQUE[j], atol=1e-12)
    for ax in (torque_ax, rate_ax):
        assert dashed_levels(ax) == [-1.0, 1.0]
    title = fig.get_suptitle()
    assert all(w in title for w in ("quintic", "elbow", "parabolic", "medium"))


def test_the_summary_title_fits_the_figure(pd_parabolic, medium):
    # every kind of limit in the title (a 6-axis arm's run to ~200 characters): the title is
    # wrapped so that its drawn extent stays within the figure, not clipped at both sides
    joint = np.ones(3)
    limits = medium.with_joint_limits(
        velocity=3.15 * joint, acceleration=25 * joint, jerk=100 * joint
    )
    fig = plots.summary(solve_quintic(pd_parabolic, limits, duration=QUINTIC_T, intervals=50))
    fig.canvas.draw()
    title = fig.get_suptitle()
    assert len(title) > 200  # long enough to overflow one line
    extent = fig._suptitle.get_window_extent(fig.canvas.get_renderer())
    assert extent.x0 >= 0 and extent.x1 <= fig.bbox.x1


def test_summary_of_a_pctom(pctom, medium):
    fig = plots.summary(pctom)
    assert len(fig.axes) == 4 and fig.axes[3].get_yscale() == "symlog"  # no jerk limits
    assert "no jerk limits" in fig.get_suptitle()
    rate_ax = plots.summary(pctom, jerk_limits=medium).axes[3]
    worst = max(
        np.max(np.abs(ln.get_ydata())) for ln in rate_ax.get_lines() if ln.get_linestyle() == "-"
    )
    assert worst > 1  # the PCTOM breaks the medium jerk limits many times over (Fig. 4.5)


def test_tracking_of_a_simulated_run(pd_line):
    traj = solve_quintic(pd_line, load_limits("scorbot", "medium"), duration=2.0)
    res = simulate_tracking(traj, settle=0.2)
    fig = plots.tracking(res)
    assert len(fig.axes) == 3 + 2  # three joints, Cartesian error, distance to the path
    for j, ax in enumerate(fig.axes[:3]):
        np.testing.assert_allclose(lines(ax, "desired")[0].get_ydata(), np.degrees(res.q_des[:, j]))
    (err,) = lines(fig.axes[3], "cartesian_error")
    np.testing.assert_allclose(err.get_ydata(), 100 * res.cartesian_error)  # in cm
    assert "cm" in fig.axes[3].get_ylabel()
    assert lines(fig.axes[3], "motion_end")[0].get_xdata()[0] == pytest.approx(2.0)


def test_tracking_needs_only_the_documented_attributes():
    t = np.linspace(0, 1, 11)
    q = np.c_[t, -t]
    fake = SimpleNamespace(t=t, q_des=q, q=q + 0.01, cartesian_error=0.01 * t)
    fig = plots.tracking([fake, fake])
    assert len(fig.axes) == 2 + 1
    assert len(lines(fig.axes[0], "simulated")) == 2


def test_convergence():
    xs, ys = [1, 2, 5, 10], [3.0, 2.5, 2.1, 1.9]
    ax = plots.convergence(
        xs, {"ipopt": ys}, reference=1.72, xlabel="jerk scale [-]", ylabel="motion time [s]"
    ).axes[0]
    (ref,) = lines(ax, "reference")
    assert list(ref.get_ydata()) == [1.72, 1.72] and ref.get_linestyle() == "--"
    assert ax.get_xscale() == "log"
    lo, hi = ax.get_ylim()
    assert lo < 1.72 and hi > 3.0  # the reference and all the data in view, with margins
    np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), ys)


def test_save_writes_a_png_at_150_dpi(quintic, tmp_path):
    fig = plots.pseudo_acceleration(quintic)
    out = plots.save(fig, tmp_path / "new" / "folder" / "sdd.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    w_in, h_in = fig.get_size_inches()
    assert (width, height) == (round(150 * w_in), round(150 * h_in))  # dpi 150, no cropping


def test_no_pyplot_figures_are_left_open(quintic):
    import matplotlib.pyplot as plt

    before = len(plt.get_fignums())
    plots.summary(quintic)
    assert len(plt.get_fignums()) == before


@pytest.mark.parametrize(
    "suffix, magic", [(".pdf", b"%PDF"), (".svg", b"<svg"), (".png", b"\x89PNG")]
)
def test_the_plot_is_written_in_the_format_its_suffix_names(tmp_path, suffix, magic):
    # the figure goes through a temporary file first: its format is the target's suffix's
    from spctom_casadi.cli import main

    target = tmp_path / f"plan{suffix}"
    assert main(["solve", "--method", "pctom", "--plot", str(target)]) == 0
    assert magic in target.read_bytes()[:400]
