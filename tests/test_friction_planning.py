"""Friction in the planning model (issue 8): Coulomb and viscous torques in the plan."""

import dataclasses

import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi.model.robot import Friction
from spctom_casadi.solvers.pctom import solve_pctom
from spctom_casadi.solvers.transcription import solve_ipopt


@pytest.fixture(scope="module")
def robot():
    return sc.load_robot("scorbot")


def test_transcription_plans_with_coulomb_and_viscous_friction(robot):
    path, limits = sc.load_path("line"), sc.load_limits("scorbot", "medium")
    plain = solve_ipopt(sc.PathDynamics(robot, path), limits, intervals=60)
    dyn = sc.PathDynamics(robot, path, plan_friction=True)
    traj = solve_ipopt(dyn, limits, intervals=60)
    assert traj.check(per_interval=16).ok
    # independent route: inverse dynamics plus the simulation's friction law (sign, not
    # sign(q')) along the plan's own q(t); equal wherever the joint moves (qd != 0)
    d = traj.dense()
    tau = np.array(
        [
            np.asarray(robot.inverse_dynamics(q, qd, qdd)).ravel()
            for q, qd, qdd in zip(d.q, d.qd, d.qdd, strict=True)
        ]
    )
    tau += robot.friction.torque(d.qd)
    moving = np.abs(d.qd) > 1e-9
    assert np.abs(tau - d.torque)[moving].max() <= 1e-9 * np.abs(tau).max()
    # 2 N m of Coulomb friction out of a 10 N m budget makes the motion slower
    assert traj.motion_time > 1.05 * plain.motion_time


def test_pctom_refuses_viscous_friction_but_takes_coulomb(robot):
    path, limits = sc.load_path("line"), sc.load_limits("scorbot")
    with pytest.raises(ValueError, match="viscous"):
        solve_pctom(sc.PathDynamics(robot, path, plan_friction=True), limits)
    coulomb = dataclasses.replace(robot, friction=Friction(np.full(3, 2.0), np.zeros(3)))
    plain = solve_pctom(sc.PathDynamics(robot, path), limits, intervals=400)
    traj = solve_pctom(sc.PathDynamics(coulomb, path, plan_friction=True), limits, intervals=400)
    assert traj.check().ok and traj.motion_time > plain.motion_time


def test_plan_friction_needs_friction_parameters():
    with pytest.raises(ValueError, match="no friction"):
        sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("parabolic"), plan_friction=True)
