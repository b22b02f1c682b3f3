"""Compiled C code of CasADi Functions, cached as libraries.

The CasADi virtual machine spends most of an Ipopt iteration in the NLP's constraint Jacobian
and Hessian of the Lagrangian, and 40-100 us per s-point in the exact path coefficients of a
6- or 7-axis arm; the same Functions generated as C and compiled are 3-5x (NLP) and 15-50x
(coefficients) faster (benchmarks/bench_speed.py). Compiling costs seconds, so a library is
built once and kept in a user cache folder, ``$XDG_CACHE_HOME/spctom_casadi`` (else
``~/.cache/spctom_casadi``), named by a key that hashes everything that defines the
generated code: the caller's description, the serialized CasADi Functions (or a text that
stands for them: the sources that write them), the CasADi version, the compiler flags and
this module's format. The default libraries hold no path data (docs/speed.md): one per robot
(:class:`~spctom_casadi.problem.dynamics.PathDynamics`' robot stage) and one per problem shape
(:mod:`~spctom_casadi.solvers.pieces`, the NLP's per-interval Functions); only the NLP of the
exact coefficients is compiled per path (:class:`NlpSource`).

Modes (``compile=`` of :class:`~spctom_casadi.solvers.transcription.Transcription` and
:class:`~spctom_casadi.problem.dynamics.PathDynamics`):

- ``"auto"`` (default): load the cached library if it exists; otherwise run on the virtual
  machine now and compile in the background (a detached gcc) so that the next run loads it:
  at the first use of a library that serves every path (``first_use``), at the second use of
  a path's own (a marker file in the cache). No run ever waits for gcc, and a one-off path
  starts no compile of its own.
- ``True``: compile now if not cached (seconds), then load.
- ``False``: the virtual machine only.

``SPCTOM_NO_COMPILE=1`` switches compiled code off everywhere (the tests pass either way).
Without a C compiler (``$CC``, ``gcc`` or ``cc`` on PATH) every mode falls back to the
virtual machine and says so once (a RuntimeWarning).

Concurrency: a library is compiled under a temporary name and renamed into place (atomic on
one file system), so two processes building the same key at once never load a half-written
file (the second rename replaces an identical library). Background compiles are serialized by
a lock file in the cache folder (``flock``, where present): one gcc at a time, however many
processes ask, and a key finished meanwhile is not compiled again.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca

FORMAT = "2"  # bump when the way the code is generated or compiled changes (2: checksums)
CFLAGS = ("-O1", "-fPIC", "-shared")  # -O1: gcc 2-3x faster than -O2/-O3, same speed here
NLP_FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_grad", "nlp_jac_g", "nlp_hess_l")
VM, COMPILED = "virtual machine", "compiled"

_warned = False


def cache_dir() -> Path:
    """The user cache folder of compiled libraries."""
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
            "spctom_casadi: no C compiler found ($CC, gcc, cc): running on the CasADi "
            "virtual machine (the same results, several times slower)",
            RuntimeWarning,
            stacklevel=3,
        )
    return cc


def sources_digest(*modules: str) -> str:
    """A short hash of the source files ``modules`` (a key part of the code they write: any
    edit there gives a new library)."""
    digest = hashlib.sha256()
    for module in modules:
        digest.update(Path(module).read_bytes())
    return digest.hexdigest()[:12]


def library_key(description: str, function: ca.Function | str) -> str:
    """A file-name-safe key: the readable description and a hash of everything else (the
    Function, serialized, or a text that stands for it, e.g. a hash of its data)."""
    code = function if isinstance(function, str) else function.serialize()
    digest = hashlib.sha256()
    for part in (FORMAT, ca.__version__, " ".join(CFLAGS), description, code):
        digest.update(part.encode())
        digest.update(b"\0")
    readable = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in description)
    return f"{readable[:80]}-{digest.hexdigest()[:20]}"


def cached_library(key: str) -> Path | None:
    """The compiled library of ``key`` if it is in the cache and whole: its SHA-256 is the
    one written beside it when it was compiled (checked once per process). A damaged one (a
    truncated file once crashed every later run with a bus error) is removed, with a
    warning, so that it is compiled again; until then the virtual machine runs."""
    path = cache_dir() / f"{key}.so"
    if not path.is_file():
        return None
    stat = path.stat()
    stamp = (str(path), stat.st_size, stat.st_mtime_ns)
    if stamp in _verified:
        return path
    try:
        expected = _checksum_file(path).read_text().strip()
        whole = hashlib.sha256(path.read_bytes()).hexdigest() == expected
    except OSError:
        whole = False
    if whole:
        _verified.add(stamp)
        return path
    warnings.warn(
        f"spctom_casadi: the compiled library {path} is damaged or incomplete (its checksum "
        "does not match): removed; it is compiled again, the virtual machine runs meanwhile",
        RuntimeWarning,
        stacklevel=3,
    )
    for damaged in (path, _checksum_file(path)):
        damaged.unlink(missing_ok=True)
    return None


_verified: set[tuple] = set()  # (library, size, mtime) whose checksum matched


def _checksum_file(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def seen_before(key: str) -> bool:
    """Whether ``key`` was asked for before; marks it as seen (an empty file in the cache)."""
    marker = cache_dir() / f".{key}.seen"
    if marker.exists():
        return True
    try:
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()
    except OSError:  # a read-only cache: nothing is compiled in "auto" mode
        pass
    return False


def _write_source(functions: list[ca.Function], folder: Path, extra_source: str) -> Path:
    gen = ca.CodeGenerator("spctom_code.c")
    for fn in functions:
        gen.add(fn)
    gen.generate(str(folder) + os.sep)
    source = folder / "spctom_code.c"
    if extra_source:  # hand-written C after the generated code (its casadi_real, casadi_int)
        with source.open("a") as out:
            out.write("\n" + extra_source)
    return source


def build_library(
    functions: list[ca.Function], key: str, background: bool, extra_source: str = ""
) -> Path | None:
    """Generate the C of ``functions`` (and ``extra_source`` appended) and compile it as the
    library of ``key``; with ``background``, return None at once and let a detached,
    serialized shell compile."""
    cc = compiler()
    if cc is None:
        return None
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="spctom_cc_"))
    source = _write_source(functions, work, extra_source)
    final = folder / f"{key}.so"
    tmp = folder / f".{key}.{os.getpid()}.{os.urandom(4).hex()}.so"
    cmd = [cc, *CFLAGS, "-o", str(tmp), str(source)]
    if background:
        _start_background(cmd, tmp, final, work)
        return None
    try:
        subprocess.run(cmd, check=True, capture_output=True)
        # the checksum first, then the library: a library in place always has its checksum
        checksum = _checksum_file(final)
        digest = hashlib.sha256(tmp.read_bytes()).hexdigest()
        partial = checksum.with_name(f".{checksum.name}.{os.getpid()}")
        partial.write_text(digest + "\n")
        os.replace(partial, checksum)
        os.replace(tmp, final)
    finally:
        shutil.rmtree(work, ignore_errors=True)
        tmp.unlink(missing_ok=True)
    return final


def _start_background(cmd: list[str], tmp: Path, final: Path, work: Path) -> None:
    q = shlex.quote
    checksum, partial = _checksum_file(final), f"{tmp}.sha256"
    # as build_library: the checksum beside the library before the library is in place
    job = (
        f"[ -f {q(str(final))} ] || {{ {shlex.join(cmd)} && "
        f"sha256sum {q(str(tmp))} | cut -d' ' -f1 > {q(partial)} && "
        f"mv -f {q(partial)} {q(str(checksum))} && mv -f {q(str(tmp))} {q(str(final))}; }}; "
        f"rm -rf {q(str(work))} {q(str(tmp))} {q(partial)}"
    )
    lock = shutil.which("flock")
    argv = ["sh", "-c", job]
    if lock:
        argv = [lock, str(final.parent / ".compile.lock"), *argv]
    # a shell that starts the job in the background and exits at once: the job is detached
    # (its own session, so a Ctrl-C of this program does not stop it) and outlives us
    subprocess.run(
        ["sh", "-c", '"$@" </dev/null >/dev/null 2>&1 &', "sh", *argv],
        start_new_session=True,
        check=False,
    )


def check_mode(mode) -> None:
    if mode not in ("auto", True, False):
        raise ValueError(f"compile must be 'auto', True or False, got {mode!r}")


def compiled_functions(
    fns: list[ca.Function],
    description: str,
    mode="auto",
    first_use: bool = False,
    key: str | None = None,
) -> tuple[list[ca.Function], str]:
    """``fns`` as compiled code from the cache, all in one library (or compiled now / in the
    background, per ``mode``), else ``fns`` themselves on the virtual machine; and which of
    the two it is. ``first_use``: in "auto" mode, compile in the background the first time
    the key is asked for, not the second (for code that holds no path data, which every
    later path reuses). ``key``: the library's key if the caller keeps it (see
    :func:`shared_library`)."""
    lib = shared_library(fns, description, mode, first_use, key=key)
    if lib is None:
        return fns, VM
    return list(loaded(lib, *(fn.name() for fn in fns))), COMPILED


def loaded(library: Path, *names: str) -> tuple[ca.Function, ...]:
    """The Functions ``names`` of a library, loaded once per process through one handle
    (so that they share the library's static data, e.g. the pieces' table registry)."""
    return _externals(str(library), names)


@functools.lru_cache(maxsize=64)
def _externals(library: str, names: tuple[str, ...]) -> tuple[ca.Function, ...]:
    importer = ca.Importer(library, "dll")
    return tuple(ca.external(name, importer) for name in names)


_started: set[str] = set()  # libraries whose background compile this process started


def shared_library(
    fns: list[ca.Function],
    description: str,
    mode="auto",
    first_use: bool = False,
    extra_source: str = "",
    key: str | None = None,
) -> Path | None:
    """The cached library of ``fns`` (+ ``extra_source``), compiled now or in the
    background per ``mode`` (:func:`compiled_functions`), or None (run on the virtual
    machine). ``key``: the library's key if the caller has one (else from ``fns``). A
    background compile is started at most once per key and process: writing the C again
    while gcc runs would cost each run that time for nothing."""
    check_mode(mode)
    if mode is False or disabled():
        return None
    key = key or library_key(description, "\0".join(fn.serialize() for fn in fns))
    lib, final = cached_library(key), str(cache_dir() / f"{key}.so")
    if lib is not None or final in _started:
        return lib
    if mode is True:
        return build_library(fns, key, background=False, extra_source=extra_source)
    if first_use or seen_before(key):
        _started.add(final)
        build_library(fns, key, background=True, extra_source=extra_source)
    return None


class NlpSource:
    """Where the Ipopt solvers of one NLP come from: the cached compiled library, or the
    CasADi expressions on the virtual machine (compiled now or in the background, per
    ``mode``).

    ``nlp``: the nlpsol dict (x, p, f, g), or a callable that builds it (called only when no
    library is cached); ``functions``: a callable giving nlpsol's derivative options
    (``jac_g``, ``hess_lag``) of that graph, or None for CasADi's own; ``description`` and
    ``key_function``: what defines the generated code (see :func:`library_key`). Solvers with
    different Ipopt options (a cold and a warm-start one) share the library.
    """

    def __init__(
        self, nlp, description: str, key_function: ca.Function | str, mode, functions=None
    ) -> None:
        check_mode(mode)
        self.nlp, self.library, self.key, self._mode = nlp, None, None, mode
        self.functions = functions
        if mode is not False and not disabled():
            self.key = library_key(description, key_function)

    def solver(self, name: str, options: dict) -> tuple[ca.Function, str]:
        """An Ipopt nlpsol with ``options`` and which code it runs; the first one built on the
        virtual machine starts the compile (now, or in the background)."""
        if self.library is None and self.key is not None:
            self.library = cached_library(self.key)  # e.g. a background compile has ended
        if self.library is not None:
            return ca.nlpsol(name, "ipopt", str(self.library), options), COMPILED
        if callable(self.nlp):
            self.nlp = self.nlp()
        derivatives = self.functions() if self.functions else {}
        solver = ca.nlpsol(name, "ipopt", self.nlp, options | derivatives)
        mode, self._mode = self._mode, False  # one compile per NLP
        if mode is False or self.key is None or (mode == "auto" and not seen_before(self.key)):
            return solver, VM
        self.library = build_library(nlp_functions(solver), self.key, background=(mode == "auto"))
        if self.library is None:
            return solver, VM
        return ca.nlpsol(name, "ipopt", str(self.library), options), COMPILED


def nlp_functions(solver: ca.Function) -> list[ca.Function]:
    """The solver's oracle and its derivative functions: what nlpsol loads from a library."""
    return [solver.oracle()] + [solver.get_function(fn) for fn in NLP_FUNCTIONS]
