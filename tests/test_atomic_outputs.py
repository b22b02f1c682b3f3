"""Outputs are atomic (issue 12): a file is absent, the previous version or complete; the
outputs of a run appear together after it succeeded; a failing run leaves none of its names
behind except, on exit 3, the failure report it was asked for."""

from __future__ import annotations

import json

import pytest

from spctom_casadi.atomic import StagedOutputs, atomic_write
from spctom_casadi.cli import main

PCTOM = ["solve", "--method", "pctom", "--grid", "100"]


class Boom(RuntimeError):
    pass


def test_atomic_write_keeps_the_old_file_when_the_writer_fails(tmp_path):
    f = tmp_path / "plan.csv"
    f.write_text("old, complete\n")
    with pytest.raises(Boom), atomic_write(f) as fh:
        fh.write("new, half")
        raise Boom
    assert f.read_text() == "old, complete\n" and list(tmp_path.iterdir()) == [f]


def test_atomic_write_replaces_only_when_complete(tmp_path):
    f = tmp_path / "plan.csv"
    with atomic_write(f) as fh:
        fh.write("a")
        assert not f.exists()  # nothing under the name until the file is complete
    assert f.read_text() == "a" and list(tmp_path.iterdir()) == [f]


def test_staged_outputs_publish_together_or_not_at_all(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.csv"
    a.write_text("stale")
    with pytest.raises(Boom), StagedOutputs([a, b]) as out:
        out.temporary(a).write_text("new a")
        raise Boom  # b was never written: a must not be published alone
    assert list(tmp_path.iterdir()) == []  # not the new a, and not the stale one either
    with StagedOutputs([a, b]) as out:
        out.temporary(a).write_text("A")
        out.temporary(b).write_text("B")
        assert not a.exists() and not b.exists()
    assert a.read_text() == "A" and b.read_text() == "B" and len(list(tmp_path.iterdir())) == 2


@pytest.fixture
def stale(tmp_path):
    paths = {
        k: tmp_path / f"plan.{e}" for k, e in (("json", "json"), ("csv", "csv"), ("plot", "png"))
    }
    for p in paths.values():
        p.write_text("an earlier run's output")
    return paths


def _args(paths) -> list[str]:
    return [a for k, p in paths.items() for a in (f"--{k}", str(p))]


def test_a_failing_write_publishes_none_of_the_run(stale, monkeypatch, capsys):
    """The figure fails after the JSON and CSV are written: neither appears, the stale ones go."""
    from spctom_casadi.analysis import plots

    def broken(fig, path, fmt=None):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plots, "save", broken)
    assert main([*PCTOM, *_args(stale)]) == 2
    assert "No space left on device" in capsys.readouterr().err
    folder = stale["json"].parent
    assert list(folder.iterdir()) == []


def test_success_writes_every_output(stale, capsys):
    assert main([*PCTOM, *_args(stale), "--rate", "100"]) == 0
    assert json.loads(stale["json"].read_text())["status"] == "success"
    assert stale["csv"].read_text().startswith("t,s,sd")
    assert stale["plot"].read_bytes()[:4] == b"\x89PNG"
    assert len(list(stale["json"].parent.iterdir())) == 3  # no temporary file left


def test_no_plan_writes_the_failure_report_and_removes_the_rest(stale, tmp_path, capsys):
    weak = tmp_path / "weak.toml"  # 20 N m cannot hold the elbow's shoulder against gravity
    weak.write_text("torque = [20, 20, 20]\n[jerk]\nmedium = [500, 500, 100]\n")
    assert main([*PCTOM, "--limits-file", str(weak), *_args(stale)]) == 3
    assert json.loads(stale["json"].read_text())["status"] == "infeasible"
    assert not stale["csv"].exists() and not stale["plot"].exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json", "weak.toml"]
