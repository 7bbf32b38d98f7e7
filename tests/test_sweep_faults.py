"""A sweep under attack: a scheduler that never answers, a killed worker, two sweeps of one
folder, a locked store, symlinks in the sweep folder.

Each test states the promise it attacks (docs/sweeps.md, "Faults and guarantees") and
drives it with a table of cases or drawn values: the scheduler probe against servers that
accept and stay silent, answer HTTP, close, or send drawn bytes; the local pool against
tasks that end their own worker with each signal; the retry policy against a drawn
number of deaths per run; the store against concurrent writers of drawn metric sets; the
sweep against a symlink at every name it writes.  The subprocess tests at the end replay
the attacks on the real command (``kill -9`` of a worker and of the sweep, two sweeps at
once).
"""

from __future__ import annotations

import functools
import json
import os
import random
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import BrokenExecutor, Executor, Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from mpc_push_cli.main import main

from mpc_push.errors import ConfigError, OutputError
from mpc_push.experiments import executors
from mpc_push.experiments.executors import SweepError, probe_scheduler, run_on_executor
from mpc_push.experiments.processes import WorkerDied, WorkerPool, describe_exit
from mpc_push.experiments.store import RunRecord, RunStore, StoreLockedError, env_seconds
from mpc_push.experiments.sweep import SWEEP_LOCK, SWEEP_OUTPUTS, _sweep_lock, load_sweep, run_sweep

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "configs" / "paper_nominal.yaml"
CLI = [sys.executable, "-c", "from mpc_push_cli.main import main; main()"]
LINUX = sys.platform.startswith("linux")


def write_sweep(tmp_path: Path, values: str = "[0.5, 1.0]", duration: float = 0.05, name: str = "t") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(
        f"name: {name}\nbase: {NOMINAL}\ncontrollers: [paper-desired, paper-actual]\n"
        f"overrides: [duration={duration}]\naxes:\n  - key: initial.position_error\n    values: {values}\n"
    )
    return path


def listing(root: Path) -> dict[str, bytes | str]:
    """Every entry under ``root`` (not following symlinks) with its content or link target."""
    out: dict[str, bytes | str] = {}
    for dirpath, dirs, files in os.walk(root):
        for name in dirs + files:
            p = Path(dirpath) / name
            rel = str(p.relative_to(root))
            if p.is_symlink():
                out[rel] = "-> " + os.readlink(p)
            elif p.is_file():
                out[rel] = p.read_bytes()
            else:
                out[rel] = "dir"
    return out


# ---------------------------------------------------------------------------
# 1. The scheduler: bounded, and one line that says what answered
# ---------------------------------------------------------------------------


class Server:
    """A TCP server on 127.0.0.1 that answers every connection with ``behaviour(conn)``."""

    def __init__(self, behaviour: Any) -> None:
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.behaviour = behaviour
        self.conns: list[socket.socket] = []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            threading.Thread(target=self._one, args=(conn,), daemon=True).start()

    def _one(self, conn: socket.socket) -> None:
        try:
            self.behaviour(conn)
        except OSError:
            pass

    @property
    def address(self) -> str:
        return f"tcp://127.0.0.1:{self.port}"

    def close(self) -> None:
        self.sock.close()
        for c in self.conns:
            c.close()


def silent(conn: socket.socket) -> None:
    """Accept, read what comes, never answer."""
    while conn.recv(65536):
        pass


def http(conn: socket.socket) -> None:
    """An HTTP server: a request (anything) gets a 400 and the connection is closed."""
    conn.recv(65536)
    conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\nConnection: close\r\n\r\n")
    conn.close()


def hang_up(conn: socket.socket) -> None:
    conn.close()


def sends(data: bytes) -> Any:
    def behaviour(conn: socket.socket) -> None:
        conn.sendall(data)
        silent(conn)

    return behaviour


NOT_DASK = "is not a Dask scheduler: it answered, but not in Dask's protocol"
SILENT = "did not answer within"


@pytest.fixture
def server() -> Iterator[Any]:
    made: list[Server] = []

    def make(behaviour: Any) -> Server:
        made.append(Server(behaviour))
        return made[-1]

    yield make
    for s in made:
        s.close()


