"""compare's figures, drawn from plain arrays, and the worker pool that renders them while the runs simulate.

The figures follow the paper's Figs. 3-6 (:mod:`mpc_push.reporting.compare`
puts them in the report): per run, the contact forces with the interaction
force (``forces_<controller>``) and the position and velocity errors
(``errors_<controller>``); across runs, the overlay (``overlay``).  Each is
written as PNG and SVG (:data:`~mpc_push.reporting.figures.FORMATS`).

This module needs numpy and matplotlib only, not the scenario or the
runner: a figure is drawn from a :class:`RunCurves` (the controller's name
and the logged columns it shows), so a worker process receives a few arrays
and starts without the rest of the package's imports.

:class:`FigurePool` starts its worker processes when it is created (the
command creates it once its files have been read and checked), and each
worker imports matplotlib while the command builds its controllers: the
command itself never imports matplotlib.  Each run's two
figures are two jobs, submitted as soon as the run has finished, so they
render while the next run simulates; the overlay is one more once the last
run is in.  Rendering is deterministic and the same in a
worker as in this process (:func:`~mpc_push.reporting.figures.render_laid_out`),
so the files do not depend on where they were drawn.

A figure that cannot be rendered (an error in matplotlib, a worker that
died) is a :class:`FigureError`: one line naming the figure and the reason,
exit code 1, and nothing of that scenario's report is written.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from mpc_push.errors import MpcPushError
from mpc_push.experiments.processes import die_with_parent, worker_initializer
from mpc_push.reporting.figures import (
    COLUMN_WIDTH_IN,
    FORMATS,
    clip_off_scale,
    legend_outside,
    pyplot,
    render_laid_out,
    series_range,
)

__all__ = [
    "FIGURE_COLUMNS",
    "FIGURE_WORKERS",
    "RUN_FIGURES",
    "FigureError",
    "FigurePool",
    "RunCurves",
    "curves_of",
    "render_overlay",
    "render_run_figure",
]

#: The logged columns (:data:`mpc_push.sim.log.COLUMNS`) the figures show.
FIGURE_COLUMNS: tuple[str, ...] = (
    *("t", "F1", "F2", "F_I", "F_I_d"),
    *("x_d", "x_o", "v_d", "v_o", "gap1", "gap2"),
)

#: The per-run figures (file stem prefixes), in the order their files are listed.
RUN_FIGURES: tuple[str, ...] = ("forces", "errors")

#: Processes a :class:`FigurePool` renders in (at most; never more than the machine's cores).
FIGURE_WORKERS = 2


class FigureError(MpcPushError):
    """A figure could not be rendered; nothing of that report is written.

    Not the user's input but the program or the machine (a plotting error, a
    worker process that died): the CLI exits 1 (:attr:`exit_code`).
    """

    exit_code = 1

    def __init__(self, figure: str, reason: str, target: Any = None) -> None:
        self.figure = figure
        self.reason = reason
        self.target = target
        where = f"; nothing was written to {target} (the previous result there is unchanged)"
        super().__init__(f"cannot render the figure {figure}: {reason}{where if target else ''}")

    def at(self, target: Any) -> FigureError:
        """The same error, naming the report folder that was not written."""
        return FigureError(self.figure, self.reason, target)


@dataclass(frozen=True)
class RunCurves:
    """What the figures of one run show: the controller's name and the logged :data:`FIGURE_COLUMNS` [SI]."""

    controller: str
    columns: Mapping[str, np.ndarray]


def curves_of(result: Any) -> RunCurves:
    """The :class:`RunCurves` of a run (anything with ``controller`` and ``log.columns``: a ``RunResult``).

    The columns are copied into ordinary arrays: a run's log is a memory map
    of a temporary file, and a worker gets the values, not the file.
    """
    cols = result.log.columns
    return RunCurves(str(result.controller), {k: np.array(cols[k], dtype=float) for k in FIGURE_COLUMNS})


# ---------------------------------------------------------------------------
# The figures
# ---------------------------------------------------------------------------


