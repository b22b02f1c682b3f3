"""Atomic file output: a file is either absent, the old version, or complete, never half-written.

Every writer of the package goes through :func:`atomic_write`: the content goes to a temporary
file in the target's own folder (same file system, so the final ``os.replace`` is an atomic
rename) and replaces the target only once it is complete. An exception (a full disk, Ctrl-C)
removes the temporary file and leaves the target as it was.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["StagedOutputs", "atomic_write", "check_writable", "remove_quietly"]


@contextlib.contextmanager
def atomic_write(path, mode: str = "w", **open_kwargs) -> Iterator:
    """Open a temporary sibling of ``path`` for writing; on success rename it onto ``path``.

    ``mode`` is ``"w"`` (text; ``newline`` etc. go to ``open``) or ``"wb"``. The folder must
    exist (:func:`check_writable` creates it and says clearly when it cannot).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **open_kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        remove_quietly(tmp)
        raise


class StagedOutputs:
    """All the output files of one run, published together or not at all.

    ``with StagedOutputs(targets) as out:`` writers write to ``out.temporary(target)`` (a
    hidden sibling of the target); a clean exit renames every temporary onto its target, an
    exception removes the temporaries and the stale targets of an earlier run, so a failed run
    never leaves an old file that looks like its output.
    """

    def __init__(self, targets) -> None:
        self.targets = [Path(t) for t in targets]
        self._temporary: dict[Path, Path] = {}

    def temporary(self, target) -> Path:
        target = Path(target)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
        os.close(fd)
        self._temporary[target] = Path(tmp)
        return Path(tmp)

    def __enter__(self) -> StagedOutputs:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            for target, tmp in self._temporary.items():
                os.chmod(tmp, 0o666 & ~_umask())
                os.replace(tmp, target)
            return False
        for path in (*self._temporary.values(), *self.targets):
            remove_quietly(path)
        return False


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def remove_quietly(path) -> None:
    """Remove a file if it is there (a stale output of a failed run); never a folder."""
    if os.path.isfile(path) or os.path.islink(path):
        with contextlib.suppress(OSError):  # unwritable folder: nothing more can be done
            os.remove(path)


def check_writable(path) -> Path:
    """Create the folder of an output file and make sure the file can be written there.

    Raises ValueError naming the path when the folder is a file or not writable, or the
    target is a folder: checked before a solve, so a run does not fail after minutes of work.
    """
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"output {path} is a folder, not a file")
    parent = path.parent
    for p in (parent, *parent.parents):
        if p.exists():
            if not p.is_dir():
                raise ValueError(f"output {path}: {p} is a file, not a folder")
            break
    try:
        parent.mkdir(parents=True, exist_ok=True)
        probe, name = tempfile.mkstemp(dir=parent, prefix=f".{path.name}.", suffix=".probe")
        os.close(probe)
        os.remove(name)
    except OSError as err:
        raise ValueError(f"output {path}: cannot write in {parent} ({err.strerror})") from err
    return path
