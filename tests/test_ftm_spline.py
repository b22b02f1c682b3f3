"""Tests for the thesis's method, spline + FTM (spctom_casadi.solvers.ftm.method), on the
SCORBOT line (Table 4.11) with a short multi-start, against the thesis's time and the Ipopt
transcription's; and its bad inputs."""

from dataclasses import replace

import numpy as np
import pytest

from spctom_casadi import Limits, load_limits
from spctom_casadi.errors import PlanningError, Status
from spctom_casadi.solvers.ftm.method import choose_knots, normalizers, solve_ftm
from spctom_casadi.solvers.pctom import solve_pctom
from spctom_casadi.solvers.transcription import solve_ipopt

LINE_KNOTS = [0.25, 0.49, 0.75]  # the thesis's knots on the line (section 4.3)
THESIS_LINE_MEDIUM = 0.735  # Table 4.11, 100 N m/s


SHORT = {"knots": LINE_KNOTS, "intervals": 100, "restarts": 1, "tol": 1e-3}


@pytest.fixture(scope="module")
def line_medium(pd_line):
    """A short multi-start on the thesis's SCORBOT grid (100 intervals): two starts and one
    restart, FTM tolerance 1e-3 (about 5 s)."""
    lines = []
    lim = load_limits("scorbot", "medium")
    traj = solve_ftm(pd_line, lim, starts=[0.5, 0.9], progress=lines.append, workers=1, **SHORT)
    return traj, lines


def test_a_run_does_not_depend_on_the_runs_before_it(line_medium, pd_line):
    """Each FTM run starts from no secant hint: the second start of the multi-start, run
    alone with its seed, gives its time exactly (it is what lets the runs go side by side)."""
    lim = load_limits("scorbot", "medium")
    alone = solve_ftm(pd_line, lim, starts=[0.9], seed=1, **(SHORT | {"restarts": 0}))
    assert alone.info.start_times == line_medium[0].info.start_times[1:]


def test_runs_side_by_side_give_the_serial_plan(line_medium, pd_line):
    """The starts, then the restarts, on two worker processes (finishing in any order): the
    same plan as in one process, to the last bit, and every motion computed counted."""
    traj = line_medium[0]
    lim = load_limits("scorbot", "medium")
    par = solve_ftm(pd_line, lim, starts=[0.5, 0.9], workers=2, **SHORT)
    assert par.motion_time == traj.motion_time and par.info.x == traj.info.x
    assert par.info.start_times == traj.info.start_times
    assert par.info.restart_times == traj.info.restart_times
    assert par.info.evaluations == traj.info.evaluations


def _default_workers_here() -> int:
    from spctom_casadi.solvers.ftm.method import default_ftm_workers

    return default_ftm_workers()


def test_default_workers_are_the_cores_but_one_inside_a_worker():
    """By default the runs use every core, except in a worker process (a batch or study
    task): there the siblings use the cores, and a nested pool would oversubscribe them."""
    from concurrent.futures import ProcessPoolExecutor

    from spctom_casadi.batch.engine import default_workers

    assert _default_workers_here() == default_workers()
    with ProcessPoolExecutor(1) as pool:
        assert pool.submit(_default_workers_here).result() == 1


def test_time_within_ten_percent_of_the_thesis(line_medium):
    # the brief's target; the full multi-start gives 0.753 (+2.4 %)
    assert line_medium[0].motion_time == pytest.approx(THESIS_LINE_MEDIUM, rel=0.10)


def test_not_faster_than_the_transcription(line_medium, pd_line):
    # Ipopt's time moves by 0.06 % from N = 100 to 800 and the FTM motion is certified to
    # 0.1 %: a spline faster than Ipopt by more than 0.2 % would be a bug
    t_ipopt = solve_ipopt(pd_line, load_limits("scorbot", "medium"), intervals=100).motion_time
    assert line_medium[0].motion_time >= t_ipopt * (1 - 2e-3)


def test_result_is_certified_and_reports_its_runs(line_medium):
    traj, lines = line_medium
    c = traj.check_result
    assert traj.method == "ftm" and c.max_torque_ratio <= 1.001 and c.max_jerk_ratio <= 1.001
    info = traj.info
    assert len(info.start_times) == 2 and len(info.restart_times) == 1
    assert min(info.start_times + info.restart_times) == pytest.approx(traj.motion_time, abs=1e-6)
    assert [s for s, _ in info.knots] == LINE_KNOTS and info.intervals == 100
    assert info.evaluations > 0 and info.solve_seconds > 0
    assert len(lines) == 3 and lines[0].startswith("ftm start 1/2")  # one line per run