def forces_figure(run: RunCurves) -> Any:
    """Fig. 3/5 style: F1, F2 (left) and F_I with F_I_d (right)."""
    plt = pyplot()
    c = run.columns
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(2 * COLUMN_WIDTH_IN, 2.0), layout="constrained")
    ax1.plot(c["t"], c["F1"], label="$F_1$ (palm 1)")
    ax1.plot(c["t"], c["F2"], label="$F_2$ (palm 2)")
    ax1.axhline(0.0, color="k", lw=0.5)
    ax1.set(xlabel="t [s]", ylabel="contact force [N]", title=f"{run.controller}: contact forces")
    legend_outside(ax1)
    ax2.plot(c["t"], c["F_I"], label="$F_I$")
    ax2.plot(c["t"], c["F_I_d"], "k--", lw=0.7, label="$F_I^d$")
    ax2.set(xlabel="t [s]", ylabel="interaction force [N]", title=f"{run.controller}: interaction force")
    legend_outside(ax2)
    return fig


def errors_figure(run: RunCurves) -> Any:
    """Fig. 4/6 style: position error (left) and velocity error (right)."""
    plt = pyplot()
    c = run.columns
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(2 * COLUMN_WIDTH_IN, 2.0), layout="constrained")
    ax1.plot(c["t"], c["x_d"] - c["x_o"])
    ax1.set(xlabel="t [s]", ylabel="$e_x = x_d - x_o$ [m]", title=f"{run.controller}: position error")
    ax2.plot(c["t"], c["v_d"] - c["v_o"])
    ax2.set(xlabel="t [s]", ylabel="$e_v = v_d - v_o$ [m/s]", title=f"{run.controller}: velocity error")
    for ax in (ax1, ax2):
        ax.axhline(0.0, color="k", lw=0.5)
    return fig


def overlay_figure(runs: Sequence[RunCurves]) -> Any:
    """All controllers on shared axes: F1 and F2, F_I, e_x, the larger gap.

    A run far off the others' scale (a diverged loop) is clipped and named on
    the panel (:func:`mpc_push.reporting.figures.clip_off_scale`).
    """
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(2 * COLUMN_WIDTH_IN, 3.8), layout="constrained")
    (a1, a2), (a3, a4) = axes
    signals: dict[Any, tuple[str, Callable[[Mapping[str, np.ndarray]], np.ndarray]]] = {
        a1: ("N", lambda c: np.concatenate([c["F1"], c["F2"]])),
        a2: ("N", lambda c: c["F_I"]),
        a3: ("m", lambda c: c["x_d"] - c["x_o"]),
    }
    for i, r in enumerate(runs):
        c = r.columns
        col = f"C{i}"
        a1.plot(c["t"], c["F1"], color=col, label=r.controller)
        a1.plot(c["t"], c["F2"], color=col, ls="--")  # the title says which line is which
        a2.plot(c["t"], c["F_I"], color=col, label=r.controller)
        a3.plot(c["t"], c["x_d"] - c["x_o"], color=col, label=r.controller)
        a4.plot(c["t"], np.maximum(c["gap1"], c["gap2"]), color=col, label=r.controller)
    if runs:
        c0 = runs[0].columns
        a2.plot(c0["t"], c0["F_I_d"], "k:", lw=0.7, label="$F_I^d$")
    for ax, (unit, curve) in signals.items():
        ranges = {r.controller: series_range(curve(r.columns)) for r in runs}
        clip_off_scale(ax, {k: v[1] for k, v in ranges.items()}, {k: v[0] for k, v in ranges.items()}, unit)
    a1.axhline(0.0, color="k", lw=0.5)
    a1.set(xlabel="t [s]", ylabel="contact force [N]", title="$F_1$ (solid), $F_2$ (dashed)")
    a2.set(xlabel="t [s]", ylabel="$F_I$ [N]", title="interaction force")
    a3.set(xlabel="t [s]", ylabel="$e_x$ [m]", title="position error")
    a4.set(xlabel="t [s]", ylabel="max gap [m]", title="palm-object gap (separation)")
    handles, labels = a2.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 6), frameon=False)
    return fig


_RUN_FIGURE = {"forces": forces_figure, "errors": errors_figure}


