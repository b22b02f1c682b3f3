"""Where batch work runs: this process, a local process pool, or a Dask cluster.

One interface for the three (:class:`Engine`): tasks (a picklable function and its
arguments, optionally ``after`` other tasks) go in, ``(task, value, error)`` come out as they
finish. The scheduling itself is the existing engines' (``concurrent.futures`` and
``dask.distributed``); the only logic here is holding a task back until the tasks it comes
after have finished, taking the tasks of a crashed local worker again in a new pool, and
stopping promptly: on Ctrl-C (or any error in the caller) the local
workers are terminated and the cluster's futures cancelled, so no task is left running.

Local workers ignore SIGINT: a Ctrl-C at the terminal reaches the whole process group, and
it is the batch, not each worker, that decides what an interrupt does. They end by
themselves if the batch process is killed.
"""

from __future__ import annotations

import os
import signal
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from concurrent import futures
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

PARENT_POLL_SECONDS = 0.5


@dataclass(frozen=True)
class Task:
    """``fn(*args)`` on some worker, started once every task named in ``after`` is done."""

    key: str
    fn: Callable
    args: tuple = ()
    after: tuple[str, ...] = ()


def default_workers() -> int:
    """The local cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


class _Now:
    """A task run in this process when it is waited for (the serial engine's future)."""

    def __init__(self, task: Task) -> None:
        self.task, self.value, self.error = task, None, None

    def run(self) -> None:
        try:
            self.value = self.task.fn(*self.task.args)
        except Exception as err:  # handed to the caller like a worker's exception
            self.error = err


class _Queue:
    """The tasks not yet started: which may start now, and which a crash sends back.

    A task that was running when a local worker died may not be the one that killed it: it
    is taken again, alone (nothing else runs beside a suspect), so that a second crash names
    the task that causes it, which is then reported with the crash as its error.
    """

    def __init__(self, tasks: Iterable[Task]) -> None:
        self.waiting = {t.key: t for t in tasks}
        self.keys, self.finished, self.suspects = set(self.waiting), set(), set()

    def ready(self, running: list[Task], slots: int) -> list[Task]:
        """The tasks to start now, in order: free slots, predecessors done, suspects alone."""
        if any(t.key in self.suspects for t in running):
            return []
        out = []
        for key, t in list(self.waiting.items()):
            if len(running) + len(out) >= slots:
                break
            if not all(a in self.finished or a not in self.keys for a in t.after):
                continue
            if key in self.suspects:
                if running or out:
                    continue
                return [self.waiting.pop(key)]
            out.append(self.waiting.pop(key))
        return out

    def retry(self, task: Task) -> bool:
        """Take ``task`` again after a crash (False: it crashed running alone)."""
        if task.key in self.suspects:
            return False
        self.suspects.add(task.key)
        self.waiting[task.key] = task
        return True


def _worker_start() -> None:
    """A local worker ignores SIGINT and ends when the batch process dies (SIGKILL, crash):
    a pool worker would otherwise go on with the queued tasks, for nobody. SIGTERM, with
    which the batch stops it (:func:`_terminate`), kills it: a handler inherited from the
    parent (the CLI's raises KeyboardInterrupt) would be taken for a task's failure."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_SECONDS)
        os._exit(1)

    threading.Thread(target=watch, name="spctom-parent-watch", daemon=True).start()


class Engine:
    """Runs tasks: in this process (``workers=1``), on a process pool of ``workers`` local
    processes (default: every core), or on the Dask cluster at ``scheduler`` (an address such
    as ``tcp://host:8786``, or a ``distributed.Client``). Use it as a context manager."""

    def __init__(self, workers: int | None = None, scheduler=None) -> None:
        self.workers = workers or default_workers()
        self.scheduler = scheduler
        self._pool = self._client = self._sigint = None
        self._own_client = self._interrupted = False

    @property
    def kind(self) -> str:
        if self.scheduler is not None:
            return "dask"
        return "serial" if self.workers == 1 else "pool"

    def __enter__(self) -> Engine:
        if self.kind == "dask":
            self._client, self._own_client = _dask_client(self.scheduler)
        elif self.kind == "pool":
            self._pool = self._new_pool()
        elif threading.current_thread() is threading.main_thread():
            self._sigint = signal.signal(signal.SIGINT, self._note_sigint)
        return self

    def _note_sigint(self, signum, frame) -> None:
        """Ctrl-C while a task runs here: CasADi and Ipopt may catch the KeyboardInterrupt
        and return a failure instead; noted, that result is dropped (:meth:`_outcome`)."""
        self._interrupted = True
        signal.default_int_handler(signum, frame)

    def _new_pool(self) -> futures.ProcessPoolExecutor:
        return futures.ProcessPoolExecutor(self.workers, initializer=_worker_start)

    def _crashed(self, error) -> bool:
        """A local worker died (a segfault, the OOM killer): the pool is broken and every
        task in it failed with it. A new pool takes the tasks again."""
        if not isinstance(error, BrokenProcessPool):
            return False
        if getattr(self._pool, "_broken", False):
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()
        return True

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._pool is not None:
            if exc_type is not None:
                _terminate(self._pool)
            self._pool.shutdown(wait=exc_type is None, cancel_futures=True)
        if self._own_client:
            self._client.close()
        if self._sigint is not None:
            signal.signal(signal.SIGINT, self._sigint)

    def run(self, tasks: Iterable[Task]) -> Iterator[tuple[Task, object, BaseException | None]]:
        """Each task's ``(task, value, error)`` as it finishes (``error`` None on success)."""
        state = _Queue(tasks)
        running: dict = {}
        try:
            while state.waiting or running:
                for t in state.ready(list(running.values()), self._slots()):
                    running[self._submit(t)] = t
                for handle in self._wait(list(running)):
                    task = running.pop(handle)
                    value, error = self._outcome(handle)
                    if self._crashed(error) and state.retry(task):
                        continue
                    state.finished.add(task.key)
                    yield task, value, error
        finally:
            if running and self._client is not None:  # interrupted: stop the cluster's work
                self._client.cancel(list(running))

    def _slots(self) -> int:
        """Tasks in flight at once: a pool gets one per worker, so that a crash fails only
        the running tasks (a cluster schedules all of them itself)."""
        return self.workers if self._pool is not None else 1 << 30

    def _submit(self, task: Task):
        if self._pool is not None:
            return self._pool.submit(task.fn, *task.args)
        if self._client is not None:
            key = f"spctom-{task.key}-{uuid.uuid4().hex[:8]}"
            return self._client.submit(task.fn, *task.args, key=key, pure=False)
        return _Now(task)

    def _wait(self, handles: list) -> list:
        if self._pool is not None:
            return list(futures.wait(handles, return_when=futures.FIRST_COMPLETED).done)
        if self._client is not None:
            from distributed import wait

            return list(wait(handles, return_when="FIRST_COMPLETED").done)
        handles[0].run()
        return handles[:1]

    def _outcome(self, handle) -> tuple[object, BaseException | None]:
        if isinstance(handle, _Now):
            if self._interrupted:
                raise KeyboardInterrupt
            return handle.value, handle.error
        try:
            return handle.result(), None
        except Exception as err:  # a task's own failure, or its worker's death
            return None, err


def _terminate(pool: futures.ProcessPoolExecutor) -> None:
    """Stop the workers now, not after their running task (Ctrl-C must be prompt).

    A worker killed while it sends its result leaves half a message in the result pipe, on
    which the pool's manager thread then waits for ever (and the interpreter's exit with
    it). Once the workers are dead, closing this process's copy of the pipe's write end
    turns that wait into an end of file, which the manager takes for a broken pool.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=10)
    writer = getattr(getattr(pool, "_result_queue", None), "_writer", None)
    if writer is not None and not any(p.is_alive() for p in processes):
        writer.close()


def _dask_client(scheduler):
    try:
        from distributed import Client
    except ImportError as err:
        raise ImportError(
            "a Dask scheduler needs dask.distributed: pip install 'spctom_casadi[cluster]'"
        ) from err
    if isinstance(scheduler, Client):
        return scheduler, False
    return _connect(Client, scheduler), True


CONNECT_SECONDS = 20  # a scheduler answers in well under a second on a working cluster


def _connect(Client, address, seconds: float | None = None):
    """A Client of the scheduler at ``address``, or ValueError in one line: an address that
    does not parse, that nobody answers, or that answers but is no Dask scheduler (which
    Client itself waits on for ever: the attempt runs in a daemon thread, given up after
    ``seconds``)."""
    box, seconds = {}, seconds or CONNECT_SECONDS

    def attempt() -> None:
        try:
            box["client"] = Client(address, timeout=seconds)
        except BaseException as err:  # handed to the caller
            box["error"] = err

    thread = threading.Thread(target=attempt, name="spctom-connect", daemon=True)
    thread.start()
    thread.join(seconds + 5)
    if thread.is_alive():
        raise ValueError(
            f"--scheduler {address}: no Dask scheduler answered within {seconds} s (is it the "
            "scheduler's address, e.g. tcp://host:8786?)"
        )
    if "error" in box:
        err = box["error"]
        message = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ValueError(f"--scheduler {address}: cannot connect: {message}") from err
    return box["client"]
