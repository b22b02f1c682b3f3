"""The FTM study (studies/ftm_grid_sensitivity.py) in quick mode, against the thesis's figure
and the analysis of the end models; and its parts: the solves the runner puts on the workers
are the ones the study then reads from the cache."""

from __future__ import annotations

import csv
import math

import pytest
from spctom_casadi.studies import ftm_grid_sensitivity as study
from spctom_casadi.studies.common import StudyContext, solve_key

from spctom_casadi.errors import PlanningError, Status


def _table(out, name: str) -> list[dict[str, str]]:
    with open(out / "tables" / f"{name}.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("ftm_study")
    return study.run(StudyContext(out, quick=True)), out


def test_line_medium_within_ten_percent_of_the_thesis(quick):
    md, out = quick
    (row,) = _table(out, "ftm_thesis_tables")
    t, ipopt = float(row["T [s]"]), float(row["Ipopt [s]"])
    # Table 4.11: 0.735 s; the short quick multi-start (tol 1e-3) lands within 10 % of it
    assert row["path"] == "line" and t == pytest.approx(0.735, rel=0.10)
    # a spline is one of the motions the transcription optimizes over, certified to 0.1 %;
    # Ipopt's time moves by < 0.1 % with its grid: faster than Ipopt by 0.2 % would be a bug
    assert t >= ipopt * (1 - 2e-3)
    assert "| line | 3 | medium | jerk | 100 |" in md


def test_fixed_spline_end_models_as_the_analysis_says(quick):
    _, out = quick
    rows = {
        (r["end model"], int(r["grid N"])): float(r["T [s]"])
        for r in _table(out, "ftm_fixed_spline")
    }
    pr = study.fixed_problem("linear", 100)
    k0, kf = pr.scale[[0, -1]] * study.X_FIXED[[0, -1]]
    growth = math.log(3) * (1 / k0 + 1 / -kf)  # sd ~ k s at the ends: ln(300/100) / k each
    # the asymptote of the ends; on grids this coarse the first knot (s = 0.036) is 4-11
    # nodes in, where sd is no longer k s: measured 0.92 of it, 20 % allowed
    assert rows[("linear", 300)] - rows[("linear", 100)] == pytest.approx(growth, rel=0.2)
    # the jerk ends converge to integral ds / sd from below (the steps' time falls short of
    # it by a shrinking amount, tests/test_spline.py)
    exact = study.integral_time(study.fixed_problem("jerk", 100), study.X_FIXED)
    assert rows[("jerk", 100)] < rows[("jerk", 300)] < exact


def test_parts_are_the_solves_the_study_reads(tmp_path, monkeypatch):
    """Every solve a full run of the study asks the cache for is one of its parts (else the
    study would solve it itself, alone on one core, after the parts)."""
    asked = []

    def record(self, method, path, limits, scale=1.0, **kwargs):
        asked.append(solve_key(method, path, limits, scale, kwargs))
        return PlanningError(Status.ERROR, "not solved in this test")

    monkeypatch.setattr(StudyContext, "solve", record)
    study.run(StudyContext(tmp_path))
    keys = {p.key for p in study.parts()}
    assert asked and set(asked) <= keys
    # 27 table runs and their 9 Ipopt references, 8 refined grids after their table runs
    refined = [p for p in study.parts() if p.after]
    assert len(keys) == 27 + 9 + 8 and len(refined) == 8
    assert all(set(p.after) <= keys for p in refined)
