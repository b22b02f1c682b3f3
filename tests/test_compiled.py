"""Compiled C of the NLP and the path coefficients (spctom_casadi.solvers.compiled, issue 13):
the same numbers as the CasADi virtual machine, the cache and its switches, and warm starts."""

import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path as FsPath

import casadi as ca
import numpy as np
import pytest

import spctom_casadi as sc
from spctom_casadi.model.joint_path import JointPath, waypoint_path
from spctom_casadi.problem.dynamics import FIELDS
from spctom_casadi.solvers import compiled, intervals, nlp_derivatives, pieces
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
    f = dyn.function  # a Function that holds a path's data
    other = sc.PathDynamics(robot, sc.load_path("circular"), compile=False).function
    k = compiled.library_key("x", f)
    assert k == compiled.library_key("x", f)
    assert k != compiled.library_key("y", f)  # e.g. another N or limit kinds
    assert k != compiled.library_key("x", other)  # another path, same description


def test_one_library_of_nlp_pieces_serves_every_path_and_grid_of_a_shape(cache, problem):
    # The NLP's compiled code holds neither the path nor N (solvers/pieces.py): the elbow's
    # parabolic and circular paths under the same limit kinds are one shape, one key, at
    # any grid; the path reaches the code as its coefficient table.
    robot, path, dyn, limits, _ = problem
    circular = sc.PathDynamics(robot, sc.load_path("circular"), compile=False)
    keys = {
        Transcription(d, N, limits=limits, compile=False)._source.key
        for d in (dyn, circular)
        for N in (20, 60)
    }
    assert len(keys) == 1


@needs_cc
def test_a_new_path_plans_compiled_from_its_first_run(cache, problem):
    # The pieces compiled for one path (compile=True), a path never planned before loads
    # them ("auto") and gets the virtual machine's answer; no second library is written.
    robot, path, dyn, limits, guess = problem
    Transcription(dyn, 40, limits=limits, compile=True)
    circular = sc.PathDynamics(robot, sc.load_path("circular"), compile=False)
    start = stretch_to_limits(circular, limits)
    new = Transcription(circular, 40, limits=limits).solve(limits, start)
    vm = Transcription(circular, 40, limits=limits, compile=False).solve(limits, start)
    assert (new.info.nlp_code, vm.info.nlp_code) == ("compiled", "virtual machine")
    # the same NLP in C: only round-off, through where Ipopt stops, separates them
    assert new.motion_time == pytest.approx(vm.motion_time, rel=SAME_OPTIMUM)
    assert len(list(cache.glob("pieces_*.so"))) == 1


@needs_cc
def test_nlps_of_two_paths_alive_at_once_read_their_own_tables(cache, problem):
    # Each NLP's coefficient table sits in its own slot of the shared library: solves of two
    # paths, interleaved, give each path's own optimum (a shared slot would plan one path
    # on the other's coefficients).
    robot, path, dyn, limits, guess = problem
    circular = sc.PathDynamics(robot, sc.load_path("circular"), compile=False)
    start = stretch_to_limits(circular, limits)
    a = Transcription(dyn, 30, limits=limits, compile=True)
    b = Transcription(circular, 30, limits=limits, compile=True)
    first_a, first_b, again_a = a.solve(limits, guess), b.solve(limits, start), a.solve(limits)
    ref_b = Transcription(circular, 30, limits=limits, compile=False).solve(limits, start)
    assert first_b.motion_time == pytest.approx(ref_b.motion_time, rel=SAME_OPTIMUM)
    assert again_a.motion_time == pytest.approx(first_a.motion_time, rel=SAME_OPTIMUM)
    assert abs(first_a.motion_time / first_b.motion_time - 1) > 0.05  # two distinct paths


@pytest.mark.parametrize(
    "option, forms", [("control", ("linear", "constant")), ("between", ("vertex", "samples"))]
)
def test_the_nlp_key_follows_the_nlp_s_forms(cache, problem, option, forms):
    # the linear and the constant pseudo-jerk, the vertex rows and the plain samples between
    # the check points are different NLPs: two libraries each (the first form the default)
    _, _, dyn, limits, _ = problem

    def key(**form) -> str:  # the key is known without compiling anything
        return Transcription(dyn, 20, limits=limits, compile=False, **form)._source.key

    keys = {f: key(**{option: f}) for f in forms}
    assert None not in keys.values() and keys[forms[0]] != keys[forms[1]]
    assert key() == keys[forms[0]]