def render_run_figure(run: RunCurves, which: str) -> dict[str, bytes]:
    """One per-run figure (``which`` of :data:`RUN_FIGURES`) as ``{<which>_<controller>.<ext>: bytes}``."""
    return render_laid_out(_RUN_FIGURE[which](run), f"{which}_{run.controller}")


def render_overlay(runs: Sequence[RunCurves]) -> dict[str, bytes]:
    """The overlay of every run as ``{overlay.<ext>: bytes}``."""
    return render_laid_out(overlay_figure(runs), "overlay")


def _file_names(stem: str) -> str:
    return ", ".join(f"{stem}.{ext}" for ext in FORMATS)


def rendered(stem: str, draw: Callable[[], dict[str, bytes]]) -> dict[str, bytes]:
    """``draw()``, with any error turned into a :class:`FigureError` naming the files ``stem.<ext>``."""
    try:
        return draw()
    except MpcPushError:
        raise
    except _JobFailed as exc:
        raise FigureError(_file_names(stem), str(exc)) from None
    except Exception as exc:
        raise FigureError(_file_names(stem), f"{type(exc).__name__}: {exc}") from exc


# ---------------------------------------------------------------------------
# The pool
# ---------------------------------------------------------------------------


class FigurePool:
    """Renders compare's figures in worker processes while the runs simulate.

    Created, it starts its workers at once (:class:`_ForkedWorkers`: one
    process imports matplotlib, the workers are forked from it, so the
    command itself never imports matplotlib and matplotlib is imported once).
    :meth:`submit` each finished run (its two figures are two jobs), then
    :meth:`submit_overlay` after the last run of a scenario (one job);
    :meth:`collect` and :meth:`collect_overlay` return the files.  Runs are
    told apart by scenario and controller, so one pool serves every scenario
    of a command.  Where ``fork`` is not available (or with ``workers=0``)
    nothing is started and figures are rendered in this process when
    collected.  Use as a context manager: leaving it on an exception (a user
    error, Ctrl-C) stops the workers at once.
    """

    def __init__(self, workers: int = FIGURE_WORKERS) -> None:
        self._runs: dict[tuple[str, str], list[tuple[str, int]]] = {}
        self._overlays: dict[str, int] = {}
        self._pool: _ForkedWorkers | None = None
        workers = min(workers, os.cpu_count() or 1)
        if workers >= 1 and "fork" in mp.get_all_start_methods():
            self._pool = _ForkedWorkers(workers)

    @property
    def parallel(self) -> bool:
        """Whether figures render in worker processes (``False``: in this process, when collected)."""
        return self._pool is not None

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close(kill=exc_type is not None)

    def close(self, kill: bool = False) -> None:
        """Stop the workers; ``kill``: at once, without waiting for what they are drawing."""
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.close(kill)

    @staticmethod
    def _key(result: Any) -> tuple[str, str]:
        return str(result.scenario.name), str(result.controller)

    def submit(self, result: Any) -> None:
        """Start rendering the figures of ``result`` (a ``RunResult``); nothing happens without workers."""
        if self._pool is not None:
            curves = curves_of(result)
            self._runs[self._key(result)] = [
                (f"{which}_{curves.controller}", self._pool.submit(render_run_figure, curves, which))
                for which in RUN_FIGURES
            ]

    def submit_overlay(self, results: Sequence[Any]) -> None:
        """Start rendering the overlay of ``results`` (one scenario's, after its last :meth:`submit`)."""
        if self._pool is not None and results:
            runs = [curves_of(r) for r in results]
            self._overlays[str(results[0].scenario.name)] = self._pool.submit(render_overlay, runs)

    def collect(self, result: Any) -> dict[str, bytes]:
        """The figures of ``result``, file name -> bytes (rendered here if they were not submitted).

        Raises :class:`FigureError` if one could not be rendered.
        """
        jobs = self._runs.pop(self._key(result), None)
        out: dict[str, bytes] = {}
        if jobs is None or self._pool is None:
            curves = curves_of(result)
            for which in RUN_FIGURES:
                draw = partial(render_run_figure, curves, which)
                out.update(rendered(f"{which}_{curves.controller}", draw))
            return out
        for stem, job in jobs:
            out.update(rendered(stem, partial(self._pool.result, job)))
        return out

    def collect_overlay(self, results: Sequence[Any]) -> dict[str, bytes]:
        """The overlay's files (rendered here if it was not submitted); :class:`FigureError` on a failure."""
        job = self._overlays.pop(str(results[0].scenario.name), None) if results else None
        if job is None or self._pool is None:
            return rendered("overlay", partial(render_overlay, [curves_of(r) for r in results]))
        return rendered("overlay", partial(self._pool.result, job))


