"""The robustness suite's promise (issue 8): every result is certified on a resampling
denser than the solver's own, or a clear failure; zero silent violations."""

import sys
from pathlib import Path

import numpy as np
import pytest

# the suite is a developer tool in benchmarks/ (it reads tests/data), not part of the library
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from robustness import METHODS, problems, run_one  # noqa: E402


@pytest.mark.parametrize(
    "problem", problems(quick=True)[:4] + problems(quick=True)[-2:], ids=lambda p: p.name
)
def test_no_silent_violation(problem):
    for method in METHODS:
        o = run_one(problem, method, quick=True)
        if problem.expect_failure:
            assert o.status == "infeasible" and o.message, o
        else:
            # certified: within 0.1% on a 4x denser resampling than the solver checked, and
            # on the independent re-check (inverse dynamics on q(t), rates in time)
            assert o.status == "success" and o.worst_ratio <= 1.001, o
            assert o.independent_ratio <= 1.001, o


def test_independent_recheck_agrees_and_does_not_share_the_coefficients(monkeypatch):
    """independent_ratios (inverse dynamics on q(t), rates by time differences) agrees with the
    certificate on a sound plan, and still sees the torques when the path coefficients A, B,
    Cg, a..d that the certificate uses are corrupted."""
    from robustness import independent_ratios, independent_torques

    from spctom_casadi import solvers

    p = next(x for x in problems(quick=True) if x.name == "line-medium")
    dyn, limits = p.build()
    traj = solvers.solve("ipopt", dyn, limits, intervals=60)
    t = np.linspace(0.0, traj.motion_time, 1001)
    torque = traj.sample(t).torque
    # the same torques by two routes (2.37 on the coefficients, B-1 on q(t)): rounding only
    assert np.max(np.abs(independent_torques(traj, t) - torque)) < 1e-9 * np.max(np.abs(torque))
    sound, ours = traj.check(per_interval=32).ratios, independent_ratios(traj)
    # the rate is a mean over 2 steps of ~0.2 ms: below the worst by at most the rate's change
    # over a step (well under 1 % here), above the 32-per-interval samples' worst by at most
    # what they miss between them (1e-4: the rate is smooth on each of 60 intervals)
    assert sound["torque_rate"] - 1e-2 < ours["torque_rate"] <= sound["torque_rate"] + 1e-4
    evaluate = type(dyn).evaluate

    def halved(self, s):  # the certificate's coefficients, wrong by a factor 2
        co = evaluate(self, s)
        for k in ("A", "B", "Cg", "a", "b", "c", "d"):
            setattr(co, k, 0.5 * getattr(co, k))
        return co

    monkeypatch.setattr(type(dyn), "evaluate", halved)
    assert traj.check(per_interval=32).ratios["torque"] < 0.6 * sound["torque"]  # fooled ...
    assert np.max(np.abs(independent_torques(traj, t) - torque)) < 1e-9 * np.max(np.abs(torque))
