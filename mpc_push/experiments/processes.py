"""Child processes that never outlive the command that started them.

Every worker this package starts (the figure renderer of ``compare``, the
local sweep pool) runs :func:`worker_initializer` first:

* on Linux it asks the kernel for ``SIGKILL`` when its parent dies
  (``prctl(PR_SET_PDEATHSIG)``), so even a ``kill -9`` of the command takes its
  workers with it and nothing keeps holding the caller's stdout/stderr; a
  parent that died before the call is detected by comparing the parent pid;
* it ignores ``SIGINT``: Ctrl-C in a terminal reaches the whole process group,
  and only the parent should react (one message, no traceback from a worker);
  the parent then shuts its pools down.

Elsewhere (no ``prctl``) the second point still holds and the first degrades
to what the platform's process pools do on their own.

:class:`WorkerPool` is the local sweep pool: a worker that dies (``kill -9``,
the OOM killer) costs the one task it was running, which fails with
:class:`WorkerDied`; a new worker takes its place and the other tasks go on.
"""

from __future__ import annotations

import collections
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import BrokenExecutor, Executor, Future
from contextlib import AbstractContextManager, nullcontext
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from typing import Any

_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(expected_parent: int | None = None) -> bool:
    """Have the kernel kill this process when its parent exits (Linux); ``True`` if armed.

    ``expected_parent`` is the pid the parent had when it started us: if the
    parent is already gone (we were re-parented), exit at once.
    """
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        armed = libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):  # pragma: no cover - exotic libc
        return False
    if expected_parent is not None and os.getppid() != expected_parent:
        os._exit(1)  # the parent died before the signal was armed
    return armed