def test_trajectory_is_the_spline(line_medium):
    traj = line_medium[0]
    info = traj.info
    # the knots (s, sd) lie on the trajectory's nodes (they are grid points of 0.01)
    for s, sd in info.knots:
        assert np.interp(s, traj.s, traj.sd) == pytest.approx(sd, rel=1e-9)
    # x is the knots divided by the PCTOM's sd there (3.6)
    ref = normalizers(
        solve_pctom(traj.dynamics, traj.limits.torque_only(), intervals=100),
        np.array(LINE_KNOTS),
        0.01,
    )
    assert np.allclose(np.array(info.x)[1:-1] * ref[1:-1], [v for _, v in info.knots])
    assert traj.sd[0] == 0 and traj.sd[-1] == 0 and np.all(traj.sd[1:-1] > 0)


def test_limits_without_jerk_are_rejected(pd_line):
    with pytest.raises(ValueError, match="jerk"):
        solve_ftm(pd_line, load_limits("scorbot", "medium").torque_only())


def test_torque_limits_below_gravity_are_infeasible(pd_line):
    weak = Limits.symmetric([0.5, 0.5, 0.5], [100, 100, 100])  # gravity needs more than 0.5
    with pytest.raises(PlanningError) as err:
        solve_ftm(pd_line, weak, knots=LINE_KNOTS, intervals=100)
    assert err.value.status == Status.INFEASIBLE


def test_no_feasible_spline_is_infeasible(pd_line):
    # jerk limits of 1e-9 N m/s: even x = 2^-20 moves too fast for them (dG/ds sd ~ 1e-5)
    tiny = load_limits("scorbot", "medium").scale_jerk(1e-11)
    with pytest.raises(PlanningError, match="no feasible spline") as err:
        solve_ftm(pd_line, tiny, knots=LINE_KNOTS, intervals=100)
    assert err.value.status == Status.INFEASIBLE


def test_pctom_without_switching_points_is_an_error(pd_line):
    pctom = solve_pctom(pd_line, load_limits("scorbot", "medium").torque_only(), intervals=100)
    assert len(choose_knots(pctom, "pctom+midpoints")) == 3  # one switch plus two midpoints
    bare = replace(pctom, info=replace(pctom.info, switching_points=[]))
    with pytest.raises(PlanningError, match="switching point") as err:
        choose_knots(bare, None)
    assert err.value.status == Status.ERROR
    with pytest.raises(ValueError, match="knots"):
        choose_knots(pctom, "every")


def test_between_node_excess_is_backed_off(pd_line, monkeypatch):
    """A constraint evaluation that under-reports by 1 % (as a coarse grid would, between its
    nodes) makes the FTM optimum break the dense check by ~1 %: the limits are backed off by
    the measured excess and the last start re-run, and the result is certified."""
    import spctom_casadi.solvers.ftm.method as fs

    class Optimistic(fs.SplineProblem):
        def constraints(self, x):
            return 1 - (1 - super().constraints(x)) * 0.99  # ratios reported 1 % low

    monkeypatch.setattr(fs, "SplineProblem", Optimistic)
    lines = []
    traj = fs.solve_ftm(
        pd_line,
        load_limits("scorbot", "medium"),
        knots=LINE_KNOTS,
        intervals=100,
        starts=[0.5, 0.9],
        restarts=0,
        tol=1e-3,
        progress=lines.append,
        workers=2,  # a subclass defined here cannot go to a worker: the runs stay here
    )
    assert traj.info.backoffs == 1 and any("backed off" in s for s in lines)
    # f(x) depends on where the mode's secant starts, within its tolerance: ~1e-7 s
    assert traj.info.backoff_runs[0]["time"] == pytest.approx(traj.motion_time, abs=1e-6)
    # the excess was ~1 / 0.99 - 1 = 1.0 %, so is the back-off (the FTM may stop short of it)
    assert 0.005 < traj.info.margin < 0.0125
    assert traj.check_result.max_torque_ratio <= 1.001 and traj.check_result.max_jerk_ratio <= 1.001