@pytest.mark.parametrize("module", [pieces, intervals, nlp_derivatives])
def test_the_nlp_key_follows_every_module_that_writes_the_nlp(cache, problem, monkeypatch, module):
    # The generated C comes from the interval expressions, their derivative assembly and the
    # pieces' own C (the coefficient lookup): an edit to any of them must give a new library
    # (a stale one, with the derivative Functions of the old code, once failed to load under
    # new names).
    _, _, dyn, limits, _ = problem
    before = Transcription(dyn, 20, limits=limits, compile=False)._source.key
    source = FsPath(module.__file__).read_bytes()
    real = FsPath.read_bytes
    edited = lambda self: source + b"# edit" if self == FsPath(module.__file__) else real(self)  # noqa: E731
    monkeypatch.setattr(FsPath, "read_bytes", edited)
    pieces._source_hash.cache_clear()
    try:
        assert Transcription(dyn, 20, limits=limits, compile=False)._source.key != before
    finally:
        monkeypatch.undo()
        pieces._source_hash.cache_clear()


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
    # the robot stage and the (Cartesian) path stage: a library each
    assert sorted(p.name.split("_")[0] for p in cache.glob("*.so")) == ["path", "robot"]
    assert not list(cache.glob(".*"))


@needs_cc
def test_auto_compiles_the_robot_on_its_first_use_in_the_background(cache, problem, monkeypatch):
    # the robot stage's library serves every path of the robot: worth gcc at the first use
    robot, path, _, _, _ = problem
    builds = []

    def spy(functions, key, background, **source):
        if key.startswith("robot_"):  # (the path stage: compiled at its second use)
            builds.append(background)
        return build(functions, key, background, **source)

    build = compiled.build_library
    monkeypatch.setattr(compiled, "build_library", spy)
    first = sc.PathDynamics(robot, path)  # "auto": nothing cached, the VM now, gcc started
    assert first.code == "virtual machine" and builds == [True]
    again = sc.PathDynamics(robot, path)  # compiling (or done): not started a second time
    assert builds == [True]
    deadline = time.monotonic() + 300  # a detached gcc on a loaded 2-core machine
    while not list(cache.glob("robot_*.so")) and time.monotonic() < deadline:
        time.sleep(0.5)
    other = sc.PathDynamics(robot, sc.load_path("circular"))  # another path, same robot
    assert other.code == "compiled" and builds == [True]
    s = np.linspace(0.0, 1.0, 101)
    assert np.allclose(first.evaluate(s).c, again.evaluate(s).c, rtol=1e-12, atol=1e-12)
    assert len(list(cache.glob("robot_*.so"))) == 1 and not list(cache.glob(".*.so"))


@needs_cc
def test_one_library_serves_every_path_of_a_robot(cache):
    # The compiled robot stage holds no path data: two waypoint paths of one arm load one
    # library, and its numbers are the virtual machine's.
    robot = sc.load_robot(FsPath(__file__).parent / "data" / "ur5.urdf")
    rng = np.random.default_rng(13)
    s = np.linspace(0.0, 1.0, 1001)
    for k in range(2):
        path = waypoint_path(f"random_{k}", rng.uniform(-2.5, 2.5, (4, robot.n)))
        vm = sc.PathDynamics(robot, path, compile=False, check_position_limits=False)
        fast = sc.PathDynamics(robot, path, compile=True, check_position_limits=False)
        assert (vm.code, fast.code) == ("virtual machine", "compiled")
        a, b = vm.evaluate(s), fast.evaluate(s)
        for name in (*FIELDS, "dr", "ddr"):
            # the same operations in C, but for a multiply and an add that gcc may fuse (one
            # rounding less, ~1e-16 relative): 1e-12 of each field's largest value
            scale = np.max(np.abs(getattr(a, name)))
            assert np.max(np.abs(getattr(a, name) - getattr(b, name))) <= 1e-12 * scale, name
        libraries = sorted(p.name for p in cache.glob("*.so"))
        assert len(libraries) == 1 and libraries[0].startswith("robot_ur5_"), libraries
    assert np.max(np.abs(a.A)) > 0.1  # real coefficients compared