@pytest.mark.parametrize(
    ("behaviour", "expected"),
    [
        (silent, SILENT),
        (http, NOT_DASK),
        (hang_up, NOT_DASK),
        (sends(b"HTTP/1.0 200 OK\r\n\r\nhello"), NOT_DASK),  # answers before it is asked
        (sends(b"SSH-2.0-OpenSSH_9.6\r\n"), NOT_DASK),
        (sends(b"\x08\x00\x00\x00\x00\x00\x00\x00"), SILENT),  # a Dask frame header, then nothing
    ],
    ids=["silent", "http", "hang-up", "http-greeting", "ssh", "half-a-frame"],
)
@pytest.mark.slow
def test_a_scheduler_that_is_not_one_is_one_line_within_the_timeout(server, behaviour, expected) -> None:
    srv = server(behaviour)
    t0 = time.monotonic()
    with pytest.raises(SweepError) as err:
        probe_scheduler(srv.address, timeout=0.8)
    elapsed = time.monotonic() - t0
    assert expected in str(err.value) and "\n" not in str(err.value)
    assert srv.address in str(err.value)
    assert elapsed < 0.8 + 2.0, elapsed  # the probe's own bound, with a margin for a busy machine


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.slow
def test_drawn_bytes_from_a_server_never_hang_the_probe(server, seed: int) -> None:
    """Whatever a server sends, the probe ends within its timeout with one of the two lines."""
    rng = random.Random(seed)
    data = bytes(rng.randrange(256) for _ in range(rng.choice([1, 7, 8, 9, 64, 3000])))
    srv = server(sends(data))
    t0 = time.monotonic()
    with pytest.raises(SweepError) as err:
        probe_scheduler(srv.address, timeout=0.6)
    assert time.monotonic() - t0 < 0.6 + 2.0
    assert NOT_DASK in str(err.value) or SILENT in str(err.value), str(err.value)


@pytest.fixture(scope="module")
def dask_cluster() -> Iterator[Any]:
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", dashboard_address=None
    ) as cluster:
        yield cluster


def test_a_real_scheduler_passes_the_probe_and_a_worker_is_named(dask_cluster) -> None:
    probe_scheduler(dask_cluster.scheduler_address, timeout=5)
    worker = next(iter(dask_cluster.scheduler_info["workers"]))
    with pytest.raises(SweepError, match=r"is a Dask Worker, not a scheduler"):
        probe_scheduler(worker, timeout=5)


@pytest.mark.parametrize("text", ["abc", "0", "-1", "nan", "inf", "1e999", "  -0.5 "])
def test_a_bad_timeout_in_the_environment_is_one_line_naming_the_variable(monkeypatch, text) -> None:
    monkeypatch.setenv("MPC_PUSH_SCHEDULER_TIMEOUT", text)
    with pytest.raises(ConfigError, match=r"^environment variable MPC_PUSH_SCHEDULER_TIMEOUT: expected"):
        executors.scheduler_timeout()
    assert env_seconds("MPC_PUSH_NOT_SET_ANYWHERE", 7.0) == 7.0


def test_a_call_into_dask_that_never_returns_is_cut_at_its_bound() -> None:
    t0 = time.monotonic()
    with pytest.raises(SweepError, match="late"):
        executors._in_thread(lambda: time.sleep(30), 0.3, lambda: SweepError("late"))
    assert time.monotonic() - t0 < 2.0
    assert executors._in_thread(lambda: 42, 5, lambda: SweepError("late")) == 42
    with pytest.raises(ZeroDivisionError):
        executors._in_thread(lambda: 1 / 0, 5, lambda: SweepError("late"))


@pytest.mark.parametrize("behaviour", [silent, http], ids=["silent", "http"])
@pytest.mark.slow
def test_cli_sweep_on_a_server_that_is_not_a_scheduler_exits_2_and_writes_nothing(
    tmp_path, server, monkeypatch, behaviour
) -> None:
    pytest.importorskip("distributed")
    srv = server(behaviour)
    monkeypatch.setenv("MPC_PUSH_SCHEDULER_TIMEOUT", "1")
    out = tmp_path / "out"
    t0 = time.monotonic()
    res = CliRunner().invoke(
        main, ["sweep", str(write_sweep(tmp_path)), "--out", str(out), "--scheduler", srv.address]
    )
    assert time.monotonic() - t0 < 1 + 5.0
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ") and srv.address in lines[0], res.output
    assert not out.exists()


# ---------------------------------------------------------------------------
# 2. A dead local worker costs the task it held
# ---------------------------------------------------------------------------

pool_tests = pytest.mark.skipif(not LINUX, reason="Linux signals")


