"""Compiled C of the NLP and the path coefficients (spctom_casadi.solvers.compiled, issue 13):
the same numbers as the CasADi virtual machine, the cache and its switches, and warm starts."""

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path as FsPath

import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi.solvers import compiled, intervals, nlp_derivatives, transcription
from spctom_casadi.solvers.quintic import stretch_to_limits
from spctom_casadi.solvers.transcription import SAME_OPTIMUM, Transcription

needs_cc = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh, empty user cache with compiled code allowed (conftest switches it off)."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv("SPCTOM_NO_COMPILE", raising=False)
    return tmp_path / "spctom_casadi"


@pytest.fixture(scope="module")
def problem():
    robot, path = sc.load_robot("elbow"), sc.load_path("parabolic")
    dyn = sc.PathDynamics(robot, path, compile=False)
    limits = sc.load_limits("elbow", "medium")
    return robot, path, dyn, limits, stretch_to_limits(dyn, limits)


@needs_cc
def test_compiled_nlp_gives_the_virtual_machines_answer(cache, problem):
    robot, path, dyn, limits, guess = problem
    vm = Transcription(dyn, 40, limits=limits, compile=False).solve(limits, guess)
    tr = Transcription(dyn, 40, limits=limits, compile=True)
    cc = tr.solve(limits, guess)
    assert (vm.info.nlp_code, cc.info.nlp_code) == ("virtual machine", "compiled")
    # the same expressions in C: only round-off, through where Ipopt stops, separates them
    assert cc.motion_time == pytest.approx(vm.motion_time, rel=SAME_OPTIMUM)
    assert len(list(cache.glob("*.so"))) == 1 and not list(cache.glob(".*.so"))
    # a new NLP of the same problem loads the library ("auto" compiles nothing new)
    again = Transcription(dyn, 40, limits=limits).solve(limits, guess)
    assert again.info.nlp_code == "compiled" and len(list(cache.glob("*.so"))) == 1


@needs_cc
def test_compiled_coefficients_match_the_virtual_machine(cache, problem):
    robot, path, dyn, _, _ = problem
    fast = sc.PathDynamics(robot, path, compile=True)
    assert (dyn.code, fast.code) == ("virtual machine", "compiled")
    s = np.linspace(0.0, 1.0, 301)
    a, b = dyn.evaluate(s), fast.evaluate(s)
    for name in ("q", "A", "B", "Cg", "a", "b", "c", "d", "dddq"):
        # C and the VM run the same operations in the same order: equal to round-off
        scale = np.max(np.abs(getattr(a, name))) + 1.0
        assert np.max(np.abs(getattr(a, name) - getattr(b, name))) <= 1e-12 * scale, name
    # and the stacked output is unpacked field by field as PathDynamics.function gives it
    ref = dyn.function(s=0.37)
    assert np.allclose(fast.at(0.37).B[0], np.asarray(ref["B"]).ravel(), rtol=1e-13, atol=0)


def test_the_switch_turns_compiled_code_off(cache, problem, monkeypatch):
    robot, path, dyn, limits, guess = problem
    monkeypatch.setenv("SPCTOM_NO_COMPILE", "1")
    tr = Transcription(dyn, 20, limits=limits, compile=True)
    assert tr.solve(limits, guess).info.nlp_code == "virtual machine"
    assert sc.PathDynamics(robot, path, compile=True).code == "virtual machine"
    assert not cache.exists()


def test_without_a_compiler_it_says_so_once_and_solves(cache, problem, monkeypatch):
    robot, path, dyn, limits, guess = problem
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(compiled.shutil, "which", lambda name: None)
    monkeypatch.setattr(compiled, "_warned", False)
    with pytest.warns(RuntimeWarning, match="no C compiler"):
        traj = Transcription(dyn, 20, limits=limits, compile=True).solve(limits, guess)
    assert traj.info.nlp_code == "virtual machine" and traj.check_result.ok
    with compiled.warnings.catch_warnings():
        compiled.warnings.simplefilter("error")  # a second time: silent
        sc.PathDynamics(robot, path, compile=True)


def test_the_key_follows_what_defines_the_code(problem):
    robot, path, dyn, limits, _ = problem
    f = dyn._numeric
    other = sc.PathDynamics(robot, sc.load_path("circular"), compile=False)._numeric
    k = compiled.library_key("x", f)
    assert k == compiled.library_key("x", f)
    assert k != compiled.library_key("y", f)  # e.g. another N or limit kinds
    assert k != compiled.library_key("x", other)  # another path, same description


def test_the_nlp_key_follows_the_path_data_not_only_its_name(cache, problem):
    # The NLP's key hashes the coefficient data instead of the serialized interval Function
    # (so that a cached library loads without building the CasADi graph): two paths of one
    # name, robot and grid must still get two libraries, and the same path the same one.
    robot, path, _, limits, _ = problem

    def key(position) -> str:
        dyn = sc.PathDynamics(robot, sc.Path("same", position), compile=False)
        return Transcription(dyn, 20, limits=limits)._source.key

    assert key(path.position) == key(path.position)
    assert key(path.position) != key(lambda s: 0.99 * path.position(s))