#: Blocked while the zygote starts (:class:`_ForkedWorkers`).
_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}


class _JobFailed(Exception):
    """A job of :class:`_ForkedWorkers` failed; the message says why (the worker's error, or its death)."""


class _ForkedWorkers:
    """``n`` worker processes forked from one that has imported matplotlib (a zygote).

    The zygote is a child of this process; it imports matplotlib (while this
    process goes on with its own work), forks the workers and then only
    waits for them, reporting one that dies on a pipe of its own.  Each worker
    takes jobs from a queue and sends back what the job returned (or its
    error) through one shared pipe, which a thread of this process drains into
    :meth:`result`'s table; a second thread reads the zygote's reports, so a
    worker killed in the middle of a send (holding the pipe's lock, its
    message half-written) still breaks the pool with the reason instead of
    leaving :meth:`result` waiting.
    The zygote dies with this process and the workers with the zygote
    (``PR_SET_PDEATHSIG``, :mod:`mpc_push.experiments.processes`); they
    ignore Ctrl-C.  A worker or zygote that dies breaks the pool: every job
    not finished then fails with the reason.
    """

    def __init__(self, n: int) -> None:
        ctx = mp.get_context("fork")
        self._n = n
        self._jobs: Any = ctx.Queue()  # a feeder thread: submit never blocks on a full pipe
        reader, writer = ctx.Pipe(duplex=False)  # the workers' results (one writer at a time: a lock)
        # the zygote's own reports (worker pids, a worker that died) on a pipe of its own: a worker
        # killed while it holds the results pipe's lock must not keep its death from being told
        control, control_writer = ctx.Pipe(duplex=False)
        self._zygote = ctx.Process(
            target=_zygote_main,
            args=(self._jobs, writer, ctx.Lock(), control_writer, n, os.getpid()),
            name="mpc-push figure zygote",
            daemon=True,
        )
        # Ctrl-C and SIGTERM wait until the zygote has its own handlers (it dies at SIGTERM, it
        # ignores SIGINT): inherited, this process's handlers would have it print a traceback.
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
        try:
            self._zygote.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        writer.close()  # the workers hold it; EOF once they are all gone
        control_writer.close()
        self._reader = reader
        self._control = control
        self._cond = threading.Condition()
        self._outcomes: dict[int, tuple[bool, Any]] = {}
        self._broken: str | None = None
        self._worker_pids: list[int] = []
        self._next_job = 0
        self._thread = threading.Thread(target=self._read, name="mpc-push figure results", daemon=True)
        self._thread.start()
        # a reader blocked on a message a dying worker left half-written does not hide the death
        self._watcher = threading.Thread(target=self._watch, name="mpc-push figure workers", daemon=True)
        self._watcher.start()

    def submit(self, fn: Callable[..., dict[str, bytes]], *args: Any) -> int:
        """Queue ``fn(*args)``; return the job's number for :meth:`result`."""
        with self._cond:
            job, self._next_job = self._next_job, self._next_job + 1
            if self._broken is None:
                self._jobs.put((job, fn, args))
            return job

    def result(self, job: int) -> dict[str, bytes]:
        """Wait for job ``job``; its return value, or :class:`_JobFailed`."""
        with self._cond:
            while job not in self._outcomes and self._broken is None:
                self._cond.wait()
            if job not in self._outcomes:
                raise _JobFailed(self._broken)
            ok, value = self._outcomes.pop(job)
        if not ok:
            raise _JobFailed(value)
        return value

    def close(self, kill: bool = False) -> None:
        if not kill:
            for _ in range(self._n):
                self._jobs.put(None)  # each worker ends at one
            self._zygote.join(timeout=30)
        if self._zygote.is_alive():
            self._zygote.kill()  # on Linux its workers die with it (PR_SET_PDEATHSIG)
            if not sys.platform.startswith("linux"):
                for pid in self._worker_pids:
                    _kill(pid)
            self._zygote.join()
        self._jobs.cancel_join_thread()  # jobs nobody will read do not hold up this process's exit
        self._jobs.close()
        self._thread.join(timeout=5)
        self._watcher.join(timeout=5)
        self._reader.close()
        self._control.close()

    def _watch(self) -> None:
        """Read the zygote's reports until it is gone."""
        from multiprocessing.connection import wait

        while True:
            ready = wait([self._control, self._zygote.sentinel])
            if self._control in ready:
                try:
                    self._handle(self._control.recv())
                except (EOFError, OSError):
                    return  # the zygote is gone: the results reader tells why
            elif not self._control.poll():
                return

    def _read(self) -> None:
        from multiprocessing.connection import wait

        while True:
            ready = wait([self._reader, self._zygote.sentinel])
            if self._reader in ready:
                try:
                    self._handle(self._reader.recv())
                except (EOFError, OSError):
                    self._fail("the figure workers stopped")
                    return
            elif not self._reader.poll():  # the zygote is gone and nothing is left to read
                self._fail(f"the figure workers' parent process ended ({_exit_text(self._zygote.exitcode)})")
                return

    def _handle(self, msg: tuple[Any, ...]) -> None:
        kind = msg[0]
        if kind == "pids":
            self._worker_pids = list(msg[1])
        elif kind in ("done", "error"):
            with self._cond:
                self._outcomes[msg[1]] = (kind == "done", msg[2])
                self._cond.notify_all()
        elif kind == "died":
            self._fail(f"a figure worker process died ({_exit_text(os.waitstatus_to_exitcode(msg[2]))})")
        elif kind == "broken":
            self._fail(msg[1])

    def _fail(self, reason: str) -> None:
        with self._cond:
            if self._broken is None:
                self._broken = reason
            self._cond.notify_all()


