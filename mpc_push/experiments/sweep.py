"""Sweeps: run every run of a sweep once, resumably, and summarise them.

The pieces, one module each: a sweep file's schema
(:mod:`mpc_push.config.sweep`); its expansion into runs, each a validated
single-controller scenario with its hash
(:mod:`mpc_push.experiments.sweep_definition`); where runs execute
(:mod:`mpc_push.experiments.executors`: local processes or Dask); the run
store (:mod:`mpc_push.experiments.store`, one SQLite file); the code identity
that keys it (:mod:`mpc_push.experiments.identity`); and, here, the sweep
itself and ``runs.csv``::

    sweep = load_sweep("configs/sweeps/mass_mismatch.yaml")   # everything validated
    outcome = run_sweep(sweep, Path("results/sweeps"), workers=2)

Finished runs are stored in ``<out>/<name>/runs.sqlite``, keyed by run id
(:func:`~mpc_push.experiments.sweep_definition.run_hash`) and recording the
code that computed them; running the sweep again reuses the runs of the same
code and recomputes the others.  Only the parent process writes files.  The
summary (``runs.csv`` and the report of :mod:`mpc_push.reporting.sweep`) is
rebuilt from the stored runs of the current definition each time.  The names
of the executors module are importable from here too.
"""

from __future__ import annotations

import csv
import datetime as _dt
import io
import json
import math
import os
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mpc_push.errors import OutputError
from mpc_push.experiments.executors import (
    WORKER_ENVIRONMENT,
    CodeIdentityError,
    Notify,
    SweepError,
    capped_workers,
    default_workers,
    execute_run,
    local_pool,
    run_dask,
    run_local,
    run_on_executor,
    worker_environment,
)
from mpc_push.experiments.identity import code_identity
from mpc_push.experiments.outputs import dumps_json, git_commit, inside, package_versions, write_text_atomic
from mpc_push.experiments.store import STORE_FILE, RunRecord, RunStore, StoredResult
from mpc_push.experiments.sweep_definition import MAX_RUNS, Axis, RunSpec, Sweep, load_sweep, run_hash
from mpc_push.metrics.registry import success_metrics, timing_pattern

__all__ = [
    "MAX_RUNS",
    "WORKER_ENVIRONMENT",
    "Axis",
    "CodeIdentityError",
    "RunSpec",
    "Sweep",
    "SweepError",
    "SweepOutcome",
    "SweepRun",
    "csv_cell",
    "default_workers",
    "execute_run",
    "is_success",
    "load_sweep",
    "local_pool",
    "run_hash",
    "run_sweep",
    "runs_csv",
    "worker_environment",
]

SUCCESS_ZERO_METRICS = success_metrics()
"""A run succeeds when it completed and each of these metrics that it has is 0 (the
registry's ``success_zero`` entries, :mod:`mpc_push.metrics.registry`)."""

TIMING_METRIC = timing_pattern()
"""Metrics that measure the computer, not the controller (differ run to run): the
registry's ``timing`` entries, as a regex (``TIMING_METRIC.search(key)``)."""

# ---------------------------------------------------------------------------
# The sweep
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepRun:
    """A run of the current definition with its result (stored or just computed)."""

    spec: RunSpec
    status: str  # "ok" | "error"
    error: str
    metrics: dict[str, float | None]

    @property
    def success(self) -> bool:
        return is_success(self.status, self.metrics)


