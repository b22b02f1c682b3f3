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
    """recheck (positions q(s(t)) differenced in time, the robot's inverse dynamics) agrees
    with the certificate on a sound plan, and still sees the torques when the path
    coefficients that the certificate uses are corrupted."""
    from spctom_casadi import solvers
    from spctom_casadi.analysis import recheck

    p = next(x for x in problems(quick=True) if x.name == "line-medium")
    dyn, limits = p.build()
    traj = solvers.solve("ipopt", dyn, limits, intervals=60)
    torque = traj.dense().torque
    ours = recheck.dense_quantities(traj)["torque"]
    # the same torques by two routes (2.37 on the coefficients, B-1 on differenced q(t)):
    # recheck's stated accuracy is 1e-5 of each quantity's scale
    assert np.max(np.abs(ours - torque)) < 1e-5 * np.max(np.abs(torque))
    sound, independent = traj.check().ratios, recheck.worst_ratios(traj)
    assert independent["torque_rate"] == pytest.approx(sound["torque_rate"], abs=1e-5)
    evaluate = type(dyn).evaluate

    def halved(self, s, rates=True):  # the certificate's coefficients, wrong by a factor 2
        co = evaluate(self, s, rates)
        for k in ("A", "B", "Cg", "a", "b", "c", "d", "dq", "ddq", "dddq"):
            if getattr(co, k) is not None:
                setattr(co, k, 0.5 * getattr(co, k))
        return co

    monkeypatch.setattr(type(dyn), "evaluate", halved)
    assert traj.check().ratios["torque"] < 0.6 * sound["torque"]  # fooled ...
    # ... the independent route is not: it never calls evaluate
    assert recheck.worst_ratios(traj)["torque"] == pytest.approx(independent["torque"], rel=1e-12)