@needs_cc
def test_the_compiled_lookup_reads_the_splines_numbers(cache, problem):
    # The C lookup of the NLP pieces against the virtual machine's (the CasADi B-spline
    # differentiated by AD), at the points Ipopt visits: inside, at the knots, at both ends
    # (where the clamp's derivative is 1/2) and outside (clamped: slope and curvature zero).
    _, _, dyn, limits, _ = problem
    vm = Transcription(dyn, 20, limits=limits, compile=False)
    cc = Transcription(dyn, 20, limits=limits, compile=True)
    assert (vm._pieces.code, cc._pieces.code) == ("virtual machine", "compiled")
    s = np.r_[0.0, 1.0, -0.01, 1.02, 0.5, 1e-3 * np.arange(7), np.linspace(0.01, 0.99, 41)]
    row = ca.DM(s).T
    a = np.array(vm._assembly.lookup(row, vm._table))
    b = np.array(cc._assembly.lookup(row, cc._table))
    assert a.shape == b.shape == (3 * len(vm._shape.live), s.size)
    # the same cubic pieces, once from B-spline nodes and once from their table: round-off
    # of each output's largest value over the grid
    scale = np.abs(a).max(axis=1, keepdims=True) + 1e-300
    assert np.all(np.abs(a - b) <= 1e-10 * scale)
    assert np.all(b[len(vm._shape.live) :, 2:4] == 0.0)  # outside: no slope, no curvature


def test_a_straight_line_and_a_curve_are_one_shape(problem):
    # On a straight joint line q'' = q''' = 0, so some row coefficients vanish on that path;
    # they are live by construction all the same (transcription.live_outputs), so the line
    # plans on the pieces compiled for any other path of the robot.
    from spctom_casadi.retime import kinematic_limits, kinematic_robot

    robot, limits = kinematic_robot(3), kinematic_limits(3, 2.0, 5.0, 50.0)
    line = JointPath("line", lambda s: s * ca.DM([1.0, -0.5, 0.25]))  # q'' = 0 exactly
    curve = waypoint_path("curve", [[0, 0, 0], [0.5, 0.3, -0.2], [1.0, -0.5, 0.25]])
    keys = {
        Transcription(sc.PathDynamics(robot, p), 20, limits=limits, compile=False)._source.key
        for p in (line, curve)
    }
    assert len(keys) == 1


@needs_cc
def test_spctom_compile_builds_what_a_new_path_runs_on(cache, problem):
    from spctom_casadi.cli import main

    robot, _, _, limits, _ = problem
    assert main(["compile", "--robot", "elbow", "--path", "parabolic"]) == 0
    names = sorted(p.name.split("-")[0] for p in cache.glob("*.so"))
    # the robot, its shape's NLP pieces, and the given (Cartesian) path's own stage
    assert [n.split("_")[0] for n in names] == ["path", "pieces", "robot"], names
    circular = sc.PathDynamics(robot, sc.load_path("circular"))  # "auto": loads them
    plan = Transcription(circular, 30, limits=limits).solve(
        limits, stretch_to_limits(circular, limits)
    )
    assert (circular.code, plan.info.nlp_code) == ("compiled", "compiled")
    assert main(["compile", "--retime", "4", "--velocity"]) == 0
    assert len(list(cache.glob("*.so"))) == 5  # a spline's path stage is numpy: not compiled


def test_spctom_compile_without_compiled_code_says_so(cache, monkeypatch, capsys):
    from spctom_casadi.cli import main

    monkeypatch.setenv("SPCTOM_NO_COMPILE", "1")
    assert main(["compile"]) == 2
    assert "nothing to compile" in capsys.readouterr().err