@pool_tests
def test_describe_exit_names_signals_and_codes() -> None:
    assert describe_exit(-9) == "signal 9, SIGKILL"
    assert describe_exit(-15) == "signal 15, SIGTERM"
    assert describe_exit(3) == "exit code 3"
    assert describe_exit(None) == "exit status unknown"
    err = WorkerDied(123, -9)
    assert str(err) == "worker process 123 died (signal 9, SIGKILL)"
    import pickle

    back = pickle.loads(pickle.dumps(err))
    assert (back.pid, back.exitcode, str(back)) == (123, -9, str(err))


DEATHS = [
    (functools.partial(signal.raise_signal, signal.SIGKILL), "signal 9, SIGKILL"),
    (functools.partial(signal.raise_signal, signal.SIGTERM), "signal 15, SIGTERM"),
    (functools.partial(signal.raise_signal, signal.SIGSEGV), "signal 11, SIGSEGV"),
    (functools.partial(os._exit, 3), "exit code 3"),
]


@pool_tests
@pytest.mark.slow
def test_a_worker_that_dies_fails_only_its_own_task_and_is_replaced() -> None:
    """A table of tasks, drawn in order: some end their worker (each signal, an exit code), the
    others return a value; each killer's future fails with its cause, every other one returns."""
    rng = random.Random(4)
    tasks: list[tuple[Any, tuple[Any, ...], str | int]] = []
    for i in range(9):
        if rng.random() < 0.35:
            fn, why = rng.choice(DEATHS)
            tasks.append((fn, (), why))
        else:
            tasks.append((pow, (i, 2), i * i))
    with WorkerPool(2) as pool:
        futures = [pool.submit(fn, *args) for fn, args, _ in tasks]
        for fut, (_, _, expected) in zip(futures, tasks, strict=True):
            if isinstance(expected, str):
                with pytest.raises(WorkerDied, match=rf"worker process \d+ died \({expected}\)"):
                    fut.result(timeout=60)
            else:
                assert fut.result(timeout=60) == expected
        assert pool.deaths == sum(isinstance(e, str) for *_, e in tasks)
        assert pool.submit(pow, 3, 3).result(timeout=60) == 27  # still whole
        assert len(pool.pids) == 2


@pool_tests
@pytest.mark.slow
def test_kill_9_of_a_busy_worker_from_outside_leaves_the_other_task_running() -> None:
    with WorkerPool(2) as pool:
        pool.wait_ready()
        slow = [pool.submit(time.sleep, 1.0), pool.submit(time.sleep, 30)]
        time.sleep(0.2)
        victim = pool.busy_pid(slow[1])
        assert victim is not None
        os.kill(victim, signal.SIGKILL)
        with pytest.raises(WorkerDied, match=rf"worker process {victim} died \(signal 9, SIGKILL\)"):
            slow[1].result(timeout=30)
        assert slow[0].result(timeout=30) is None  # the other worker was not touched
        assert victim not in pool.pids and len(pool.pids) == 2


@pool_tests
@pytest.mark.parametrize(
    ("warm", "error", "match"),
    [
        (functools.partial(os._exit, 3), BrokenExecutor, r"3 worker processes in a row died .*exit code 3"),
        (functools.partial(int, "x"), ValueError, "invalid literal"),
    ],
    ids=["exits", "raises"],
)
@pytest.mark.slow
def test_workers_that_cannot_start_fail_the_pool_once_not_forever(warm, error, match) -> None:
    pool = WorkerPool(1, warm=warm)
    try:
        with pytest.raises(error, match=match):
            pool.wait_ready(timeout=120)
        with pytest.raises((BrokenExecutor, RuntimeError)):
            pool.submit(pow, 2, 2)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


@pool_tests
@pytest.mark.slow
def test_cli_sweep_whose_workers_cannot_start_is_one_line_and_exit_1(tmp_path, monkeypatch) -> None:
    def failing_pool(workers: int) -> WorkerPool:
        pool = WorkerPool(workers, warm=functools.partial(os._exit, 3))
        pool.wait_ready(timeout=120)
        return pool

    monkeypatch.setattr(executors, "local_pool", failing_pool)
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["sweep", str(write_sweep(tmp_path)), "--out", str(out), "--workers", "1"])
    assert res.exit_code == 1, res.output
    last = res.output.strip().splitlines()[-1]
    assert last.startswith("Error: the local worker processes could not start: BrokenExecutor: 3 worker")
    assert "Traceback" not in res.output


