"""A motion of a given duration (spctom_casadi.solvers.duration): exactly D, within every
limit, and needing no more of the limits than another motion of duration D does."""

from __future__ import annotations

import pytest

from spctom_casadi import load_limits, load_path, load_robot, solvers
from spctom_casadi.cli import main
from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.problem.dynamics import PathDynamics

N = 60  # a coarse grid keeps the bisection's solves short; every plan is certified anyway


@pytest.fixture(scope="module")
def problem():
    dyn = PathDynamics(load_robot("elbow"), load_path("parabolic"))
    limits = load_limits("elbow", "medium")
    return dyn, limits, solvers.solve("ipopt", dyn, limits, intervals=N)


def test_a_duration_below_the_optimum_is_refused_naming_it(problem):
    dyn, limits, fastest = problem
    with pytest.raises(PlanningError, match="below the time-optimal motion") as err:
        solvers.solve("ipopt", dyn, limits, duration=0.9 * fastest.motion_time, intervals=N)
    assert err.value.status == Status.INFEASIBLE
    assert f"{fastest.motion_time:.4f}"[:5] in str(err.value)


def test_a_duration_above_the_optimum_is_exact_and_needs_the_least(problem):
    """D = 1.25 x the optimum: the plan lasts D to round-off, keeps every limit, and its
    worst ratio is no more than that of another motion of duration D, the time-optimal one
    slowed uniformly (the criterion is the least worst ratio; 2e-3: the bisection's rtol
    and the certificate's sampling)."""
    dyn, limits, fastest = problem
    D = 1.25 * fastest.motion_time
    plan = solvers.solve("ipopt", dyn, limits, duration=D, intervals=N)
    assert plan.motion_time == pytest.approx(D, rel=1e-12)
    assert plan.check_result.within_limits and not plan.check_result.defects
    assert plan.check_result.worst <= plan.info.fraction * (1 + 2e-3)
    slowed = fastest.time_scaled(D)
    assert plan.check_result.worst <= slowed.check().worst * (1 + 2e-3)
    assert plan.check_result.worst < 0.95  # far below the limits: D leaves room


def test_the_cli_duration(tmp_path, capsys):
    assert main(["solve", "--duration", "1.0", "--intervals", str(N)]) == 3
    assert "below the time-optimal motion" in capsys.readouterr().err
    assert main(["solve", "--duration", "3", "--method", "pctom"]) == 2
    assert "fastest motion only" in capsys.readouterr().err
