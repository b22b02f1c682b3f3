"""The robustness suite's promise (issue 8): every result is certified on a resampling
denser than the solver's own, or a clear failure; zero silent violations."""

import sys
from pathlib import Path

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
            # certified: within 0.1% on a 4x denser resampling than the solver checked
            assert o.status == "success" and o.worst_ratio <= 1.001, o