class DyingExecutor(Executor):
    """Completes each ``execute_run`` at once, as a worker death (WorkerDied) for a run's first
    ``deaths[scenario]`` submissions; counts the submissions of each run."""

    _max_workers = 2

    def __init__(self, deaths: dict[str, int], broken_after: int | None = None) -> None:
        self.deaths, self.broken_after = deaths, broken_after
        self.submits: dict[str, int] = {}

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> Future[Any]:
        key = args[0] + args[1]
        if self.broken_after is not None and sum(self.submits.values()) >= self.broken_after:
            raise BrokenExecutor("the pool is broken")
        n = self.submits[key] = self.submits.get(key, 0) + 1
        fut: Future[Any] = Future()
        if n <= self.deaths.get(key, 0):
            fut.set_exception(WorkerDied(1000 + n, -signal.SIGKILL))
        else:
            fut.set_result({"status": "ok", "error": "", "metrics": {"x": 1.0}, "wall_time": 0.0})
        return fut


@pytest.mark.parametrize("seed", range(5))
def test_a_run_whose_worker_died_is_retried_once_then_lost_with_the_cause(tmp_path, seed) -> None:
    rng = random.Random(seed)
    specs = list(
        load_sweep(write_sweep(tmp_path, "[" + ", ".join(str(0.1 * i) for i in range(8)) + "]")).runs
    )
    deaths = {s.scenario_yaml + s.controller: rng.choice([0, 0, 1, 2, 5]) for s in specs}
    pool = DyingExecutor(deaths)
    got = list(run_on_executor(specs, pool, max_in_flight=rng.randint(1, 5)))
    assert sorted(s.run_id for s, _ in got) == sorted(s.run_id for s in specs)  # each once
    for spec, outcome in got:
        k = deaths[spec.scenario_yaml + spec.controller]
        assert pool.submits[spec.scenario_yaml + spec.controller] == min(k, 1) + 1
        if k == 0:
            assert outcome["status"] == "ok" and "retried" not in outcome
        elif k == 1:
            assert outcome["status"] == "ok" and outcome["retried"] == 1 and not outcome.get("lost")
        else:
            assert outcome["lost"] and outcome["retried"] == 1
            assert "died (signal 9, SIGKILL) while running it, on each of 2 tries" in outcome["error"]
            assert outcome["error"].endswith("rerun the sweep to retry")


def test_a_broken_executor_loses_each_remaining_run_once(tmp_path) -> None:
    specs = list(load_sweep(write_sweep(tmp_path, "[0.1, 0.2, 0.3, 0.4, 0.5]")).runs)
    got = list(run_on_executor(specs, DyingExecutor({}, broken_after=3), max_in_flight=2))
    assert sorted(s.run_id for s, _ in got) == sorted(s.run_id for s in specs)
    assert sum(1 for _, o in got if o.get("lost")) == len(specs) - 3
    assert all("BrokenExecutor: the pool is broken" in o["error"] for _, o in got if o.get("lost"))


def test_the_sweep_counts_retried_and_lost_runs_and_still_writes_the_summary(tmp_path) -> None:
    sweep = load_sweep(write_sweep(tmp_path, "[0.1, 0.2, 0.3]"))
    keys = [s.scenario_yaml + s.controller for s in sweep.runs]
    pool = DyingExecutor({keys[0]: 1, keys[1]: 2, keys[2]: 1})
    outcome = run_sweep(sweep, tmp_path / "out", executor=pool)
    assert (outcome.executed, outcome.lost, outcome.retried) == (len(keys) - 1, 1, 3)
    rows = (outcome.folder / "runs.csv").read_text().splitlines()
    assert len(rows) == 1 + len(keys)
    assert sum("on each of 2 tries" in r for r in rows) == 1


# ---------------------------------------------------------------------------
# 3. Two sweeps of one folder; several writers of one store
# ---------------------------------------------------------------------------


def record(run_id: str, metrics: dict[str, float | None]) -> RunRecord:
    return RunRecord(
        run_id=run_id,
        code_id="c",
        sweep="t",
        controller="mpc",
        seed=0,
        point={},
        status="ok",
        error="",
        metrics=metrics,
        scenario_yaml=f"name: {run_id}\n",
        executor="test",
        created_utc="2024-01-01T00:00:00+00:00",
        git_commit=None,
    )