def is_success(status: str, metrics: dict[str, float | None]) -> bool:
    """Completed, no separation, and no slip or drop where the run measures them."""
    if status != "ok":
        return False
    for key in SUCCESS_ZERO_METRICS:
        if key in metrics and metrics[key] != 0:
            return False
    return "separation_time" in metrics


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did: where, how many runs were executed, reused, failed.

    ``stale`` of the ``executed`` runs were stored but computed by other code
    (:mod:`mpc_push.experiments.identity`); ``store`` is the run store's file.
    """

    folder: Path
    runs: list[SweepRun]
    executed: int
    cached: int
    lost: int
    report_files: list[Path]
    stale: int = 0
    store: Path | None = None

    @property
    def errors(self) -> int:
        return sum(r.status == "error" for r in self.runs)


ProgressCallback = Callable[[int, int], None]
"""``progress(done, total)``: once at the start (``done`` = stored runs), then per run."""

#: Writes a sweep's report: ``report(folder, sweep, rows, commits) -> files written``.
#: The reporting layer provides one (:func:`mpc_push.reporting.sweep.write_sweep_report`);
#: the experiments layer does not import it.
SweepReporter = Callable[[Path, "Sweep", Sequence["SweepRun"], Sequence[str]], list[Path]]


def _check_folder(folder: Path, sweep: Sweep, force: bool) -> None:
    marker = folder / "sweep.json"
    if marker.is_file():
        try:
            stored = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            stored = {}
        if stored.get("fingerprint") == sweep.fingerprint() or force:
            return
        if stored.get("sweep_file") == sweep.text and stored.get("base_scenario") == sweep.base_text():
            # Same files, other scenarios: the code resolves them differently now (e.g. a
            # new scenario key spelled out with its default). The same definition, so no
            # --force: the runs are recomputed by the code-aware cache and said so.
            return
        raise OutputError(
            f"{folder} holds runs of a different definition of sweep {sweep.name!r} "
            f"(from {stored.get('source', '?')}, {stored.get('runs', '?')} runs); "
            "rerun with --force "
            "to replace its summary (stored runs are kept and reused where the hash matches), "
            "or choose another --out"
        )
    if folder.exists() and not force and any(not p.name.startswith(".") for p in folder.iterdir()):
        raise OutputError(
            f"{folder} exists and is not a sweep folder (no sweep.json); choose another --out or use --force"
        )


BATCH_RUNS = 256
"""Finished runs stored per transaction (at most; see :data:`BATCH_SECONDS`)."""

BATCH_SECONDS = 2.0
"""A batch is stored at the latest this long after its first run finished."""


def _legacy_runs(folder: Path) -> bool:
    """Whether ``folder/runs/`` holds JSON run files of an mpc-push before the SQLite store."""
    try:
        with os.scandir(folder / "runs") as it:
            return any(e.name.endswith(".json") for e in it)
    except OSError:
        return False


def _plan(sweep: Sweep, stored: dict[str, str], code_id: str) -> tuple[list[RunSpec], int, Counter[str], int]:
    """Split the runs: ``(todo, reused, stale code ids -> count, not stored)``."""
    todo: list[RunSpec] = []
    seen: set[str] = set()
    reused = missing = 0
    stale: Counter[str] = Counter()
    for spec in sweep.runs:
        if spec.run_id in seen:
            continue  # the same run twice in one grid (e.g. an axis value equal to an override)
        seen.add(spec.run_id)
        code = stored.get(spec.run_id)
        if code == code_id:
            reused += 1
            continue
        todo.append(spec)
        if code is None:
            missing += 1
        else:
            stale[code] += 1
    return todo, reused, stale, missing


def _resume_line(reused: int, stale: Counter[str], missing: int, code: str) -> str:
    """One line: how many stored runs are reused, how many recomputed and why."""
    text = f"reusing {reused} stored run(s) of this code ({code})"
    if not stale and not missing:
        return text + "; nothing to recompute"
    parts = []
    if stale:
        ids = ", ".join(f"{n} by {c}" for c, n in stale.most_common(3)) + (", ..." if len(stale) > 3 else "")
        parts.append(f"{sum(stale.values())} stored by other code ({ids})")
    if missing:
        parts.append(f"{missing} not stored")
    return text + f"; computing {sum(stale.values()) + missing}: " + ", ".join(parts)


class _Batcher:
    """Collects finished runs and stores them in transactions of at most :data:`BATCH_RUNS`."""

    def __init__(self, store: RunStore, scenario_dict: str | None) -> None:
        self.store, self.scenario_dict = store, scenario_dict
        self.pending: list[RunRecord] = []
        self.since = 0.0

    def add(self, record: RunRecord) -> None:
        if not self.pending:
            self.since = time.monotonic()
        self.pending.append(record)
        if len(self.pending) >= BATCH_RUNS or time.monotonic() - self.since >= BATCH_SECONDS:
            self.flush()

    def flush(self) -> None:
        batch, self.pending = self.pending, []
        self.store.append(batch, self.scenario_dict)


def run_sweep(
    sweep: Sweep,
    out_root: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    progress: ProgressCallback | None = None,
    summary: bool = True,
    executor: Executor | None = None,
    report: SweepReporter | None = None,
    max_in_flight: int | None = None,
    notify: Notify | None = None,
) -> SweepOutcome:
    """Run every run of ``sweep`` not stored by this code; write ``out_root/<name>/``.

    Parameters
    ----------
    sweep : Sweep
        From :func:`~mpc_push.experiments.sweep_definition.load_sweep`.
    out_root : Path
        Results root; the sweep's folder is ``out_root / sweep.name``.
    workers : int, optional
        Local worker processes (default :func:`~mpc_push.experiments.executors.default_workers`).
    scheduler : str, optional
        Address of a Dask distributed scheduler; replaces the local pool.
    force : bool
        Replace the summary of a different definition stored in the folder.
    progress : callable, optional
        ``progress(done, total)``, see :data:`ProgressCallback`.
    summary : bool
        Write ``runs.csv`` and, with ``report``, the report (the benchmark times runs alone).
    executor : concurrent.futures.Executor, optional
        Run on this pool (left running) instead of a new one: several sweeps
        can share warm workers. It must be able to pickle the task
        (a process pool) or run it in place (a thread pool, for debugging).
    report : SweepReporter, optional
        Writes the report next to ``runs.csv`` when ``summary`` is true.
    max_in_flight : int, optional
        Most runs submitted and not yet returned (default
        :func:`~mpc_push.experiments.executors.in_flight_bound`: 2 per worker).
    notify : callable, optional
        ``notify(line)`` receives one-line messages: what a resume reuses and
        recomputes, the Dask dashboard's address, a legacy ``runs/`` folder.

    Raises
    ------
    OutputError
        The folder holds a different sweep (without ``force``), or is unsafe.
    SweepError
        ``scheduler`` given but Dask is not installed or not reachable; a
        worker runs other code (:class:`CodeIdentityError`; the runs finished
        before it are stored).
    """
    if sum(x is not None for x in (workers, scheduler, executor)) > 1:
        raise SweepError("give one of workers, scheduler and executor")
    if workers is not None and workers < 1:
        raise SweepError(f"workers must be >= 1, got {workers}")
    folder = inside(Path(out_root), sweep.name)
    _check_folder(folder, sweep, force)
    folder.mkdir(parents=True, exist_ok=True)
    say = notify or (lambda line: None)
    identity = code_identity()
    code_id, commit = identity.code_id, git_commit()
    write_text_atomic(
        folder / "sweep.json",
        dumps_json({**sweep.definition(), "git_commit": commit, "code": identity.as_dict()}),
    )
    if _legacy_runs(folder):
        say(
            f"{folder / 'runs'} holds JSON run files of an earlier mpc-push: not read "
            "(they record no code identity); delete the folder"
        )
    with RunStore(folder / STORE_FILE) as store:
        store.register_code(identity.as_dict(), {"versions": package_versions()})
        stored = store.stored_codes()
        todo, cached, stale, missing = _plan(sweep, stored, code_id)
        del stored
        if cached or stale:
            say(_resume_line(cached, stale, missing, identity.describe()))
        total = cached + len(todo)
        if progress is not None:
            progress(cached, total)

        executed = lost = 0
        lost_runs: dict[str, dict[str, Any]] = {}
        if todo:
            stream, where = _stream(todo, workers, scheduler, executor, code_id, max_in_flight, notify)
            batcher = _Batcher(store, store.scenario_dictionary(todo[0].scenario_yaml))
            try:
                for spec, outcome in stream:
                    if outcome.pop("lost", False):
                        lost += 1
                        lost_runs[spec.run_id] = outcome
                    else:
                        executed += 1
                        batcher.add(_record(sweep, spec, outcome, code_id, commit, where))
                    if progress is not None:
                        progress(cached + executed + lost, total)
            finally:
                close = getattr(stream, "close", None)
                if close is not None:
                    close()  # stops the executor now (cancels what has not started)
                batcher.flush()  # interrupted or refused too: what finished is kept

        results: dict[str, StoredResult] = dict(store.results(code_id))
    rows = []
    for spec in sweep.runs:
        got = results.get(spec.run_id)
        if got is not None:
            rows.append(SweepRun(spec, got.status, got.error, dict(got.metrics)))
        else:
            out = lost_runs[spec.run_id]
            rows.append(SweepRun(spec, out["status"], out["error"], dict(out["metrics"])))
    files: list[Path] = []
    if summary:
        write_text_atomic(folder / "runs.csv", runs_csv(sweep, rows))
        files = [folder / "runs.csv"]
        if report is not None:
            ids = {r.spec.run_id for r in rows}
            used = sorted({results[i].git_commit or "unknown" for i in ids if i in results})
            files += report(folder, sweep, rows, used)
    return SweepOutcome(
        folder, rows, executed, cached, lost, files, stale=sum(stale.values()), store=folder / STORE_FILE
    )


def _stream(
    todo: Sequence[RunSpec],
    workers: int | None,
    scheduler: str | None,
    executor: Executor | None,
    code_id: str,
    max_in_flight: int | None,
    notify: Notify | None,
) -> tuple[Iterator[tuple[RunSpec, dict[str, Any]]], str]:
    """The executor's stream of finished runs and its description for the record."""
    if executor is not None:
        return run_on_executor(todo, executor, code_id=code_id, max_in_flight=max_in_flight), type(
            executor
        ).__name__
    if scheduler is not None:
        return run_dask(
            todo, scheduler, code_id=code_id, max_in_flight=max_in_flight, notify=notify
        ), f"dask {scheduler}"
    n_workers, capped = capped_workers(workers, len(todo))
    if capped is not None and notify is not None:
        notify(capped)
    return run_local(todo, n_workers, code_id=code_id, max_in_flight=max_in_flight), f"local x{n_workers}"


