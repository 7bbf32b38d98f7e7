"""Where a sweep's runs execute: one run in a worker, local process pools, a Dask cluster.

Workers receive only a run's scenario YAML text, the controller's name and
the client's code id (:func:`execute_run`) and return a plain dict, so the
same function runs in a local spawn-started process pool (:func:`local_pool`)
or on a Dask cluster.  Each executor yields ``(spec, outcome)`` pairs as runs
finish, with at most ``max_in_flight`` runs submitted and not yet returned
(:func:`in_flight_bound`): the client holds a bounded number of tasks,
whatever the size of the sweep.  A run the executor itself lost (a crashed
worker, a Dask task that failed on every retry) comes back marked ``lost``
and is not stored, so rerunning the sweep retries it.  A worker whose code
differs from the client's refuses the run (:class:`CodeIdentityError`), and
the sweep stops.  Nothing here writes files.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import re
import socket
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from typing import Any

from mpc_push.config.safe_yaml import excerpt
from mpc_push.config.scenario import parse_scenario
from mpc_push.errors import MpcPushError, install_hint
from mpc_push.experiments.identity import worker_code_id
from mpc_push.experiments.processes import worker_initializer
from mpc_push.experiments.sweep_definition import RunSpec

__all__ = [
    "DASK_CONNECT_TIMEOUT",
    "DASK_RETRIES",
    "IN_FLIGHT_PER_WORKER",
    "WORKER_ENVIRONMENT",
    "CodeIdentityError",
    "SweepError",
    "check_scheduler",
    "check_scheduler_address",
    "default_workers",
    "execute_run",
    "in_flight_bound",
    "local_pool",
    "run_dask",
    "run_local",
    "run_on_executor",
    "worker_environment",
]


class SweepError(MpcPushError):
    """A sweep cannot be executed as asked (e.g. no Dask, scheduler unreachable)."""


class CodeIdentityError(SweepError):
    """A worker runs other mpc-push code than the client that sent it a run."""


IN_FLIGHT_PER_WORKER = 2
"""Runs submitted and not yet returned, per worker: one running, one queued behind it."""

DASK_RETRIES = 3
"""``retries=`` of every Dask task: a task that raised is run again this many times
(a task on a worker that died is rescheduled by the scheduler itself)."""

DASK_CONNECT_TIMEOUT = 10.0
"""Seconds to reach a Dask scheduler (``--scheduler``) before the sweep gives up with one line."""

Notify = Callable[[str], None]
"""``notify(line)``: a one-line message for the user (e.g. the Dask dashboard's address)."""


# ---------------------------------------------------------------------------
# One run (in a worker)
# ---------------------------------------------------------------------------


def execute_run(scenario_yaml: str, controller: str, code_id: str | None = None) -> dict[str, Any]:
    """Run ``controller`` on the scenario given as YAML text; return a plain dict.

    The worker side of a sweep: picklable in, JSON-able out.  Never raises for
    a problem of the run itself: an exception, or a simulation that ended
    early (``RunLog.failure``), gives ``status: error`` with the message
    (the metrics of the part that ran are kept in the latter case).

    Parameters
    ----------
    scenario_yaml : str
        The resolved single-controller scenario.
    controller : str
        The controller to run.
    code_id : str, optional
        The client's :attr:`~mpc_push.experiments.identity.CodeIdentity.code_id`;
        the run is refused unless this worker's code has the same id.

    Returns
    -------
    dict
        ``status`` ('ok' | 'error'), ``error`` (message or ''), ``metrics``
        (name -> float or None for NaN), ``wall_time`` [s].

    Raises
    ------
    CodeIdentityError
        ``code_id`` differs from this worker's.
    """
    if code_id is not None and code_id != worker_code_id():
        raise CodeIdentityError(
            f"worker {socket.gethostname()} pid {os.getpid()} runs mpc-push code {worker_code_id()}, "
            f"the client {code_id}: install the same mpc-push on every worker and restart them"
        )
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


def capped_workers(requested: int | None, runs: int) -> tuple[int, str | None]:
    """Local worker processes for ``runs`` runs: at most one per run and one per core.

    Each worker is a warm interpreter holding the package (hundreds of MB): a
    ``--workers 40`` on a 2-run sweep started 40 of them.  Returns the count and,
    when a request was lowered, the one-line reason to show the user.
    """
    cores = default_workers()
    wanted = requested if requested is not None else cores
    n = max(1, min(wanted, cores, max(runs, 1)))
    if requested is not None and n < requested:
        return n, f"--workers {requested} capped to {n} ({runs} run(s) to compute, {cores} core(s))"
    return n, None


def _lost(exc: BaseException) -> dict[str, Any]:
    """An outcome for a run the executor could not complete (not stored: retried next time)."""
    return {
        "status": "error",
        "error": f"not run ({type(exc).__name__}: {exc}); rerun the sweep to retry",
        "metrics": {},
        "lost": True,
    }


def in_flight_bound(workers: int, max_in_flight: int | None = None) -> int:
    """Runs a client keeps submitted: ``max_in_flight``, or :data:`IN_FLIGHT_PER_WORKER` per worker."""
    if max_in_flight is not None:
        if max_in_flight < 1:
            raise SweepError(f"max_in_flight must be >= 1, got {max_in_flight}")
        return max_in_flight
    return IN_FLIGHT_PER_WORKER * max(1, workers)


def _result(fut: Any) -> dict[str, Any]:
    """A finished task's outcome; a lost run as :func:`_lost`; a code mismatch raises."""
    try:
        return fut.result()
    except CodeIdentityError:
        raise
    except TypeError as exc:
        if "execute_run()" in str(exc):  # a worker whose execute_run predates the code check
            raise CodeIdentityError(
                f"a worker runs an older mpc-push than the client ({exc}): "
                "install the same mpc-push on every worker and restart them"
            ) from None
        return _lost(exc)
    except Exception as exc:  # noqa: BLE001 - e.g. BrokenProcessPool, KilledWorker: the run did not happen
        return _lost(exc)


def run_on_executor(
    specs: Sequence[RunSpec],
    pool: Executor,
    *,
    code_id: str | None = None,
    max_in_flight: int | None = None,
) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
    """Run ``specs`` on a ``concurrent.futures`` executor; yield them as they finish.

    At most ``max_in_flight`` runs are submitted at a time (default
    :func:`in_flight_bound` of the pool's worker count); the next is submitted
    as one returns.
    """
    bound = in_flight_bound(getattr(pool, "_max_workers", None) or default_workers(), max_in_flight)
    pending = iter(specs)
    futures: dict[Future[dict[str, Any]], RunSpec] = {}
    try:
        while True:
            for spec in pending:
                futures[pool.submit(execute_run, spec.scenario_yaml, spec.controller, code_id)] = spec
                if len(futures) >= bound:
                    break
            if not futures:
                return
            done, _ = wait(futures, return_when=FIRST_COMPLETED)
            for fut in done:
                spec = futures.pop(fut)
                yield spec, _result(fut)
    finally:
        for fut in futures:  # interrupted: drop what has not started (nothing left when all are done)
            fut.cancel()


#: Thread counts of the numerical libraries in local workers, as Dask's nanny sets
#: them for its workers: each run is single-threaded, and two BLAS threads per
#: worker on a machine with as many cores as workers spin against each other
#: (measured by ``benchmarks/bench_sweep.py``: docs/sweeps.md, "Throughput";
#: results/bench/sweep_bench.json).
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
    """Import what a run needs and fix the worker's code id (the first task of every local worker)."""
    import mpc_push.experiments.runner  # noqa: F401

    worker_code_id()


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


def run_local(
    specs: Sequence[RunSpec],
    workers: int,
    *,
    code_id: str | None = None,
    max_in_flight: int | None = None,
) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
    """Run ``specs`` on a new :func:`local_pool` of ``workers`` processes (shut down at the end)."""
    pool = local_pool(workers)
    clean = False
    try:
        yield from run_on_executor(specs, pool, code_id=code_id, max_in_flight=max_in_flight)
        clean = True
    finally:
        pool.shutdown(wait=clean, cancel_futures=not clean)


def dashboard_link(client: Any) -> str | None:
    """The address of the Dask scheduler's dashboard, or ``None`` if it serves none."""
    try:
        link = client.dashboard_link
    except (KeyError, AttributeError, OSError, ValueError):  # no "dashboard" service
        return None
    return str(link) if link else None


def _dask_workers(client: Any) -> int:
    """Threads of the cluster's workers now (at least 1: workers may still be joining)."""
    try:
        return max(1, sum(client.nthreads().values()))
    except Exception:  # noqa: BLE001 - an unresponsive scheduler: keep the last bound
        return 1


_SCHEDULER_ADDRESS = re.compile(
    r"(?:(?P<scheme>[a-z]+)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]*[A-Za-z0-9])?)"
    r":(?P<port>[0-9]{1,5})"
)
_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


def check_scheduler_address(address: str) -> str:
    """Return ``address`` if it has the form of a Dask scheduler address, else raise SweepError.

    ``[scheme://]host:port``: scheme one of tcp (the default), tls, ws, wss,
    ucx; host a name, an IPv4 address or ``[IPv6]``; port 1-65535 (or Dask's
    ``inproc://`` address of a scheduler in this process).  Checked
    before Dask is asked: a malformed address made Dask's client hang on exit.
    """
    if re.fullmatch(r"inproc://\S+", address):  # a scheduler in this process (library use)
        return address
    m = _SCHEDULER_ADDRESS.fullmatch(address)
    scheme = m.group("scheme") if m else None
    if m is None or (scheme is not None and scheme not in _SCHEMES) or not 1 <= int(m.group("port")) <= 65535:
        raise SweepError(
            f"--scheduler: expected an address like tcp://host:8786 ([scheme://]host:port, scheme "
            f"{', '.join(_SCHEMES)}, port 1-65535), got {excerpt(address)}"
        )
    return address


def _connect(address: str, timeout: float = DASK_CONNECT_TIMEOUT) -> Any:
    """A Dask client connected to ``address`` within ``timeout`` s; one SweepError otherwise."""
    check_scheduler_address(address)
    try:
        from distributed import Client
    except ImportError:
        raise SweepError(f"--scheduler needs the 'dask' extra: {install_hint('dask')}") from None

    class _Client(Client):
        """A client that was never connected has nothing to close: its ``__del__``
        waited 2 x timeout for a scheduler and printed a traceback."""

        def __del__(self) -> None:
            if getattr(self, "status", None) == "running":
                super().__del__()

    try:
        return _Client(address, timeout=timeout, set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, TLS configuration, ...
        reason = str(exc) or type(exc).__name__
        raise SweepError(
            f"cannot connect to the Dask scheduler at {address!r} (timeout {timeout:g} s): {reason}"
        ) from None


def check_scheduler(address: str, timeout: float = DASK_CONNECT_TIMEOUT) -> None:
    """Reach the Dask scheduler at ``address`` once (then disconnect), before anything is written.

    Raises
    ------
    SweepError
        The address is malformed (:func:`check_scheduler_address`), Dask is not
        installed, or no scheduler answered within ``timeout`` seconds.
    """
    _connect(address, timeout).close()


def run_dask(
    specs: Sequence[RunSpec],
    address: str,
    *,
    code_id: str | None = None,
    max_in_flight: int | None = None,
    notify: Notify | None = None,
) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
    """Run ``specs`` on the Dask scheduler at ``address``; yield them as they finish.

    At most ``max_in_flight`` tasks are submitted at a time (default
    :func:`in_flight_bound` of the cluster's threads, recounted every 10 s so
    workers that join later are used); each task is retried
    :data:`DASK_RETRIES` times.  ``notify`` receives the dashboard's address
    when the scheduler serves one.  A scheduler that does not answer within
    :data:`DASK_CONNECT_TIMEOUT` seconds is a :class:`SweepError`.
    """
    client = _connect(address)
    from distributed import as_completed as dask_as_completed

    futures: dict[Any, RunSpec] = {}
    try:
        link = dashboard_link(client)
        if notify is not None and link:
            notify(f"Dask dashboard: {link}")
        counted = time.monotonic()
        bound = in_flight_bound(_dask_workers(client), max_in_flight)
        pending = iter(specs)

        def submit(spec: RunSpec) -> Any:
            fut = client.submit(
                execute_run,
                spec.scenario_yaml,
                spec.controller,
                code_id,
                pure=False,
                retries=DASK_RETRIES,
            )
            futures[fut] = spec
            return fut

        stream = dask_as_completed([submit(s) for s in _take(pending, bound)], loop=client.loop)
        for fut in stream:  # not a default client: the loop is given
            spec = futures.pop(fut)
            outcome = _result(fut)
            fut.release()
            if max_in_flight is None and time.monotonic() - counted > 10.0:
                bound, counted = in_flight_bound(_dask_workers(client)), time.monotonic()
            for s in _take(pending, bound - len(futures)):
                stream.add(submit(s))
            yield spec, outcome
    finally:
        if futures:
            client.cancel(list(futures))
        client.close()


def _take(items: Iterator[RunSpec], n: int) -> list[RunSpec]:
    """The next ``n`` items (fewer at the end; none for ``n <= 0``)."""
    out: list[RunSpec] = []
    if n <= 0:
        return out
    for item in items:
        out.append(item)
        if len(out) >= n:
            break
    return out