@pytest.mark.parametrize("seed", range(4))
def test_concurrent_writers_of_one_fresh_store_lose_nothing(tmp_path, seed) -> None:
    """Writers open one fresh file at once and append batches whose metric names are drawn from
    overlapping pools (new columns and metric sets appear in several writers at once)."""
    rng = random.Random(seed)
    path = tmp_path / "runs.sqlite"
    writers = rng.randint(2, 5)
    names = [f"m{i}" for i in range(rng.randint(3, 12))]
    plans = [
        [
            [
                (f"w{w}b{b}r{r}", {n: rng.random() for n in rng.sample(names, rng.randint(0, len(names)))})
                for r in range(rng.randint(1, 6))
            ]
            for b in range(rng.randint(1, 4))
        ]
        for w in range(writers)
    ]
    barrier = threading.Barrier(writers)
    errors: list[BaseException] = []

    def write(plan: list[list[tuple[str, dict[str, float]]]]) -> None:
        try:
            barrier.wait()
            with RunStore(path, lock_timeout=30) as store:
                store.register_code(
                    {"code_id": "c", "version": "0", "source_hash": "h", "git_commit": None, "dirty": None},
                    {},
                )
                for batch in plan:
                    store.append([record(i, m) for i, m in batch])
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=write, args=(p,)) for p in plans]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    expected = {i: m for plan in plans for batch in plan for i, m in batch}
    with RunStore(path) as store:
        assert dict((i, r.metrics) for i, r in store.results()) == expected
        cols = {r[1] for r in store._db.execute("PRAGMA table_info(runs_table)")}
    assert {n for m in expected.values() for n in m} <= cols


@pytest.mark.slow
def test_a_second_sweep_of_a_folder_in_use_is_one_line_and_writes_nothing(tmp_path) -> None:
    sweep = load_sweep(write_sweep(tmp_path))
    out = tmp_path / "out"
    with ThreadPoolExecutor(1) as pool:
        run_sweep(sweep, out, executor=pool, summary=False)
        before = listing(out)
        with _sweep_lock(out / "t"):  # another sweep (a lock is per open file, in one process too)
            before = listing(out)
            with pytest.raises(
                OutputError, match=rf"{out / 't'} is in use by another mpc-push sweep \(pid {os.getpid()}\)"
            ):
                run_sweep(sweep, out, executor=pool, summary=False, force=True)
            assert listing(out) == before
        run_sweep(sweep, out, executor=pool, summary=False)  # released: usable again


def test_a_folder_another_sweep_is_creating_is_reported_in_use_not_foreign(tmp_path) -> None:
    """The first sweep has made the store but not yet sweep.json: the second says in use."""
    sweep = load_sweep(write_sweep(tmp_path))
    folder = tmp_path / "out" / "t"
    folder.mkdir(parents=True)
    with _sweep_lock(folder):
        RunStore(folder / "runs.sqlite").close()
        with pytest.raises(OutputError, match="is in use by another mpc-push sweep"):
            run_sweep(sweep, tmp_path / "out", executor=ThreadPoolExecutor(1), summary=False)


