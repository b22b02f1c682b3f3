"""Ctrl-C during every solver (issue 12): the ``spctom`` process, sent SIGINT while the solver
runs, exits 130 saying it was interrupted, without a traceback, and leaves no output: the
stale outputs of an earlier run under the same names are removed and no temporary file stays.

Each run is a real subprocess. So that the signal lands inside the solver however fast it is,
the child announces the solver's start on stderr and then runs it again and again (a
PCTOM takes 0.1 s); the test sends SIGINT a moment after the announcement.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

CHILD = r"""
import sys
from spctom_casadi import cli, solvers
from spctom_casadi.solvers.transcription import Transcription

def announced(owner, name):
    real = getattr(owner, name)
    def run(*args, **kwargs):
        print("SOLVER STARTED", file=sys.stderr, flush=True)
        while True:  # the solver again and again: Ctrl-C must land inside it
            real(*args, **kwargs)
    setattr(owner, name, run)

# Ipopt itself for the transcription (its initial guess is a quintic); the dispatch otherwise
announced(*((Transcription, "solve") if "ipopt" in sys.argv else (solvers, "solve")))
sys.exit(cli.main(sys.argv[1:]))
"""

# (method, extra options, seconds between the announcement and SIGINT)
SOLVERS = [
    ("pctom", ["--grid", "2000"], 0.3),
    ("quintic", [], 0.3),
    ("ipopt", ["--intervals", "400"], 0.5),
    ("ftm", [], 2.0),
]


# SIGTERM ends a run as Ctrl-C does, with its own status (the PCTOM: Python's loop; Ipopt:
# inside the C solver)
SIGNALS = [(s, signal.SIGINT, 130, "interrupted") for s in SOLVERS] + [
    (s, signal.SIGTERM, 143, "terminated") for s in SOLVERS if s[0] in ("pctom", "ipopt")
]


@pytest.mark.parametrize(
    "solver, sig, status, said", SIGNALS, ids=[f"{s[0][0]}-{s[1].name}" for s in SIGNALS]
)
def test_a_signal_during_the_solver_ends_the_run_and_writes_nothing(
    solver, sig, status, said, tmp_path
):
    method, options, delay = solver
    stale = [tmp_path / name for name in ("plan.json", "plan.csv", "plan.png")]
    for f in stale:
        f.write_text("an earlier run's output")
    outputs = ["--json", str(stale[0]), "--csv", str(stale[1]), "--plot", str(stale[2])]
    argv = [sys.executable, "-c", CHILD, "solve", "--method", method, *options, *outputs]
    child = subprocess.Popen(argv, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        seen = []
        for line in child.stderr:  # up to the announcement (imports and the model take ~1 s)
            seen.append(line)
            if "SOLVER STARTED" in line:
                break
        assert child.poll() is None, "".join(seen)
        time.sleep(delay)
        sent = time.perf_counter()
        child.send_signal(sig)
        # generous: a swallowed Ctrl-C (the FTM's before issue 12) ran on and exited 0
        out, err = child.communicate(timeout=120)
    finally:
        child.kill()  # a child that swallowed the signal must not outlive the test
    print(f"{method}: exit {child.returncode} {time.perf_counter() - sent:.2f} s after {sig.name}")
    err = "".join(seen) + err
    assert child.returncode == status, err
    assert said in err and "Traceback" not in err, err
    assert not any(f.exists() for f in stale), "a stale output survived the interrupted run"
    assert sorted(p.name for p in tmp_path.iterdir()) == [], list(tmp_path.iterdir())


def test_a_signal_swallowed_by_c_code_still_ends_the_run_with_nothing_written(
    tmp_path, monkeypatch
):
    # Ctrl-C during CasADi's symbolic build of a large model (a 50-joint retime) was taken
    # by C code: the run went on and exited 0 with its outputs. The handler's flag is
    # checked when the command returns: exit 130, its outputs removed.
    from spctom_casadi import cli

    target = tmp_path / "plan.json"

    def swallowed(args):
        target.write_text("written after the signal")
        cli._SIGINT["received"], cli._SIGINT["signal"] = True, signal.SIGINT
        return 0

    monkeypatch.setitem(cli.COMMANDS, "solve", swallowed)
    assert cli.main(["solve", "--json", str(target)]) == 130
    assert not target.exists()


def test_an_interrupted_batch_says_what_it_kept(tmp_path, monkeypatch, capsys):
    # a batch interrupted after some jobs keeps their plans and records (it resumes): it must
    # not say "nothing written"
    from spctom_casadi import batch, cli

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(batch, "run", interrupted)
    assert cli.main(["batch", "jobs.toml", "--out", str(tmp_path / "out")]) == 130
    err = capsys.readouterr().err
    assert "kept in" in err and "resumes" in err and "nothing written" not in err
