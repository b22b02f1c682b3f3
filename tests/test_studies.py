"""The studies of issue 7 (studies/limit_curves.py, jerk_convergence.py, tracking.py), each run
once in
quick mode into a temporary folder: the report has its tables and figures, and one physical
property of the results holds, checked from the CSV tables the study writes."""

from __future__ import annotations

import csv
import importlib.util
import math
import sys
from pathlib import Path

import pytest

if importlib.util.find_spec("spctom_casadi") is None:  # running from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spctom_casadi.studies import jerk_convergence, tracking
from spctom_casadi.studies import limit_curves as curves  # noqa: E402
from spctom_casadi.studies.common import StudyContext  # noqa: E402


def run_quick(module, out: Path) -> str:
    return module.run(StudyContext(out, quick=True))


def read_table(out: Path, name: str) -> list[dict[str, str]]:
    with open(out / "tables" / f"{name}.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def assert_report(text: str, out: Path, tables: list[str], figures: list[str]) -> None:
    """Every table's Markdown is in the text; every figure is embedded and a non-empty PNG."""
    for name in tables:
        md = (out / "tables" / f"{name}.md").read_text()
        assert md.splitlines()[0] in text and md.count("\n") >= 3, name
    for name in figures:
        assert f"](figures/{name}.png)" in text, name
        png = out / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


@pytest.fixture(scope="module")
def curves_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("curves")
    return run_quick(curves, out), out


@pytest.fixture(scope="module")
def convergence_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("jerk_convergence")
    return run_quick(jerk_convergence, out), out


@pytest.fixture(scope="module")
def tracking_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tracking")
    return run_quick(tracking, out), out


def test_curves_report(curves_run):
    text, out = curves_run
    figs = ["curves_vlc_smvlc", "curves_admissible_parabolic", "curves_admissible_circular"]
    assert_report(text, out, ["curves_minima"], figs)


def test_smvlc_minima_grow_with_the_jerk_limits(curves_run):
    # low <= medium <= high componentwise (Table 2.2, 4.10), so the admissible sets nest and
    # each SMVLC lies below the next and all below the VLC (2.57): their minima are ordered.
    # 1e-9 relative: the bisection of sd_max_J stops within 2^-50 of the scan step.
    _, out = curves_run
    rows = read_table(out, "curves_minima")
    for path in ("parabolic", "circular", "line"):
        m = {r["curve"]: float(r["min ṡ [1/s]"]) for r in rows if r["path"] == path}
        chain = [m["SMVLC low"], m["SMVLC medium"], m["SMVLC high"], m["VLC"]]
        assert all(a <= b * (1 + 1e-9) for a, b in zip(chain, chain[1:], strict=False)), path
        # the jerk rows alone admit at least what jerk and torque together do
        assert m["JL-VLC low (no torque)"] >= m["SMVLC low"] * (1 - 1e-9)


def test_convergence_report(convergence_run):
    text, out = convergence_run
    tables = ["jerk_convergence_times", "jerk_convergence_reference", "jerk_convergence_peak_rates"]
    assert_report(text, out, tables, ["jerk_convergence_times", "jerk_convergence_rates"])


def test_spctom_time_falls_with_the_scale_towards_the_pctom(convergence_run):
    # Larger jerk limits only enlarge the feasible set on the same grid, so the time cannot
    # grow with k; 1e-4 relative allows Ipopt (tol 1e-7) a neighbouring local optimum, 100x
    # below the ~1e-2 spread between k = 1 and 1000. The PCTOM (torque limits only) is a
    # lower bound on every SPCTOM (docs/method.md#problem); 0.1 % covers the quick run's
    # extrapolated PCTOM (2 T(2000) - T(1000)), which lies within 6e-5 relative of the full
    # run's 2 T(4000) - T(2000) on all three paths (measured).
    _, out = convergence_run
    ref = {
        r["path"]: float(r["T_pctom extrapolated 2 fine - coarse [s]"])
        for r in read_table(out, "jerk_convergence_reference")
    }
    rows = read_table(out, "jerk_convergence_times")
    for path, t_pctom in ref.items():
        times = [float(r["T_ipopt [s]"]) for r in rows if r["path"] == path]
        assert len(times) == 3 and all(math.isfinite(t) for t in times)
        assert all(b <= a * (1 + 1e-4) for a, b in zip(times, times[1:], strict=False)), path
        assert min(times) >= 0.999 * t_pctom, path
        assert times[0] > times[-1]  # the high set does bind at k = 1


def test_pctom_peak_rate_exceeds_the_spctoms(convergence_run):
    # Thesis Fig. 4.5/4.11: the PCTOM's torque rate peaks far above the high-limit SPCTOM's;
    # with its torque jumps the sampled PCTOM rate must exceed it on every joint.
    _, out = convergence_run
    for r in read_table(out, "jerk_convergence_peak_rates"):
        assert float(r["ratio @200 Hz"]) > 1.0 and float(r["ratio @s grid"]) > 1.0, r


def test_tracking_report(tracking_run):
    text, out = tracking_run
    figs = ["tracking_errors", "tracking_tool_path", "tracking_torques"]
    assert_report(text, out, ["tracking_measures", "tracking_thesis"], figs)


def test_low_jerk_spctom_tracks_better_than_the_pctom(tracking_run):
    # Thesis 4.3 / Table 5.1: the 10 N m/s SPCTOM's error is a fraction of the PCTOM's
    # (3.1 against 14.0 cm on the robot); here it must at least be smaller.
    _, out = tracking_run
    m = {r["trajectory"]: r for r in read_table(out, "tracking_measures")}
    err = {k: float(v["max Cartesian error [cm]"]) for k, v in m.items()}
    assert err["spctom 10"] < err["pctom"]


def test_tracking_plans_are_ordered_and_within_the_thesis_times(tracking_run):
    # Nested feasible sets: the motion time falls as the jerk limit grows, down to the PCTOM
    # (0.1 %: the quick PCTOM on 1000 intervals is O(ds) above its limit, so it only helps);
    # a transcription solved to optimality should be at or below the thesis's restricted
    # spline times of Table 4.11 (docs/method.md#thesis-numbers); 1 % allows for the quick run's
    # N = 100 grid (its excess over N = 400 measured at 0.05-0.15 % on these five sets).
    _, out = tracking_run
    t = {r["trajectory"]: float(r["motion time [s]"]) for r in read_table(out, "tracking_measures")}
    chain = ["spctom 10", "spctom 20", "spctom 50", "spctom 100", "spctom 1000"]
    assert all(t[a] > t[b] for a, b in zip(chain, chain[1:], strict=False))
    assert t["spctom 1000"] >= 0.999 * t["pctom"]
    for label, thesis_time in (("spctom 100", 0.735), ("spctom 1000", 0.70), ("spctom 10", 1.5)):
        assert t[label] <= 1.01 * thesis_time, label
