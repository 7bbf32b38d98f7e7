"""The sweep run store, code-aware caching, the bounded client and worker loss.

The store is one SQLite file (:mod:`mpc_push.experiments.store`); a stored run
is reused only by the same code (:mod:`mpc_push.experiments.identity`); runs
are submitted with a bounded number in flight; a Dask worker killed mid-sweep
costs nothing but time.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import sqlite3
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

from mpc_push.experiments import executors
from mpc_push.experiments import sweep as sweep_module
from mpc_push.experiments.identity import code_identity, source_hash
from mpc_push.experiments.store import RunRecord, RunStore
from mpc_push.experiments.sweep import (
    TIMING_METRIC,
    CodeIdentityError,
    SweepError,
    execute_run,
    load_sweep,
    run_sweep,
    runs_csv,
)

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "configs" / "paper_nominal.yaml"


def write_sweep(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(f"name: t\nbase: {NOMINAL}\n" + body)
    return path


def small_sweep(tmp_path: Path, values: str = "[0.5, 1.0]", duration: float = 0.05) -> Path:
    return write_sweep(
        tmp_path,
        f"controllers: [paper-desired, paper-actual]\noverrides: [duration={duration}]\n"
        f"axes:\n  - key: initial.position_error\n    values: {values}\n",
    )


def record(run_id: str, metrics: dict[str, float | None], status: str = "ok") -> RunRecord:
    return RunRecord(
        run_id=run_id,
        code_id="0.1.0+abc",
        sweep="t",
        controller="mpc",
        seed=0,
        point={"plant.params.mo": 1.5},
        status=status,
        error="" if status == "ok" else "boom",
        metrics=metrics,
        scenario_yaml=f"name: {run_id}\nduration: 1.0\n",
        executor="test",
        created_utc="2024-01-01T00:00:00+00:00",
        git_commit="abc-dirty",
    )


# ---------------------------------------------------------------------------
# The store
# ---------------------------------------------------------------------------


def test_the_store_round_trips_runs_and_keeps_one_row_per_run_id(tmp_path: Path) -> None:
    path = tmp_path / "runs.sqlite"
    with RunStore(path) as store:
        key = store.scenario_dictionary("name: base\nduration: 1.0\n")
        store.append([record("a", {"x": 1.5, "y": None}), record("b", {"x": 2.0}, "error")], key)
        store.append([record("a", {"x": 3.0, "z": 0.25})], key)  # the same run again: replaced
        assert store.count() == 2 and store.stored_codes() == {"a": "0.1.0+abc", "b": "0.1.0+abc"}
        got = dict(store.results())
        assert got["a"].metrics == {"x": 3.0, "z": 0.25}  # no stale "y" left
        assert got["b"].metrics == {"x": 2.0} and (got["b"].status, got["b"].error) == ("error", "boom")
        assert store.scenario("a") == "name: a\nduration: 1.0\n"
        assert dict(store.results("other code")) == {}
    with RunStore(path) as store:  # reopened: the same content
        store.append([record("c", {"x": 1.0, "y": None})])  # no dictionary
        got = dict(store.results())
        assert got["c"].metrics == {"x": 1.0, "y": None}  # present-but-None stays distinct from absent
        assert store.scenario("c") == "name: c\nduration: 1.0\n" and store.scenario("b").startswith("name: b")
    with sqlite3.connect(path) as db:  # a plain table for pandas/polars: SELECT * FROM runs_table
        cur = db.execute("SELECT run_id, status, x, y, z FROM runs_table ORDER BY run_id")
        assert cur.fetchall() == [
            ("a", "ok", 3.0, None, 0.25),
            ("b", "error", 2.0, None, None),
            ("c", "ok", 1.0, None, None),
        ]
        assert db.execute("PRAGMA journal_mode").fetchone() == ("wal",)


def test_a_batch_is_stored_whole_or_not_at_all(tmp_path: Path) -> None:
    with RunStore(tmp_path / "runs.sqlite") as store:
        store.append([record("a", {"x": 1.0})])
        bad = dataclasses.replace(record("b", {"x": 1.0}), status="maybe")  # violates the CHECK
        with pytest.raises(sqlite3.IntegrityError):
            store.append([record("c", {"x": 1.0, "new": 2.0}), bad])
        assert store.stored_codes() == {"a": "0.1.0+abc"}
        store.append([record("d", {"new": 2.0})])  # the rolled-back column is added again
        assert dict(store.results())["d"].metrics == {"new": 2.0}


class _FullDisk:
    """A connection whose inserts fail as SQLite does on a full disk; everything else passes."""

    def __init__(self, db: sqlite3.Connection) -> None:
        self._db = db

    def executemany(self, *args: Any) -> None:
        exc = sqlite3.OperationalError("database or disk is full")
        exc.sqlite_errorname = "SQLITE_FULL"  # type: ignore[attr-defined]
        raise exc

    def __getattr__(self, name: str) -> Any:
        return getattr(self._db, name)


def test_a_full_disk_while_storing_is_a_machine_error_and_keeps_the_stored_runs(tmp_path: Path) -> None:
    from mpc_push.experiments.store import StoreWriteError

    with RunStore(tmp_path / "runs.sqlite") as store:
        store.append([record("a", {"x": 1.0})])
        real = store._db
        store._db = _FullDisk(real)  # type: ignore[assignment]
        with pytest.raises(StoreWriteError) as err:
            store.append([record("b", {"x": 2.0})])
        store._db = real
        assert err.value.exit_code == 1  # the machine, not the input (exit 2)
        text = str(err.value)
        assert "SQLITE_FULL" in text and "rerun the same command to resume" in text
        assert "delete" not in text  # deleting would lose the stored runs
        assert store.stored_codes() == {"a": "0.1.0+abc"}


def test_runs_csv_from_the_store_equals_runs_csv_from_the_fresh_runs(tmp_path: Path) -> None:
    sweep = load_sweep(small_sweep(tmp_path))
    with ThreadPoolExecutor(2) as pool:
        fresh = run_sweep(sweep, tmp_path / "out", executor=pool)
        again = run_sweep(sweep, tmp_path / "out", executor=pool)
    assert (again.executed, again.cached) == (0, 4)
    assert runs_csv(sweep, again.runs) == runs_csv(sweep, fresh.runs)
    assert (tmp_path / "out" / "t" / "runs.csv").read_text() == runs_csv(sweep, fresh.runs)


# ---------------------------------------------------------------------------
# Code identity
# ---------------------------------------------------------------------------


def test_the_code_identity_hashes_the_package_sources(tmp_path: Path) -> None:
    ident = code_identity()
    assert ident.code_id.startswith(f"{ident.version}+") and len(ident.code_id.split("+")[1]) == 16
    assert set(ident.engines) == {"numpy", "scipy", "osqp", "daqp", "mujoco"}
    # another release of any one engine is another identity; the same engines, the same one
    assert dataclasses.replace(ident, engines=dict(ident.engines)).code_id == ident.code_id
    for name in ident.engines:
        moved = dataclasses.replace(ident, engines={**ident.engines, name: ident.engines[name] + ".post1"})
        assert moved.code_id != ident.code_id, name
    assert dataclasses.replace(ident, source_hash="0" * 64).code_id != ident.code_id
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sub" / "b.py").write_text("y = 2\n")
    (pkg / "notes.md").write_text("not code")
    h = source_hash(pkg)
    (pkg / "notes.md").write_text("changed, still not code")
    assert source_hash(pkg) == h
    (pkg / "sub" / "b.py").write_text("y = 3\n")
    assert source_hash(pkg) != h


def test_a_changed_code_identity_recomputes_the_stored_runs_and_says_why(tmp_path: Path, monkeypatch) -> None:
    sweep = load_sweep(small_sweep(tmp_path))
    out = tmp_path / "out"
    lines: list[str] = []
    with ThreadPoolExecutor(2) as pool:  # in-process workers: their identity can be patched too
        first = run_sweep(sweep, out, executor=pool, summary=False, notify=lines.append)
        assert (first.executed, first.cached, first.stale) == (4, 0, 0) and lines == []
        real = code_identity()
        upgraded = dataclasses.replace(real, version="9.9.9")
        monkeypatch.setattr(sweep_module, "code_identity", lambda: upgraded)
        monkeypatch.setattr(executors, "worker_code_id", lambda: upgraded.code_id)
        second = run_sweep(sweep, out, executor=pool, summary=False, notify=lines.append)
    assert (second.executed, second.cached, second.stale) == (4, 0, 4)
    assert lines == [
        f"reusing 0 stored runs of this code ({upgraded.describe()}); "
        f"computing 4: 4 stored by other code (4 by {real.code_id})"
    ]
    with RunStore(second.store) as store:  # one row per run, now of the new code
        assert set(store.stored_codes().values()) == {upgraded.code_id} and store.count() == 4
        assert set(store.codes()) == {real.code_id, upgraded.code_id}


def test_a_partial_resume_says_how_many_it_computes(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with ThreadPoolExecutor(2) as pool:
        run_sweep(load_sweep(small_sweep(tmp_path)), out, executor=pool, summary=False)
        lines: list[str] = []
        wider = load_sweep(small_sweep(tmp_path, "[0.5, 1.0, 1.5]"))
        outcome = run_sweep(wider, out, executor=pool, summary=False, force=True, notify=lines.append)
    assert (outcome.executed, outcome.cached) == (2, 4)
    assert (
        len(lines) == 1
        and lines[0].startswith("reusing 4 stored runs")
        and "computing 2: 2 not stored" in lines[0]
    )


def test_a_worker_of_other_code_refuses_the_run_and_the_sweep_stops(tmp_path: Path, monkeypatch) -> None:
    with pytest.raises(
        CodeIdentityError, match=r"runs mpc-push code .*, the client 0\.0\.0\+0000: install the same"
    ):
        execute_run("name: x\n", "paper-desired", "0.0.0+0000")
    sweep = load_sweep(small_sweep(tmp_path))
    monkeypatch.setattr(executors, "worker_code_id", lambda: "0.0.0+0000")
    with (
        ThreadPoolExecutor(1) as pool,
        pytest.raises(SweepError, match="install the same mpc-push on every worker"),
    ):
        run_sweep(sweep, tmp_path / "out", executor=pool, summary=False)


def test_an_old_json_runs_folder_is_named_and_not_read(tmp_path: Path) -> None:
    sweep = load_sweep(small_sweep(tmp_path))
    legacy = tmp_path / "out" / "t" / "runs"
    legacy.mkdir(parents=True)
    (legacy / f"{sweep.runs[0].run_id}.json").write_text("{}")
    lines: list[str] = []
    with ThreadPoolExecutor(2) as pool:
        outcome = run_sweep(
            sweep, tmp_path / "out", executor=pool, summary=False, force=True, notify=lines.append
        )
    assert outcome.executed == 4 and lines == [
        f"{legacy} holds JSON run files of an earlier mpc-push: not read (they record no code identity); "
        "delete the folder"
    ]


# ---------------------------------------------------------------------------
# The bounded client
# ---------------------------------------------------------------------------


class CountingPool(ThreadPoolExecutor):
    """A thread pool that records the most futures submitted and not yet done."""

    def __init__(self, workers: int) -> None:
        super().__init__(workers)
        self._lock = threading.Lock()
        self.outstanding = self.most = self.submitted = 0

    def submit(self, fn: Any, /, *args: Any, **kwargs: Any) -> Future[Any]:
        with self._lock:
            self.outstanding += 1
            self.submitted += 1
            self.most = max(self.most, self.outstanding)
        fut = super().submit(fn, *args, **kwargs)
        fut.add_done_callback(self._done)
        return fut

    def _done(self, _: Future[Any]) -> None:
        with self._lock:
            self.outstanding -= 1


def fake_run(scenario_yaml: str, controller: str, code_id: str | None = None) -> dict[str, Any]:
    return {
        "status": "ok",
        "error": "",
        "metrics": {"separation_time": 0.0, "wall_time": 0.0},
        "wall_time": 0.0,
    }


@pytest.mark.slow
@pytest.mark.parametrize("bound", [None, 3])
def test_the_client_holds_a_bounded_number_of_runs_whatever_the_sweep_size(
    tmp_path: Path, monkeypatch, bound: int | None
) -> None:
    monkeypatch.setattr(executors, "execute_run", fake_run)  # tiny runs: the client is what is measured
    monkeypatch.setattr(sweep_module, "BATCH_RUNS", 16)
    sweep = load_sweep(
        write_sweep(
            tmp_path,
            "controllers: [paper-desired, paper-actual]\noverrides: [duration=0.01]\n"
            "axes:\n  - key: initial.position_error\n    linspace: [0.0, 0.3, 150]\n",
        )
    )
    assert len(sweep.runs) == 300
    with CountingPool(2) as pool:
        outcome = run_sweep(sweep, tmp_path / "out", executor=pool, summary=False, max_in_flight=bound)
    assert outcome.executed == pool.submitted == 300
    assert pool.most <= (bound or executors.IN_FLIGHT_PER_WORKER * 2)
    with RunStore(outcome.store) as store:
        assert store.count() == 300


def test_in_flight_bound_rejects_nonsense() -> None:
    assert executors.in_flight_bound(4) == 8 and executors.in_flight_bound(4, 1) == 1
    with pytest.raises(SweepError, match="max_in_flight must be >= 1, got 0"):
        executors.in_flight_bound(4, 0)


def test_the_dashboard_link_is_reported_when_the_scheduler_serves_one() -> None:
    class WithDashboard:
        dashboard_link = "http://10.0.0.1:8787/status"

    class WithoutDashboard:
        @property
        def dashboard_link(self) -> str:
            raise KeyError("dashboard")

    assert executors.dashboard_link(WithDashboard()) == "http://10.0.0.1:8787/status"
    assert executors.dashboard_link(WithoutDashboard()) is None


# ---------------------------------------------------------------------------
# A Dask worker killed mid-sweep
# ---------------------------------------------------------------------------


def comparable(runs: Any) -> list[tuple[str, str, dict[str, Any]]]:
    return [
        (r.spec.run_id, r.status, {k: v for k, v in r.metrics.items() if not TIMING_METRIC.search(k)})
        for r in runs
    ]


@pytest.mark.slow
def test_a_dask_sweep_whose_worker_is_killed_completes_with_every_run_once(tmp_path: Path) -> None:
    from distributed import Client, LocalCluster

    path = write_sweep(
        tmp_path,
        "controllers: [paper-desired, paper-actual]\nrepetitions: 2\n"
        "overrides: [duration=0.3, sensors.position_noise=1.0e-4]\n"
        "axes:\n  - key: initial.position_error\n    values: [-0.1, 0.0, 0.1, 0.2, 0.3, 0.4]\n",
    )
    sweep = load_sweep(path)
    undisturbed = run_sweep(sweep, tmp_path / "local", workers=2, summary=False)
    killed: list[int] = []
    with (
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        Client(cluster, set_as_default=False) as client,
    ):
        pids = sorted(client.run(os.getpid).values())

        def progress(done: int, total: int) -> None:
            if done >= 4 and not killed:
                os.kill(pids[0], signal.SIGKILL)  # the worker process, not its nanny
                killed.append(done)

        dask = run_sweep(
            sweep, tmp_path / "dask", scheduler=cluster.scheduler_address, summary=False, progress=progress
        )
        assert killed and killed[0] < len(sweep.runs)  # killed mid-sweep
        assert pids[0] not in client.run(os.getpid).values()
    assert (dask.executed, dask.lost) == (24, 0)
    assert comparable(dask.runs) == comparable(undisturbed.runs)
    with sqlite3.connect(dask.store) as db:
        assert db.execute("SELECT COUNT(*), COUNT(DISTINCT run_id) FROM runs").fetchone() == (24, 24)


@pytest.mark.slow
def test_the_summary_holds_a_few_bytes_per_run_whatever_the_sweep_size(tmp_path: Path, monkeypatch) -> None:
    """Resume and summary (plan, results table, runs.csv streamed from the store): Python
    allocations grow by far less than a row of runs.csv per run (bounded by count, not time)."""
    import tracemalloc

    monkeypatch.setattr(executors, "execute_run", fake_run)
    peaks = {}
    for n in (200, 1600):
        folder = tmp_path / str(n)
        folder.mkdir()
        sweep = load_sweep(
            write_sweep(
                folder,
                "controllers: [paper-desired, paper-actual]\noverrides: [duration=0.01]\n"
                f"axes:\n  - key: initial.position_error\n    linspace: [0.0, 0.3, {n // 2}]\n",
            )
        )
        with ThreadPoolExecutor(2) as pool:
            run_sweep(sweep, folder / "out", executor=pool, summary=False)
            tracemalloc.start()
            outcome = run_sweep(sweep, folder / "out", executor=pool)
            peaks[n] = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
        assert (outcome.executed, outcome.cached, outcome.errors) == (0, n, 0)
        rows = (outcome.folder / "runs.csv").read_text().splitlines()
        assert len(rows) == n + 1
        assert [r.split(",")[3] for r in rows[1:4]] == [r.run_id for r in sweep.runs[:3]]
    per_run = (peaks[1600] - peaks[200]) / 1400
    assert per_run < 200, f"{per_run:.0f} bytes of Python allocations per run"