def test_a_refused_sweep_into_a_fresh_folder_leaves_no_folder(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("MPC_PUSH_STORE_LOCK_TIMEOUT", "not a number")
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(ConfigError, match="MPC_PUSH_STORE_LOCK_TIMEOUT"):
        run_sweep(load_sweep(write_sweep(tmp_path)), out, executor=ThreadPoolExecutor(1), summary=False)
    assert list(out.iterdir()) == []


# ---------------------------------------------------------------------------
# 4. A store locked by another process: a message, a bound, one line
# ---------------------------------------------------------------------------


class Locker:
    """Another connection holding ``BEGIN EXCLUSIVE`` on a store for ``seconds``."""

    def __init__(self, path: Path, seconds: float) -> None:
        self.db = sqlite3.connect(path, isolation_level=None, check_same_thread=False)
        self.db.execute("BEGIN EXCLUSIVE")
        self.timer = threading.Timer(seconds, self.release)
        self.timer.start()

    def release(self) -> None:
        try:
            self.db.execute("ROLLBACK")
        except sqlite3.Error:
            pass
        self.db.close()


def stored_store(tmp_path: Path) -> Path:
    path = tmp_path / "runs.sqlite"
    with RunStore(path) as store:
        store.append([record("a", {"x": 1.0})])
    return path


@pytest.mark.parametrize(
    ("held", "wait", "ok", "told"),
    [
        (0.3, 3.0, True, False),  # shorter than SQLite's own first wait: silent
        (1.4, 5.0, True, True),  # waited for, said once
        (30.0, 1.0, False, True),  # longer than the wait: one line, nothing written
    ],
    ids=["brief", "waited", "too-long"],
)
@pytest.mark.parametrize("operation", ["append", "register_code"])
@pytest.mark.slow
def test_a_locked_store_is_waited_for_said_once_and_bounded(
    tmp_path, held, wait, ok, told, operation
) -> None:
    path = stored_store(tmp_path)
    said: list[str] = []
    with RunStore(path, lock_timeout=wait, notify=said.append) as store:
        locker = Locker(path, held)
        try:
            t0 = time.monotonic()
            if operation == "append":
                act = lambda: store.append([record("b", {"x": 2.0, "y": 3.0})])  # noqa: E731
            else:
                act = lambda: store.register_code(  # noqa: E731
                    {"code_id": "d", "version": "0", "source_hash": "h", "git_commit": None, "dirty": None},
                    {},
                )
            if ok:
                act()
            else:
                with pytest.raises(StoreLockedError) as err:
                    act()
                message = str(err.value)
                assert "\n" not in message and f"stayed locked by another process for {wait:g} s" in message
                assert err.value.exit_code == 1
            elapsed = time.monotonic() - t0
        finally:
            locker.timer.cancel()
            locker.release()
        assert said == ([f"{path} is locked by another process; waiting up to {wait:g} s"] if told else [])
        assert elapsed < (held if ok else wait) + 2.0
        ids = {i for i, _ in store.results()}
        codes = set(store.codes())
    if operation == "append":
        assert ids == ({"a", "b"} if ok else {"a"})
    else:
        assert ("d" in codes) is ok


@pytest.mark.slow
def test_cli_sweep_on_a_locked_store_says_so_waits_and_exits_1_with_nothing_written(
    tmp_path, monkeypatch
) -> None:
    sweep_file = write_sweep(tmp_path)
    out = tmp_path / "out"
    with ThreadPoolExecutor(1) as pool:
        run_sweep(load_sweep(sweep_file), out, executor=pool, summary=False)
    store = out / "t" / "runs.sqlite"
    before = {k: v for k, v in listing(out).items() if not k.endswith((".sweep.lock", "-wal", "-shm"))}
    monkeypatch.setenv("MPC_PUSH_STORE_LOCK_TIMEOUT", "1")
    locker = Locker(store, 60)
    try:
        t0 = time.monotonic()
        res = CliRunner().invoke(main, ["sweep", str(sweep_file), "--out", str(out), "--workers", "1"])
        elapsed = time.monotonic() - t0
    finally:
        locker.timer.cancel()
        locker.release()
    assert res.exit_code == 1, res.output
    flat = "".join(res.output.split())  # the console wraps long lines
    assert "".join(f"{store} is locked by another process; waiting up to 1 s".split()) in flat
    assert res.output.count("Error:") == 1 and "Traceback" not in res.output
    assert elapsed < 1 + 10.0
    after = {k: v for k, v in listing(out).items() if not k.endswith((".sweep.lock", "-wal", "-shm"))}
    assert after == before


# ---------------------------------------------------------------------------
# 5. Nothing is written through a symlink
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", SWEEP_OUTPUTS)
@pytest.mark.parametrize("target", ["file", "dangling", "folder"])
@pytest.mark.slow
def test_a_symlink_at_any_name_the_sweep_writes_is_refused_before_any_work(tmp_path, name, target) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "file").write_text("keep me\n")
    (outside / "folder").mkdir()
    out = tmp_path / "out"
    sweep = load_sweep(write_sweep(tmp_path))
    with ThreadPoolExecutor(1) as pool:
        run_sweep(sweep, out, executor=pool)  # a finished sweep folder: then the symlink is planted
        link = out / "t" / name
        if link.is_dir() and not link.is_symlink():
            import shutil

            shutil.rmtree(link)
        elif link.exists() or link.is_symlink():
            link.unlink()
        os.symlink(outside / (target if target != "dangling" else "made-by-the-sweep"), link)
        before_out, before_outside = listing(out), listing(outside)
        with pytest.raises(OutputError) as err:
            run_sweep(sweep, out, executor=pool, force=True)
    assert str(err.value).startswith(f"{link} is a symlink") and "\n" not in str(err.value)
    assert listing(outside) == before_outside
    assert listing(out) == before_out


