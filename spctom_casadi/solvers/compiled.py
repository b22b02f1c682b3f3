"""Compiled C code of the transcription's NLP functions, cached as a shared library.

The CasADi virtual machine spends ~12 ms per Ipopt iteration in the constraint Jacobian and
the Hessian of the Lagrangian of the elbow NLP at N = 200; the same functions generated as C
and compiled take ~2.5 ms (benchmarks/bench_speed.py). Compiling costs seconds (gcc on ~5 MB
of C), so the library is built once and kept in a user cache folder,
``$XDG_CACHE_HOME/spctom_casadi`` (else ``~/.cache/spctom_casadi``), named by a key that
hashes everything that defines the generated code (the caller's description: robot, path, N,
limit kinds; the serialized CasADi Function; the CasADi version; this module's format).

Modes (``compile=`` of :class:`~spctom_casadi.solvers.transcription.Transcription`):

- ``"auto"`` (default): load the cached library if it exists; otherwise solve with the
  virtual machine now and compile in the background (a detached gcc, one at a time per
  process), so the next run of the same problem loads it. A first run pays ~0.3 s for writing
  the C, never the compile itself.
- ``True``: compile now if not cached (seconds), then load.
- ``False``: the virtual machine only.

``SPCTOM_NO_COMPILE=1`` switches compiled code off everywhere (the tests pass either way).
Without a C compiler (``$CC``, ``gcc`` or ``cc`` on PATH) every mode falls back to the
virtual machine and says so once (a RuntimeWarning).

Concurrency: a library is written under a temporary name and renamed into place (atomic on
one file system), so two processes building the same key at once never load a half-written
file; the loser's rename simply replaces an identical library.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

FORMAT = "1"  # bump when the way the code is generated or compiled changes
CFLAGS = ("-O1", "-fPIC", "-shared")  # -O1: ~4 s of gcc, within 10 % of -O3 at run time
NLP_FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_grad", "nlp_jac_g", "nlp_hess_l")

_warned = False
_background: subprocess.Popen | None = None


def cache_dir() -> Path:
    """The user cache folder of compiled libraries (created on first use)."""
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(root) / "spctom_casadi"


def disabled() -> bool:
    """True when ``SPCTOM_NO_COMPILE`` is set to anything but '' or '0'."""
    return os.environ.get("SPCTOM_NO_COMPILE", "") not in ("", "0")


def compiler() -> str | None:
    """The C compiler to use ($CC, else gcc, else cc), or None (and a warning, once)."""
    global _warned
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if cc is None and not _warned:
        _warned = True
        warnings.warn(
            "spctom_casadi: no C compiler found ($CC, gcc, cc): the NLP runs on the CasADi "
            "virtual machine (correct, several times slower per Ipopt iteration)",
            RuntimeWarning,
            stacklevel=3,
        )
    return cc


def library_key(description: str, function: ca.Function) -> str:
    """A file-name-safe key: the readable description and a hash of everything else."""
    digest = hashlib.sha256()
    for part in (FORMAT, ca.__version__, " ".join(CFLAGS), description, function.serialize()):
        digest.update(part.encode())
        digest.update(b"\0")
    readable = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in description)
    return f"{readable[:80]}-{digest.hexdigest()[:20]}"


def cached_library(key: str) -> Path | None:
    """The compiled library of ``key`` if it is in the cache."""
    path = cache_dir() / f"{key}.so"
    return path if path.is_file() else None


def _write_source(solver: ca.Function, folder: Path, name: str) -> Path:
    """C of the solver's oracle and its derivative functions (what nlpsol loads from a .so)."""
    gen = ca.CodeGenerator(f"{name}.c")
    gen.add(solver.oracle())
    for fn in NLP_FUNCTIONS:
        gen.add(solver.get_function(fn))
    gen.generate(str(folder) + os.sep)
    return folder / f"{name}.c"


def _compile_command(cc: str, source: Path, key: str) -> tuple[list[str], Path, Path]:
    """gcc into a temporary name, then an atomic rename to the key's library."""
    final = cache_dir() / f"{key}.so"
    tmp = final.with_name(f".{key}.{os.getpid()}.{os.urandom(4).hex()}.so")
    return [cc, *CFLAGS, "-o", str(tmp), str(source)], tmp, final


def build_library(solver: ca.Function, key: str, background: bool) -> Path | None:
    """Generate and compile the library of ``key``; with ``background``, return None at once
    and let a detached shell finish (skipped while this process has one running)."""
    global _background
    cc = compiler()
    if cc is None:
        return None
    if background and _background is not None and _background.poll() is None:
        return None
    cache_dir().mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="spctom_cc_"))
    name = "spctom_nlp"
    source = _write_source(solver, work, name)
    cmd, tmp, final = _compile_command(cc, source, key)
    if background:
        script = f'{_quote(cmd)} && mv -f "{tmp}" "{final}"; rm -rf "{work}" "{tmp}" 2>/dev/null'
        _background = subprocess.Popen(
            ["sh", "-c", script],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        return None
    try:
        subprocess.run(cmd, check=True, capture_output=True)
        os.replace(tmp, final)
    finally:
        shutil.rmtree(work, ignore_errors=True)
        tmp.unlink(missing_ok=True)
    return final


def _quote(cmd: list[str]) -> str:
    import shlex

    return " ".join(shlex.quote(c) for c in cmd)


class NlpSource:
    """Where Ipopt solvers of one NLP come from: the cached compiled library, or the CasADi
    expressions on the virtual machine (compiled now or in the background, per ``mode``).

    ``nlp``: the nlpsol dict (x, p, f, g); ``description`` and ``key_function``: what
    defines the generated code (see :func:`library_key`); solvers with different Ipopt
    options (a cold and a warm-start one) share the library.
    """

    def __init__(self, nlp: dict, description: str, key_function: ca.Function, mode) -> None:
        if mode not in ("auto", True, False):
            raise ValueError(f"compile must be 'auto', True or False, got {mode!r}")
        self.nlp, self.library, self.how = nlp, None, "virtual machine"
        self.key, self._mode = None, mode
        if mode is False or disabled():
            return
        self.key = library_key(description, key_function)
        self.library = cached_library(self.key)
        if self.library is not None:
            self.how = "compiled (cached)"

    def solver(self, name: str, options: dict) -> ca.Function:
        """An Ipopt nlpsol with ``options``; the first one on the virtual machine may start
        the compile (now, or in the background)."""
        if self.library is None and self.key is not None:
            self.library = cached_library(self.key)  # a background compile may have ended
        if self.library is not None:
            return ca.nlpsol(name, "ipopt", str(self.library), options)
        solver = ca.nlpsol(name, "ipopt", self.nlp, options)
        mode, self._mode = self._mode, False  # one compile attempt per NLP
        if mode is False or self.key is None:
            return solver
        self.library = build_library(solver, self.key, background=(mode == "auto"))
        if self.library is None:
            self.how = (
                "virtual machine (compiling in the background)" if mode == "auto" else self.how
            )
            return solver
        self.how = "compiled now"
        return ca.nlpsol(name, "ipopt", str(self.library), options)
