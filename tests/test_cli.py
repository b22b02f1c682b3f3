"""The command line: reports, exports, exit codes."""

import json

from spctom_casadi.cli import main

REPORT_KEYS = {
    "robot",
    "path",
    "limits",
    "method",
    "status",
    "motion_time",
    "max_torque_ratio",
    "max_jerk_ratio",
    "solve_seconds",
}


def test_models_lists_the_builtins(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    assert "elbow" in out and "scorbot" in out and "circular" in out and "j20" in out


def test_solve_pctom_writes_report_and_controller_rate_csv(tmp_path, capsys):
    js, cs = tmp_path / "r.json", tmp_path / "r.csv"
    code = main(
        [
            "solve",
            "--method",
            "pctom",
            "--path",
            "line",
            "--json",
            str(js),
            "--csv",
            str(cs),
            "--rate",
            "200",
        ]
    )
    assert code == 0
    report = json.loads(js.read_text())
    assert set(report) >= REPORT_KEYS and report["switching_points"]
    assert report["status"] == "success" and report["max_torque_ratio"] <= 1.001
    rows = cs.read_text().splitlines()
    t = [float(r.split(",")[0]) for r in rows[1:]]
    # 200 Hz samples (5 ms apart) up to the final rest state
    assert abs(t[1] - t[0] - 0.005) < 1e-12 and abs(t[-1] - report["motion_time"]) < 1e-12
    assert "T = " in capsys.readouterr().out


def test_bad_input_exits_2(capsys):
    assert main(["solve", "--robot", "no_such_robot"]) == 2
    assert "unknown robot" in capsys.readouterr().err


def test_no_plan_exits_3(tmp_path, capsys):
    weak = tmp_path / "weak.toml"  # 20 N m cannot hold the elbow's shoulder against gravity
    weak.write_text("torque = [20, 20, 20]\n[jerk]\nmedium = [500, 500, 100]\n")
    js = tmp_path / "fail.json"
    code = main(["solve", "--method", "pctom", "--limits-file", str(weak), "--json", str(js)])
    assert code == 3
    assert json.loads(js.read_text())["status"] == "infeasible"
    assert "gravity" in capsys.readouterr().err


def test_coefficients_csv(tmp_path):
    f = tmp_path / "c.csv"
    assert main(["coefficients", "--path", "parabolic", "--points", "21", "--csv", str(f)]) == 0
    lines = f.read_text().splitlines()
    assert len(lines) == 22 and lines[0].startswith("s,q1")


def test_solve_writes_the_npz_that_trajectory_load_reads(tmp_path):
    # `spctom solve --npz` saves the plan's nodes; Trajectory.load re-attaches them to the
    # same dynamics and limits and certifies the same motion
    import spctom_casadi as sc
    from spctom_casadi.cli import main
    from spctom_casadi.trajectory import Trajectory

    target = tmp_path / "plan.npz"
    assert main(["solve", "--method", "pctom", "--npz", str(target)]) == 0
    dyn = sc.PathDynamics(sc.load_robot("elbow"), sc.load_path("parabolic"))
    limits = sc.load_limits("elbow", "medium").without_rates()
    back = Trajectory.load(target, dyn, limits).certified()
    assert back.method == "pctom" and abs(back.motion_time - 1.7153) < 1e-3  # README figure