@needs_cc
def test_auto_starts_the_pieces_compile_at_a_shapes_first_use(cache, problem, monkeypatch):
    # The NLP pieces serve every path of a shape: worth gcc at the first use ("auto"), in the
    # background (that plan runs on the virtual machine), started once per process.
    robot, path, dyn, limits, guess = problem
    builds = []

    def spy(functions, key, background, **source):
        if key.startswith("pieces_"):
            builds.append(background)
        return build(functions, key, background, **source)

    build = compiled.build_library
    monkeypatch.setattr(compiled, "build_library", spy)
    first = Transcription(dyn, 20, limits=limits)
    assert first._pieces.code == "virtual machine" and builds == [True]
    Transcription(dyn, 30, limits=limits)  # compiling (or done): not started again
    assert builds == [True]
    deadline = time.monotonic() + 300  # a detached gcc on a loaded 2-core machine
    while not list(cache.glob("pieces_*.so")) and time.monotonic() < deadline:
        time.sleep(0.5)
    circular = sc.PathDynamics(robot, sc.load_path("circular"), compile=False)
    a = Transcription(circular, 20, limits=limits)
    b = Transcription(dyn, 20, limits=limits)
    assert (a._pieces.code, b._pieces.code) == ("compiled", "compiled")
    # the graph holds no path data: one per library and N, shared by both paths' NLPs
    assert a._graph is b._graph and a._table != b._table


@needs_cc
def test_a_damaged_library_is_compiled_again_not_loaded(cache, problem):
    # A truncated library in the cache once crashed every later run of its model with a bus
    # error; its checksum is checked before it is loaded: a run warns, plans on the virtual
    # machine, and the library is compiled again. In a new process, so that a regression
    # crashes that process, not the test suite.
    _, _, dyn, limits, guess = problem
    Transcription(dyn, 20, limits=limits, compile=True)
    (library,) = cache.glob("pieces_*.so")
    # a new file in its place (this process has the old one mapped: truncating that inode
    # would crash this process, as it crashed the runs that loaded it)
    damaged = library.with_name("damaged")
    damaged.write_bytes(library.read_bytes()[:4096])
    os.replace(damaged, library)
    code = (
        "import spctom_casadi as sc\n"
        "from spctom_casadi.solvers.transcription import Transcription\n"
        "d = sc.PathDynamics(sc.load_robot('elbow'), sc.load_path('parabolic'), compile=False)\n"
        "L = sc.load_limits('elbow', 'medium')\n"
        "tr = Transcription(d, 20, limits=L)\n"
        "print(tr._pieces.code, tr.solve(L, sc.solvers.solve('quintic', d, L)).motion_time)\n"
    )
    env = os.environ | {"XDG_CACHE_HOME": str(cache.parent)}
    env.pop("SPCTOM_NO_COMPILE", None)
    run = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith("virtual machine") and "is damaged" in run.stderr
    deadline = time.monotonic() + 300  # compiled again in the background
    while not list(cache.glob("pieces_*.so")) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert Transcription(dyn, 20, limits=limits)._pieces.code == "compiled"


def test_a_table_slot_released_while_its_lock_is_held_does_not_wait_for_itself(monkeypatch):
    """A slot is released by a weakref finalizer, which the garbage collector may run at any
    allocation, also in the thread inside TableSlot's locked block: the release must then
    go through (a re-entrant lock), not wait for the lock its own thread holds (a benchmark
    hung so). The lock is swapped for a fresh one of its kind, so that a release that does
    wait leaves no held lock behind for the other tests; 10 s is far beyond the
    microseconds a release takes."""
    reentrant = isinstance(pieces.TableSlot._lock, type(threading.RLock()))
    fresh = threading.RLock() if reentrant else threading.Lock()
    monkeypatch.setattr(pieces.TableSlot, "_lock", fresh)
    calls = []
    slot = pieces.TableSlot(lambda *args: calls.append(args), "no-library", np.zeros((4, 2)))
    done = []

    def release_under_the_lock():
        with pieces.TableSlot._lock:
            slot._release()  # what the collector would run here
        done.append(True)

    worker = threading.Thread(target=release_under_the_lock, daemon=True)
    worker.start()
    worker.join(timeout=10.0)
    assert done, "the release waited for the lock its own thread holds"
    assert calls[-1] == (slot.slot, 0.0, 0)  # the slot emptied in the library
    assert slot.slot not in pieces.TableSlot._used["no-library"]
