"""The study cache (issue 12): keyed on the model files' contents and the package version,
every loaded plan re-certified, a bad entry recomputed with a warning naming it."""

from __future__ import annotations

import importlib.util
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

if importlib.util.find_spec("spctom_casadi") is None:  # running from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spctom_casadi.studies import common  # noqa: E402

from spctom_casadi.trajectory import Trajectory  # noqa: E402

ARGS = ("pctom", "parabolic", None)  # the torque-only PCTOM: 0.1 s on a 200-interval grid
OPTIONS = {"intervals": 200}


@pytest.fixture
def ctx(tmp_path):
    return common.StudyContext(tmp_path)


def _entries(ctx) -> list[Path]:
    return sorted((ctx.out / "cache").glob("*.npz"))


@pytest.fixture
def cached(ctx):
    """A first solve and its one cache entry."""
    first = ctx.solve(*ARGS, **OPTIONS)
    assert isinstance(first, Trajectory) and len(_entries(ctx)) == 1
    return first, _entries(ctx)[0]


def _tamper(entry: Path, drop: str | None = None, **changes) -> None:
    """Rewrite a cache entry with arrays changed (or one dropped)."""
    z = dict(np.load(entry)) | changes
    z.pop(drop, None)
    with open(entry, "wb") as fh:
        np.savez(fh, **z)


BAD_ENTRIES = {
    "truncated": lambda e: e.write_bytes(e.read_bytes()[: e.stat().st_size // 2]),
    "empty": lambda e: e.write_bytes(b""),
    "garbage": lambda e: e.write_bytes(b"not a zip file at all" * 10),
    "missing-array": lambda e: _tamper(e, drop="sdd"),
    "bad-status": lambda e: _tamper(e, status=np.array("bogus")),
    "wrong-shapes": lambda e: _tamper(e, sdd=np.zeros(3)),
    # the plan 2x faster: torques ~4x over the limits, still a readable file
    "time-halved": lambda e: _tamper(e, t=0.5 * np.load(e)["t"], sd=2 * np.load(e)["sd"]),
    "torque-over": lambda e: _tamper(e, sd=1.3 * np.load(e)["sd"]),
}


@pytest.mark.parametrize("fault", BAD_ENTRIES, ids=list(BAD_ENTRIES))
def test_a_bad_entry_is_recomputed_with_a_warning(fault, ctx, cached, capsys):
    first, entry = cached
    BAD_ENTRIES[fault](entry)
    capsys.readouterr()
    again = ctx.solve(*ARGS, **OPTIONS)
    err = capsys.readouterr().err
    assert "warning: cache" in err and entry.name in err and "solving again" in err, err
    assert "Traceback" not in err
    # recomputed, not the tampered plan: the same deterministic PCTOM, certified
    assert isinstance(again, Trajectory) and again.check_result.ok
    assert again.motion_time == pytest.approx(first.motion_time, rel=1e-12)
    # the entry is sound again: the next solve is a silent cache hit
    assert ctx.solve(*ARGS, **OPTIONS).motion_time == pytest.approx(first.motion_time, rel=1e-12)
    assert "warning" not in capsys.readouterr().err


def test_a_sound_entry_is_reused_and_recertified(ctx, cached, capsys):
    first, _ = cached
    capsys.readouterr()
    again = ctx.solve(*ARGS, **OPTIONS)
    assert "solving" not in capsys.readouterr().err  # a hit: no solve
    assert again.check_result is not None and again.check_result.ok  # checked on load
    assert again.motion_time == first.motion_time


def test_the_key_covers_the_model_files(ctx, cached, tmp_path, monkeypatch):
    """A changed robot, path or limits file is a new problem: a new entry, whatever its name."""
    copies = {}
    for kind in ("robots", "paths", "limits"):
        name = common.ROBOT_OF["parabolic"] if kind != "paths" else "parabolic"
        src = common.model_file(kind, name)
        copies[kind] = tmp_path / kind / src.name
        copies[kind].parent.mkdir()
        shutil.copy(src, copies[kind])
    monkeypatch.setattr(common, "model_file", lambda kind, name: copies[kind])
    ctx.solve(*ARGS, **OPTIONS)
    assert len(_entries(ctx)) == 1  # the same contents: the same key
    for n, kind in enumerate(("robots", "paths", "limits"), start=2):
        copies[kind].write_text(copies[kind].read_text() + "\n# edited\n")
        ctx.solve(*ARGS, **OPTIONS)
        assert len(_entries(ctx)) == n, kind


def test_the_key_covers_the_package_version(ctx, cached, monkeypatch):
    monkeypatch.setattr(common, "__version__", "99.0")
    ctx.solve(*ARGS, **OPTIONS)
    assert len(_entries(ctx)) == 2


def test_a_failure_is_cached_too(ctx, capsys):
    """A solve that fails (here: a PCTOM asked to be faster than it can be) is not solved a
    second time: the study reading a failed part gets the same error from the cache."""
    first = ctx.solve(*ARGS, **OPTIONS, max_time=0.01)
    assert isinstance(first, common.PlanningError)
    assert "solving" in capsys.readouterr().err
    again = ctx.solve(*ARGS, **OPTIONS, max_time=0.01)
    assert "solving" not in capsys.readouterr().err
    assert isinstance(again, common.PlanningError)
    assert (again.status, again.message) == (first.status, first.message)
    assert not _entries(ctx)  # no plan was stored for it