def worker_initializer(parent_pid: int) -> None:
    """``initializer`` for process pools: die with the parent, leave Ctrl-C to the parent.

    ``SIGTERM`` and ``SIGHUP`` get their default action (end the process, no message): a worker is
    stopped by its pool, and the command's own handlers, inherited through the
    spawn start method's import of the main module, would print the command's
    messages from a worker.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if signal.getsignal(signal.SIGHUP) is not signal.SIG_IGN:  # under nohup it stays ignored
        signal.signal(signal.SIGHUP, signal.SIG_DFL)
    die_with_parent(parent_pid)


# ---------------------------------------------------------------------------
# A process pool in which a dead worker costs only the task it held
# ---------------------------------------------------------------------------


def describe_exit(exitcode: int | None) -> str:
    """``signal 9, SIGKILL`` / ``exit code 3``: how a process ended, from its ``exitcode``."""
    if exitcode is None:
        return "exit status unknown"
    if exitcode < 0:
        try:
            return f"signal {-exitcode}, {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"signal {-exitcode}"
    return f"exit code {exitcode}"


class WorkerDied(RuntimeError):
    """The worker process running a task died (a signal, ``os._exit``, the OOM killer) before it
    returned; the task may be submitted again."""

    def __init__(self, pid: int | None, exitcode: int | None) -> None:
        self.pid, self.exitcode = pid, exitcode
        super().__init__(f"worker process {pid} died ({describe_exit(exitcode)})")

    def __reduce__(self) -> tuple[Any, ...]:
        return (WorkerDied, (self.pid, self.exitcode))


#: A pool gives up (every pending and later task fails with BrokenExecutor) after this many
#: workers in a row died before they were ready: workers that cannot start at all.
START_FAILURES = 3

_ENV_LOCK = threading.Lock()


def _worker_main(conn: Connection, parent_pid: int, warm: Callable[[], object] | None) -> None:
    """A pool worker: ``warm()``, say ready, then run ``(fn, args)`` tasks until ``None`` or EOF."""
    worker_initializer(parent_pid)
    try:
        if warm is not None:
            warm()
    except BaseException as exc:  # noqa: BLE001 - reported to the pool, which fails its start
        _send(conn, ("failed", exc))
        return
    conn.send(("ready", None))
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):  # the pool is gone
            return
        if task is None:
            return
        fn, args = task
        try:
            reply: tuple[str, Any] = ("ok", fn(*args))
        except BaseException as exc:  # noqa: BLE001 - the task's exception goes to its future
            reply = ("error", exc)
        if not _send(conn, reply):
            return


def _send(conn: Connection, reply: tuple[str, Any]) -> bool:
    """Send ``reply``; an unpicklable value or exception goes as a RuntimeError naming it."""
    try:
        conn.send(reply)
    except (EOFError, OSError):
        return False
    except Exception as exc:  # noqa: BLE001 - pickling failed: say what could not be sent
        what = type(reply[1]).__name__
        conn.send(("error", RuntimeError(f"the worker could not send back its {what}: {exc}")))
    return True


class _Worker:
    def __init__(self, proc: BaseProcess, conn: Connection) -> None:
        self.proc, self.conn = proc, conn
        self.ready = False
        self.task: tuple[Future[Any], Callable[..., Any], tuple[Any, ...]] | None = None


class WorkerPool(Executor):
    """A ``concurrent.futures`` executor of ``workers`` spawn-started processes, each running one
    task at a time; a worker that dies costs only the task it was running.

    Each task goes to one idle worker that has started (run ``warm()``); the
    others wait in this process, so a worker holds at most one task.  When a
    worker dies, the future of its task (if any) fails with :class:`WorkerDied`
    (pid and exit status: ``worker process 123 died (signal 9, SIGKILL)``), a
    new worker takes its place, and every other task goes on.  A
    :class:`concurrent.futures.ProcessPoolExecutor` instead fails every pending
    task with ``BrokenProcessPool`` and refuses new ones.  Workers run
    :func:`worker_initializer` (die with this process, ignore Ctrl-C), then
    ``warm()`` (e.g. the imports a task needs) before their first task.  The
    pool communicates over pipes only: no semaphores, so a ``kill -9`` of this
    process leaves nothing for the multiprocessing resource tracker to report.

    Parameters
    ----------
    workers : int
        Worker processes (kept at this number while the pool is open).
    warm : callable, optional
        Picklable, run by each worker once before its first task.
    environment : callable, optional
        A context manager factory around each worker's start (e.g. to set the
        environment variables the child reads at import).
    """

    def __init__(
        self,
        workers: int,
        *,
        warm: Callable[[], object] | None = None,
        environment: Callable[[], AbstractContextManager[object]] | None = None,
    ) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self._max_workers = workers
        self._warm, self._environment = warm, environment
        self._ctx = multiprocessing.get_context("spawn")
        self._lock = threading.Lock()
        self._pending: collections.deque[tuple[Future[Any], Callable[..., Any], tuple[Any, ...]]] = (
            collections.deque()
        )
        self._workers: list[_Worker] = []
        self._shutdown = False
        self._broken: str | None = None
        self._start_failures = 0
        self._start_error: BaseException | None = None
        self.deaths = 0
        """Workers that died while the pool was open (each replaced)."""
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_w, False)
        self._closed = False  # the wake-up pipe is closed (under _lock: its fds may be reused)
        self._all_ready = threading.Event()
        self._thread = threading.Thread(target=self._manage, name="mpc-push-worker-pool", daemon=True)
        self._thread.start()  # starts the workers: they die with this thread (PR_SET_PDEATHSIG)

    # -- the Executor interface ---------------------------------------------

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        if kwargs:
            raise TypeError("WorkerPool.submit takes positional arguments only")
        with self._lock:
            if self._broken is not None:
                raise BrokenExecutor(self._broken)
            if self._shutdown:
                raise RuntimeError("cannot submit to a WorkerPool that was shut down")
            fut: Future[Any] = Future()
            self._pending.append((fut, fn, args))
        self._wake()
        return fut

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Stop the pool.  ``cancel_futures``: cancel the waiting tasks and end the busy workers
        now (their tasks fail with WorkerDied); else the submitted tasks finish first."""
        with self._lock:
            self._shutdown = True
            if cancel_futures:
                while self._pending:
                    self._pending.popleft()[0].cancel()
                for w in self._workers:
                    if w.task is not None:
                        w.proc.terminate()
        self._wake()
        if wait:
            self._thread.join()

    def wait_ready(self, timeout: float | None = None) -> None:
        """Return when every worker has run ``warm()``; raise what a worker's ``warm()`` raised."""
        self._all_ready.wait(timeout)
        if self._start_error is not None:
            raise self._start_error
        if self._broken is not None:
            raise BrokenExecutor(self._broken)

    @property
    def pids(self) -> list[int]:
        """The process ids of the current workers."""
        with self._lock:
            return [w.proc.pid for w in self._workers if w.proc.pid is not None]

    def busy_pid(self, fut: Future[Any]) -> int | None:
        """The pid of the worker running ``fut``'s task (``None`` if it is not running)."""
        with self._lock:
            for w in self._workers:
                if w.task is not None and w.task[0] is fut:
                    return w.proc.pid
        return None

    # -- the manager thread ---------------------------------------------------

    def _wake(self) -> None:
        with self._lock:
            if self._closed:
                return
            try:
                os.write(self._wake_w, b"x")
            except BlockingIOError:  # full: the manager has wake-ups to read anyway
                pass

    def _spawn(self) -> None:
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(
            target=_worker_main, args=(child, os.getpid(), self._warm), name="mpc-push-worker", daemon=True
        )
        with _ENV_LOCK, self._environment() if self._environment is not None else nullcontext():
            proc.start()
        child.close()
        with self._lock:
            self._workers.append(_Worker(proc, parent))

    def _manage(self) -> None:
        try:
            for _ in range(self._max_workers):
                self._spawn()
            while self._step():
                pass
        except BaseException as exc:  # noqa: BLE001 - a failure here fails every task, never hangs one
            self._break(f"the worker pool failed: {type(exc).__name__}: {exc}")
        finally:
            self._all_ready.set()
            self._stop_workers()
            with self._lock:
                self._closed = True
                os.close(self._wake_r)
                os.close(self._wake_w)

    def _step(self) -> bool:
        """Dispatch, wait for a reply, a death or a wake-up, handle it; ``False`` when done."""
        with self._lock:
            for w in self._workers:
                while w.ready and w.task is None and self._pending:  # a starting worker holds nothing
                    task = self._pending.popleft()
                    if task[0].set_running_or_notify_cancel():
                        w.task = task
                        w.conn.send((task[1], task[2]))
            busy = any(w.task is not None for w in self._workers)
            if self._shutdown and not busy and not self._pending:
                return False
        waitables: list[Any] = [self._wake_r]
        for w in self._workers:
            waitables += [w.conn, w.proc.sentinel]
        ready = set(wait(waitables))
        if self._wake_r in ready:
            os.read(self._wake_r, 4096)
        for w in list(self._workers):
            if w.conn in ready or w.proc.sentinel in ready:
                self._receive(w)
            if w.proc.sentinel in ready:
                self._died(w)
        return True

    def _receive(self, w: _Worker) -> None:
        """Read what ``w`` sent (a reply sent just before it died is read too)."""
        while True:
            try:
                if not w.conn.poll():
                    return
                kind, value = w.conn.recv()
            except (EOFError, OSError):
                return
            if kind == "ready":
                w.ready = True
                self._start_failures = 0
                if all(x.ready for x in self._workers) and len(self._workers) == self._max_workers:
                    self._all_ready.set()
            elif kind == "failed":
                self._start_error = value
                self._break(f"a worker could not start: {type(value).__name__}: {value}")
            elif w.task is not None:
                fut, w.task = w.task[0], None
                if kind == "ok":
                    fut.set_result(value)
                else:
                    fut.set_exception(value)

    def _died(self, w: _Worker) -> None:
        w.proc.join()
        w.conn.close()
        with self._lock:
            self._workers.remove(w)
            if w.task is not None:
                w.task[0].set_exception(WorkerDied(w.proc.pid, w.proc.exitcode))
                w.task = None
            if self._shutdown or self._broken is not None:
                return
            self.deaths += 1
            if not w.ready:
                self._start_failures += 1
                if self._start_failures >= START_FAILURES:
                    self._break_locked(
                        f"{START_FAILURES} worker processes in a row died before they were ready "
                        f"(the last: {describe_exit(w.proc.exitcode)})"
                    )
                    return
        self._spawn()

    def _break(self, reason: str) -> None:
        with self._lock:
            self._break_locked(reason)

    def _break_locked(self, reason: str) -> None:
        if self._broken is None:
            self._broken = reason
        self._shutdown = True
        while self._pending:
            fut = self._pending.popleft()[0]
            if fut.set_running_or_notify_cancel():
                fut.set_exception(BrokenExecutor(reason))
        for w in self._workers:
            if w.task is not None:
                w.proc.terminate()

    def _stop_workers(self) -> None:
        for w in self._workers:
            try:
                w.conn.send(None)
            except (OSError, ValueError):
                pass
        end = time.monotonic() + 5.0
        for w in self._workers:
            w.proc.join(max(0.0, end - time.monotonic()))
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join()
            if w.task is not None and not w.task[0].done():
                w.task[0].set_exception(WorkerDied(w.proc.pid, w.proc.exitcode))
            w.conn.close()
        with self._lock:
            self._workers.clear()