def test_the_store_refuses_a_symlink_made_between_the_check_and_sqlite(tmp_path, monkeypatch) -> None:
    """The file is opened with O_NOFOLLOW and compared after SQLite opened it."""
    outside = tmp_path / "outside.sqlite"
    outside.write_bytes(b"")
    path = tmp_path / "runs.sqlite"
    real_connect = sqlite3.connect

    def swapping_connect(target: Any, *args: Any, **kwargs: Any) -> Any:
        os.unlink(path)
        os.symlink(outside, path)
        return real_connect(target, *args, **kwargs)

    monkeypatch.setattr(sqlite3, "connect", swapping_connect)
    with pytest.raises(OutputError, match="is a symlink"):
        RunStore(path)
    assert outside.read_bytes() == b""


def test_cli_sweep_with_the_store_linked_outside_exits_2(tmp_path) -> None:
    out = tmp_path / "out"
    (out / "t").mkdir(parents=True)
    victim = tmp_path / "victim.sqlite"
    victim.write_bytes(b"")
    os.symlink(victim, out / "t" / "runs.sqlite")
    res = CliRunner().invoke(main, ["sweep", str(write_sweep(tmp_path)), "--out", str(out), "--workers", "1"])
    assert res.exit_code == 2 and res.output.strip().count("\n") == 0, res.output
    assert "runs.sqlite is a symlink" in res.output
    assert victim.read_bytes() == b"" and sorted(os.listdir(out / "t")) == ["runs.sqlite"]


# ---------------------------------------------------------------------------
# The attacks on the real command (subprocesses)
# ---------------------------------------------------------------------------


def children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cmd = (stat.parent / "cmdline").read_bytes()
        except (OSError, IndexError):
            continue
        if int(fields[1]) == pid and b"spawn_main" in cmd:
            out.append(int(stat.parent.name))
    return out


def start(args: list[str], cwd: Path, env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*CLI, *args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )


def worker_in_a_run(pids: list[int], tmpdir: Path, timeout: float = 120) -> int:
    """A worker that is inside a run: it holds the run's unnamed log file, made in ``tmpdir``."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for pid in pids:
            try:
                fds = os.listdir(f"/proc/{pid}/fd")
                if any(os.readlink(f"/proc/{pid}/fd/{fd}").startswith(str(tmpdir)) for fd in fds):
                    return pid
            except OSError:
                continue
        time.sleep(0.02)
    pytest.fail("no worker started a run")


def busy_workers(proc: subprocess.Popen[str], n: int, timeout: float = 90) -> list[int]:
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        kids = children(proc.pid)
        if len(kids) >= n:
            return kids
        time.sleep(0.1)
    pytest.fail(
        f"no {n} workers (exit {proc.poll()}): {proc.stderr.read() if proc.poll() is not None else ''}"
    )


def sweep_at_work(tmp_path: Path) -> tuple[subprocess.Popen[str], list[int], int]:
    """A 6-run sweep on 2 workers, once a worker is inside a run: (the command, its workers, that one)."""
    sweep = write_sweep(tmp_path, "[0.0, 0.1, 0.2]", duration=LONG)
    tmpdir = tmp_path / "tmpdir"
    tmpdir.mkdir()
    env = {**os.environ, "TMPDIR": str(tmpdir)}
    proc = start(["sweep", str(sweep), "--out", "out", "--workers", "2"], tmp_path, env)
    kids = busy_workers(proc, 2)
    return proc, kids, worker_in_a_run(kids, tmpdir)


LONG = 40.0  # simulated seconds per run: long enough that a worker is found inside one


@pytest.mark.slow
@pytest.mark.skipif(not LINUX, reason="/proc and signals")
def test_kill_9_of_one_worker_costs_its_run_which_is_retried_and_the_sweep_finishes(tmp_path) -> None:
    proc, kids, running = sweep_at_work(tmp_path)
    os.kill(running, signal.SIGKILL)  # inside a run, whatever the machine's speed
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    for bad in ("Traceback", "BrokenProcessPool", "Interrupted before", "leaked"):
        assert bad not in out + err
    assert "6 runs executed" in err and "1 retried after their worker process died" in " ".join(err.split())
    rows = (tmp_path / "out" / "t" / "runs.csv").read_text().splitlines()
    assert len(rows) == 7 and all(",ok," in r for r in rows[1:])
    assert (tmp_path / "out" / "t" / "report.html").is_file()


@pytest.mark.slow
@pytest.mark.skipif(not LINUX, reason="/proc and signals")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_sweep_prints_nothing_from_its_workers_or_the_resource_tracker(tmp_path, sig) -> None:
    proc, kids, _ = sweep_at_work(tmp_path)  # the sweep is at work, whatever the machine's speed
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=60)  # EOF: every holder of the pipe is gone
    assert proc.returncode == (-9 if sig == signal.SIGKILL else 143)
    assert "leaked" not in err and "Interrupted before" not in err and "Traceback" not in err, err
    if sig == signal.SIGTERM:
        assert [ln for ln in err.splitlines() if "terminated" in ln][0].startswith(
            "terminated: the finished runs"
        )
    end = time.monotonic() + 10
    while time.monotonic() < end and any(Path(f"/proc/{k}").exists() for k in kids):
        time.sleep(0.1)
    assert not any(
        Path(f"/proc/{k}/stat").exists() and "Z" not in Path(f"/proc/{k}/stat").read_text().split()[2]
        for k in kids
    )


@pytest.mark.slow
def test_two_sweeps_of_one_file_into_one_fresh_folder_at_once(tmp_path) -> None:
    sweep = write_sweep(tmp_path, "[0.0, 0.1, 0.2]", duration=2.0)
    procs = [start(["sweep", str(sweep), "--out", "out", "--workers", "1"], tmp_path) for _ in range(2)]
    results = [(p.wait(timeout=600), *p.communicate()) for p in procs]
    codes = sorted(r[0] for r in results)
    assert codes in ([0, 0], [0, 2]), results
    for code, out, err in results:
        assert "Traceback" not in out + err
        if code == 2:
            assert (
                err.strip().splitlines()[-1].startswith("Error: ")
                and "is in use by another mpc-push sweep" in err
            )
    folder = tmp_path / "out" / "t"
    assert len((folder / "runs.csv").read_text().splitlines()) == 7
    with RunStore(folder / "runs.sqlite") as store:
        assert store.count() == 6
    assert json.loads((folder / "sweep.json").read_text())["name"] == "t"
    assert (folder / SWEEP_LOCK).is_file()


@pytest.mark.slow
@pytest.mark.skipif(not LINUX, reason="/proc and signals")
@pytest.mark.parametrize("delay", [0.1, 0.2, 0.3])
def test_a_worker_stopped_while_it_starts_prints_nothing_and_the_sweep_goes_on(tmp_path, delay) -> None:
    """Under the console script a spawned worker imports the command's main module with the
    command's argv; SIGTERM in that import must not print the command's early-exit line."""
    import shutil

    script = shutil.which("mpc-push") or shutil.which("mpc-push", path=str(Path(sys.executable).parent))
    if script is None:
        pytest.skip("the mpc-push console script is not installed")
    sweep = write_sweep(tmp_path, "[0.0]", duration=0.05)
    proc = subprocess.Popen(
        [script, "sweep", str(sweep), "--out", "out", "--workers", "1"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    end = time.monotonic() + 60
    while time.monotonic() < end and not (kids := children(proc.pid)) and proc.poll() is None:
        time.sleep(0.005)
    assert kids, proc.communicate()
    time.sleep(delay)  # measured: 0.1-0.3 s after it appears, it imports the command's cli package
    os.kill(kids[0], signal.SIGTERM)  # still importing: not yet in the pool's initializer
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "Interrupted before" not in err and "Traceback" not in err, err
    assert len((tmp_path / "out" / "t" / "runs.csv").read_text().splitlines()) == 3


@pytest.mark.parametrize(
    ("address", "reason"),
    [
        ("tcp://127.0.0.1:{free}", "Connection refused"),
        ("tcp://nosuchhost-{free}.invalid:8786", "does not resolve"),
    ],
)
def test_a_scheduler_that_cannot_be_reached_is_named_as_such_at_once(address: str, reason: str) -> None:
    """Refused or unresolvable: 'cannot connect', not 'did not answer', and well within the timeout."""
    import socket
    import time

    from mpc_push.experiments.executors import probe_scheduler
    from mpc_push.experiments.sweep import SweepError

    pytest.importorskip("distributed")
    with socket.socket() as s:  # a port that was free a moment ago: nothing listens there
        s.bind(("127.0.0.1", 0))
        free = s.getsockname()[1]
    t0 = time.monotonic()
    with pytest.raises(SweepError, match=f"cannot connect to the Dask scheduler.*{reason}"):
        probe_scheduler(address.format(free=free), timeout=7.0)
    assert time.monotonic() - t0 < 7.0
