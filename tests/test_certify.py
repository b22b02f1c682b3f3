"""The one certification and back-off (solvers/certify.py), the common solver options and the
typed diagnostics."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi import solvers
from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.solvers.certify import TOLERANCE, backed_off, certify_with_backoff
from spctom_casadi.solvers.pctom import PctomInfo, solve_pctom
from spctom_casadi.solvers.quintic import solve_quintic
from spctom_casadi.solvers.transcription import solve_ipopt
from spctom_casadi.trajectory import Trajectory


@pytest.fixture(scope="module")
def line():
    return sc.PathDynamics(sc.load_robot("scorbot"), sc.load_path("line"))


@pytest.fixture(scope="module")
def medium():
    return sc.load_limits("scorbot", "medium")


def test_a_plan_that_never_improves_is_backed_off_then_refused(line, medium):
    """A plan whose worst ratio r stays the same: max_backoffs + 1 plans, each margin from the
    last by (1 - m') = (1 - m) (1 - tol/4) / r, i.e. 1 - m_k = q^k with q = (1 - tol/4) / r
    (the closed form, not the loop), then PlanningError LIMITS_VIOLATED."""
    fast = solve_quintic(line, medium, duration=0.4, allow_violation=True)
    r = fast.check_result.worst
    margins = []

    def plan(margin: float) -> Trajectory:
        margins.append(margin)
        return replace(fast, status=Status.SUCCESS)

    with pytest.raises(PlanningError) as err:
        certify_with_backoff(plan, max_backoffs=3)
    assert err.value.status == Status.LIMITS_VIOLATED
    q = (1 - TOLERANCE / 4) / r
    np.testing.assert_allclose(1 - np.array(margins), q ** np.arange(4), rtol=1e-12)


def test_a_plan_whose_ratio_scales_with_its_range_is_certified_after_one_backoff():
    """If the worst ratio scales with the range given, r(m) = r0 (1 - m), one back-off lands
    at 1 - tol/4: inside the tolerance (the reason for the formula)."""
    r0 = 1.02
    m = backed_off(0.0, r0)
    assert r0 * (1 - m) == pytest.approx(1 - TOLERANCE / 4, rel=1e-12)


def test_not_a_motion_is_refused_at_once(line, medium):
    """A plan that is not a motion (time grid halved) is a solver bug: no back-off."""
    pctom = solve_pctom(line, medium, intervals=200)
    calls = []

    def plan(margin: float) -> Trajectory:
        calls.append(margin)
        return replace(pctom, t=pctom.t / 2, status=Status.SUCCESS)

    with pytest.raises(PlanningError) as err:
        certify_with_backoff(plan, max_backoffs=4)
    assert err.value.status == Status.ERROR and calls == [0.0]


@pytest.mark.parametrize("bad", [{"max_backoffs": -1}, {"max_backoffs": 1.5}, {"tolerance": 0}])
def test_bad_certification_options_raise(line, medium, bad):
    with pytest.raises(ValueError):
        certify_with_backoff(lambda m: None, **bad)


def test_the_options_are_keyword_only_and_max_time_bounds_the_motion(line, medium):
    with pytest.raises(TypeError):
        solve_pctom(line, medium, 200)  # the grid is given by name only
    T = solve_pctom(line, medium, intervals=200).motion_time
    with pytest.raises(PlanningError) as err:
        solve_pctom(line, medium, intervals=200, max_time=0.9 * T)
    assert err.value.status == Status.INFEASIBLE and "max_time" in err.value.message
    assert solve_pctom(line, medium, intervals=200, max_time=1.1 * T).motion_time == T


def test_solve_ipopt_passes_max_time_to_the_nlp(line, medium):
    """No motion below the PCTOM's time exists (it is the lower bound): Ipopt reports the
    bounded NLP infeasible."""
    pctom = solve_pctom(line, medium, intervals=400).motion_time
    with pytest.raises(PlanningError) as err:
        solve_ipopt(line, medium, intervals=40, max_time=0.8 * pctom)
    assert err.value.status in (Status.INFEASIBLE, Status.NOT_CONVERGED)


def test_the_dispatch_returns_certified_plans_only(line, medium):
    with pytest.raises(ValueError, match="certified"):
        solvers.solve("quintic", line, medium, duration=0.4, allow_violation=True)
    fast = solve_quintic(line, medium, duration=0.4, allow_violation=True)
    assert fast.status == Status.LIMITS_VIOLATED and not fast.check_result.ok


def test_typed_diagnostics_reach_the_report_and_survive_save_and_load(line, medium, tmp_path):
    traj = solve_pctom(line, medium, intervals=200)
    assert isinstance(traj.info, PctomInfo) and traj.info.intervals == 200
    report = json.loads(json.dumps(traj.report()))
    assert report["switching_points"] == [list(p) for p in traj.info.switching_points]
    assert set(report["t_worst"]) == set(traj.check_result.ratios) and not report["motion_defects"]
    traj.save(tmp_path / "plan.npz")
    back = Trajectory.load(tmp_path / "plan.npz", line, medium.without_rates())
    assert isinstance(back.info, PctomInfo) and back.sdd_jumps == "nodes"
    assert [tuple(p) for p in back.info.switching_points] == traj.info.switching_points
    assert back.certified().motion_time == traj.motion_time


def test_loading_an_incomplete_or_foreign_file_names_it(line, medium, tmp_path):
    # a saved plan with a field dropped, a truncated one, and a text file: ValueError naming
    # the file (not KeyError or numpy's own message)
    traj = solve_pctom(line, medium, intervals=50)
    traj.save(tmp_path / "plan.npz")
    whole = dict(np.load(tmp_path / "plan.npz"))
    np.savez(tmp_path / "part.npz", **{k: v for k, v in whole.items() if k != "sd"})
    (tmp_path / "cut.npz").write_bytes((tmp_path / "plan.npz").read_bytes()[:300])
    (tmp_path / "text.npz").write_text("t,s\n0,0\n")
    limits = medium.without_rates()
    with pytest.raises(ValueError, match=r"part\.npz: not a whole saved trajectory: sd missing"):
        Trajectory.load(tmp_path / "part.npz", line, limits)
    for name in ("cut.npz", "text.npz"):
        with pytest.raises(ValueError, match=rf"{name}: not a saved trajectory"):
            Trajectory.load(tmp_path / name, line, limits)