def _record(
    sweep: Sweep, spec: RunSpec, outcome: dict[str, Any], code_id: str, commit: str | None, where: str
) -> RunRecord:
    return RunRecord(
        run_id=spec.run_id,
        code_id=code_id,
        sweep=sweep.name,
        controller=spec.controller,
        seed=spec.seed,
        point={a.key: v for a, v in zip(sweep.axes, spec.point, strict=True)},
        status=outcome["status"],
        error=outcome.get("error") or "",
        metrics=dict(outcome["metrics"]),
        scenario_yaml=spec.scenario_yaml,
        executor=where,
        created_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        git_commit=commit,
    )


# ---------------------------------------------------------------------------
# runs.csv
# ---------------------------------------------------------------------------


def csv_cell(value: Any) -> str:
    """A CSV cell: floats in ``repr`` precision, NaN and None empty, lists and mappings as JSON."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, (int, str)):
        return str(value)
    return json.dumps(value)  # a list or mapping value of an axis


def runs_csv(sweep: Sweep, rows: Sequence[SweepRun]) -> str:
    """One row per run: swept values, controller, seed, run id, status, success, error, metrics."""
    axis_cols = [k for k in sweep.axis_keys if k != "seed"]  # a swept seed is the seed column
    metric_cols = sorted({k for r in rows for k in r.metrics})
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([*axis_cols, "controller", "seed", "run_id", "status", "success", "error", *metric_cols])
    for r in rows:
        point = dict(zip(sweep.axis_keys, r.spec.point, strict=True))
        w.writerow(
            [
                *(csv_cell(point[k]) for k in axis_cols),
                r.spec.controller,
                r.spec.seed,
                r.spec.run_id,
                r.status,
                csv_cell(r.success),
                r.error,
                *(csv_cell(r.metrics.get(k)) for k in metric_cols),
            ]
        )
    return buf.getvalue()
