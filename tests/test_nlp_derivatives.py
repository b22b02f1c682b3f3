"""The transcription's Jacobian and Hessian assembled interval by interval
(spctom_casadi/solvers/nlp_derivatives.py) against CasADi's own derivatives of the same NLP
graph: the same sparsity pattern, the same values, for every form of the pseudo-jerk and of
the rows between the check points, and for rows with every kind of coefficient (torque and
its rate; joint velocities and accelerations on an arm; Coulomb and viscous friction, whose
rows carry the S, e and f coefficients)."""

import casadi as ca
import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi.solvers.quintic import quintic_trajectory
from spctom_casadi.solvers.transcription import Transcription


def _problems(arm_dynamics):
    name, arm = arm_dynamics
    one = np.ones(arm.n)
    arm_limits = sc.Limits(
        -50 * one, 50 * one, -500 * one, 500 * one, velocity_max=2 * one, acceleration_max=8 * one
    )
    scorbot = sc.load_robot("scorbot")
    friction = sc.PathDynamics(scorbot, sc.load_path("line"), plan_friction=True)
    return {
        "elbow parabolic": (
            sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("parabolic")),
            sc.load_limits("elbow", "medium"),
        ),
        "scorbot line, friction": (friction, sc.load_limits("scorbot", "medium")),
        f"{name}, velocity and acceleration": (arm, arm_limits),
    }


def _both(dyn, limits, control, between):
    """(CasADi's, ours) jac_g and hess_lag of one NLP, N = 12, on the virtual machine."""
    tr = Transcription(dyn, 12, limits=limits, compile=False, control=control, between=between)
    nlp, ours = tr._graph[1], tr._derivatives
    theirs = ca.nlpsol("reference", "ipopt", nlp, {"print_time": False, "ipopt.print_level": 0})
    reference = {
        k: theirs.get_function(f) for k, f in (("jac_g", "nlp_jac_g"), ("hess_lag", "nlp_hess_l"))
    }
    return tr, reference, ours


@pytest.mark.parametrize("between", ["vertex", "samples"])
@pytest.mark.parametrize("control", ["linear", "constant", "jump"])
def test_assembled_derivatives_equal_casadis(arm_dynamics, control, between):
    for name, (dyn, limits) in _problems(arm_dynamics).items():
        tr, theirs, ours = _both(dyn, limits, control, between)
        # a point off the optimum, margins on every interval, multipliers of both signs:
        # every term of the rows and of their Taylor expansion is exercised
        rng = np.random.default_rng(7)
        guess = quintic_trajectory(dyn, limits, 5.0)  # any motion: no need to be feasible
        w = tr.initial_point(guess) * (1 + 0.05 * rng.standard_normal(tr.layout.size))
        p = tr.parameters(limits, rng.uniform(0.0, 0.05, tr.N))
        lam = rng.standard_normal(sum(tr._ng))
        for key, args in (("jac_g", (w, p)), ("hess_lag", (w, p, 1.0, lam))):
            a, b = theirs[key], ours[key]
            out = a.n_out() - 1  # jac_g: (g, J); hess_lag: (H,)
            assert a.sparsity_out(out) == b.sparsity_out(out), (name, key)
            va, vb = (np.array(ca.DM(_output(f(*args), out)).nonzeros()) for f in (a, b))
            # the same expressions in another order: round-off of the largest entry
            scale = np.abs(va).max()
            assert np.abs(va - vb).max() <= 1e-12 * scale, (name, key)


def _output(result, k: int):
    return result[k] if isinstance(result, (tuple, list)) else result