@pytest.mark.parametrize(
    "option, forms", [("control", ("linear", "constant")), ("between", ("vertex", "samples"))]
)
def test_the_nlp_key_follows_the_nlp_s_forms(cache, problem, option, forms):
    # the linear and the constant pseudo-jerk, the vertex rows and the plain samples between
    # the check points are different NLPs: two libraries each (the first form the default)
    _, _, dyn, limits, _ = problem
    keys = {f: Transcription(dyn, 20, limits=limits, **{option: f})._source.key for f in forms}
    assert None not in keys.values() and keys[forms[0]] != keys[forms[1]]
    assert Transcription(dyn, 20, limits=limits)._source.key == keys[forms[0]]


@pytest.mark.parametrize("module", [transcription, intervals, nlp_derivatives])
def test_the_nlp_key_follows_every_module_that_writes_the_nlp(cache, problem, monkeypatch, module):
    # The generated C comes from the transcription, its interval expressions and its
    # derivative assembly: an edit to any of them must give a new library (a stale one, with
    # the derivative Functions of the old code, once failed to load under new names).
    _, _, dyn, limits, _ = problem
    before = Transcription(dyn, 20, limits=limits)._source.key
    source = FsPath(module.__file__).read_bytes()
    real = FsPath.read_bytes
    edited = lambda self: source + b"# edit" if self == FsPath(module.__file__) else real(self)  # noqa: E731
    monkeypatch.setattr(FsPath, "read_bytes", edited)
    transcription._source_hash.cache_clear()
    try:
        assert Transcription(dyn, 20, limits=limits)._source.key != before
    finally:
        monkeypatch.undo()
        transcription._source_hash.cache_clear()


def test_bad_mode_is_refused(problem):
    _, _, dyn, limits, _ = problem
    with pytest.raises(ValueError, match="compile must be"):
        Transcription(dyn, 20, limits=limits, compile="yes")


def test_warm_replan_with_the_same_limits_takes_a_handful_of_iterations(problem):
    # Issue 13's target (<= 5 Ipopt iterations); a cold start from the quintic takes ~25 and
    # a re-solve without the stored multipliers took 60 (the measurement).
    _, _, dyn, limits, guess = problem
    tr = Transcription(dyn, 200, limits=limits)
    first = tr.solve(limits, guess)
    assert first.info.backoffs == 0  # else the re-plan repeats the back-off too
    again = tr.solve(limits)
    assert again.info.ipopt_iterations <= 5
    # the same optimum, to Ipopt's tol (SAME_OPTIMUM)
    assert again.motion_time == pytest.approx(first.motion_time, rel=SAME_OPTIMUM)
    # with other jerk limits the warm start reaches the cold start's optimum
    high = limits.scale_jerk(1.2)
    warm = tr.solve(high)
    cold = Transcription(dyn, 200, limits=limits).solve(high, guess)
    assert warm.motion_time == pytest.approx(cold.motion_time, rel=SAME_OPTIMUM)


@needs_cc
def test_two_processes_building_the_same_library_at_once(cache):
    # both compile now into one cache: each writes a temporary file and renames it into
    # place, so both load a whole library and no temporary file is left behind
    code = (
        "import spctom_casadi as sc; "
        "d = sc.PathDynamics(sc.load_robot('elbow'), sc.load_path('parabolic'), compile=True); "
        "print(d.code, d.at(0.5).A[0, 0])"
    )
    env = os.environ | {"XDG_CACHE_HOME": str(cache.parent)}
    env.pop("SPCTOM_NO_COMPILE", None)
    jobs = [
        subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outs = [job.communicate(timeout=300)[0].split() for job in jobs]
    assert [job.returncode for job in jobs] == [0, 0]
    assert [o[0] for o in outs] == ["compiled", "compiled"] and outs[0][1] == outs[1][1]
    assert len(list(cache.glob("*.so"))) == 1 and not list(cache.glob(".*"))


@needs_cc
def test_auto_compiles_what_is_used_twice_in_the_background(cache, problem, monkeypatch):
    robot, path, _, limits, guess = problem
    builds = []

    def spy(functions, key, background):
        builds.append(background)
        return build(functions, key, background)

    build = compiled.build_library
    monkeypatch.setattr(compiled, "build_library", spy)
    first = sc.PathDynamics(robot, path)  # "auto": nothing cached, the VM now
    assert first.code == "virtual machine" and builds == []  # a one-off: no gcc
    again = sc.PathDynamics(robot, path)  # seen before: the VM now, gcc in the background
    assert again.code == "virtual machine" and builds == [True]
    deadline = time.monotonic() + 300  # a detached gcc on a loaded 2-core machine
    while not list(cache.glob("dyn_*.so")) and time.monotonic() < deadline:
        time.sleep(0.5)
    second = sc.PathDynamics(robot, path)
    assert second.code == "compiled"
    s = np.linspace(0.0, 1.0, 101)
    assert np.allclose(first.evaluate(s).c, second.evaluate(s).c, rtol=1e-12, atol=1e-12)
    assert not list(cache.glob(".*.so"))  # no temporary file left