def _exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def _kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except OSError:  # already gone
        pass


def _zygote_main(jobs: Any, results: Any, lock: Any, control: Any, n: int, parent: int) -> None:
    """The zygote: import matplotlib, fork ``n`` workers, report any of them that dies.

    The workers send their results on ``results`` (under ``lock``); the zygote reports on
    ``control``, which only it writes: a worker that dies holding ``lock`` cannot silence it.
    """
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a SIGTERM to the job ends it quietly
    worker_initializer(parent)  # dies with the command, leaves Ctrl-C to it (inherited by the workers)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)

    def send(msg: tuple[Any, ...]) -> None:
        with lock:
            results.send(msg)

    try:
        pyplot()
    except Exception as exc:
        control.send(("broken", f"matplotlib could not be loaded: {type(exc).__name__}: {exc}"))
        return
    me = os.getpid()
    pids = []
    for _ in range(n):
        pid = os.fork()
        if pid == 0:  # a worker
            code = 1
            try:
                die_with_parent(me)
                control.close()  # the zygote's alone
                _serve(jobs, send)
                code = 0
            finally:
                os._exit(code)
        pids.append(pid)
    control.send(("pids", pids))
    alive = set(pids)
    while alive:
        try:
            pid, status = os.wait()
        except ChildProcessError:
            return
        alive.discard(pid)
        if status != 0:
            control.send(("died", pid, status))


def _serve(jobs: Any, send: Callable[[tuple[Any, ...]], None]) -> None:
    """A worker: run jobs until the ``None`` that ends it."""
    while True:
        item = jobs.get()
        if item is None:
            return
        job, fn, args = item
        try:
            out: tuple[Any, ...] = ("done", job, fn(*args))
        except Exception as exc:
            out = ("error", job, f"{type(exc).__name__}: {exc}")
        send(out)
