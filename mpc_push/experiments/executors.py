"""Where a sweep's runs execute: one run in a worker, local process pools, a Dask cluster.

Workers receive only a run's scenario YAML text and the controller's name
(:func:`execute_run`) and return a plain dict, so the same function runs in a
local spawn-started process pool (:func:`local_pool`) or on a Dask cluster.
Each executor yields ``(spec, outcome)`` pairs as runs finish; a run the
executor itself lost (a crashed worker) comes back marked ``lost`` and is
not stored, so rerunning the sweep retries it.  Nothing here writes files.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from concurrent.futures import as_completed as _futures_as_completed
from contextlib import contextmanager
from typing import Any

from mpc_push.config.scenario import parse_scenario
from mpc_push.errors import MpcPushError
from mpc_push.experiments.processes import worker_initializer
from mpc_push.experiments.sweep_definition import RunSpec

__all__ = [
    "WORKER_ENVIRONMENT",
    "SweepError",
    "default_workers",
    "execute_run",
    "local_pool",
    "run_dask",
    "run_local",
    "run_on_executor",
    "worker_environment",
]


class SweepError(MpcPushError):
    """A sweep cannot be executed as asked (e.g. no Dask, scheduler unreachable)."""


# ---------------------------------------------------------------------------
# One run (in a worker)
# ---------------------------------------------------------------------------


def execute_run(scenario_yaml: str, controller: str) -> dict[str, Any]:
    """Run ``controller`` on the scenario given as YAML text; return a plain dict.

    The worker side of a sweep: picklable in, JSON-able out.  Never raises for
    a problem of the run itself: an exception, or a simulation that ended
    early (``RunLog.failure``), gives ``status: error`` with the message
    (the metrics of the part that ran are kept in the latter case).

    Returns
    -------
    dict
        ``status`` ('ok' | 'error'), ``error`` (message or ''), ``metrics``
        (name -> float or None for NaN), ``wall_time`` [s].
    """
    from mpc_push.experiments.runner import run_controller  # the heavy imports happen in the worker

    t0 = time.perf_counter()
    try:
        scenario = parse_scenario(scenario_yaml, source="<sweep run>")
        result = run_controller(scenario, controller)
    except Exception as exc:  # noqa: BLE001 - a failing run is data, not a crash of the sweep
        return {
            "status": "error",
            "error": f"{type(exc).__name__}: {exc}",
            "metrics": {},
            "wall_time": time.perf_counter() - t0,
        }
    wall = time.perf_counter() - t0
    metrics = {
        k: (float(v) if v is not None and math.isfinite(float(v)) else None)
        for k, v in result.metrics.items()
    }
    metrics["wall_time"] = wall
    failure = result.log.failure
    return {
        "status": "error" if failure else "ok",
        "error": failure or "",
        "metrics": metrics,
        "wall_time": wall,
    }


# ---------------------------------------------------------------------------
# Executors: each yields (spec, outcome dict) as runs finish
# ---------------------------------------------------------------------------


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def _lost(exc: BaseException) -> dict[str, Any]:
    """An outcome for a run the executor could not complete (not stored: retried next time)."""
    return {
        "status": "error",
        "error": f"not run ({type(exc).__name__}: {exc}); rerun the sweep to retry",
        "metrics": {},
        "lost": True,
    }


def run_on_executor(specs: Sequence[RunSpec], pool: Executor) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
    """Submit every run to a ``concurrent.futures`` executor; yield them as they finish."""
    futures = {pool.submit(execute_run, s.scenario_yaml, s.controller): s for s in specs}
    try:
        for fut in _futures_as_completed(futures):
            spec = futures[fut]
            try:
                outcome = fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. BrokenProcessPool: the run did not happen
                outcome = _lost(exc)
            yield spec, outcome
    finally:
        for fut in futures:  # interrupted: drop what has not started (no-op when all are done)
            fut.cancel()


#: Thread counts of the numerical libraries in local workers, as Dask's nanny sets
#: them for its workers: each run is single-threaded, and two BLAS threads per
#: worker on a machine with as many cores as workers spin against each other
#: (measured: 2 workers took 5.1 s instead of 3.4 s for the benchmark's 40 runs).
WORKER_ENVIRONMENT = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@contextmanager
def worker_environment() -> Iterator[None]:
    """Set :data:`WORKER_ENVIRONMENT` (where the user has not) while workers are started.

    Spawned children read these when they import numpy; this process's own
    libraries are already loaded and unaffected. Restored on exit.
    """
    added = {k: v for k, v in WORKER_ENVIRONMENT.items() if k not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def _warm_worker() -> None:
    """Import what a run needs (the first task of every local worker)."""
    import mpc_push.experiments.runner  # noqa: F401


def local_pool(workers: int) -> ProcessPoolExecutor:
    """A process pool for sweeps: spawn-started, every worker running and warm.

    ``spawn``: each worker starts from a clean interpreter on every platform
    (no forked state, threads or locks).  The workers are started here, under
    :data:`WORKER_ENVIRONMENT`, by one warm-up task each (a pool started from
    spawn starts a process per submit while none is idle), so they are
    single-threaded in BLAS; this returns when each has imported the runner.
    Pass it to :func:`mpc_push.experiments.sweep.run_sweep` as ``executor`` to share it between sweeps;
    shut it down when done.
    """
    with worker_environment():
        pool = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=worker_initializer,
            initargs=(os.getpid(),),
        )
        try:
            warm = [pool.submit(_warm_worker) for _ in range(workers)]
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    try:
        for fut in warm:
            fut.result()
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    return pool


def run_local(specs: Sequence[RunSpec], workers: int) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
    pool = local_pool(workers)
    clean = False
    try:
        yield from run_on_executor(specs, pool)
        clean = True
    finally:
        pool.shutdown(wait=clean, cancel_futures=not clean)


def run_dask(specs: Sequence[RunSpec], address: str) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_as_completed
    except ImportError:
        raise SweepError(
            "--scheduler needs Dask's distributed scheduler: pip install 'mpc-push[dask]'"
        ) from None
    try:
        client = Client(address, timeout=30, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from None
    clean = False
    futures: list[Any] = []
    try:
        futures = client.map(
            execute_run, [s.scenario_yaml for s in specs], [s.controller for s in specs], pure=False
        )
        by_key = {f.key: s for f, s in zip(futures, specs, strict=True)}
        for fut in dask_as_completed(futures, loop=client.loop):  # not a default client
            spec = by_key[fut.key]
            try:
                outcome = fut.result()
            except Exception as exc:  # noqa: BLE001 - e.g. KilledWorker, a worker without mpc-push
                outcome = _lost(exc)
            fut.release()
            yield spec, outcome
        clean = True
    finally:
        if not clean and futures:
            client.cancel(futures)
        client.close()
