"""Sweeps: run every run of a sweep once, resumably, and summarise them.

The pieces, one module each: a sweep file's schema
(:mod:`mpc_push.config.sweep`); its expansion into runs, each a validated
single-controller scenario with its hash
(:mod:`mpc_push.experiments.sweep_definition`); where runs execute
(:mod:`mpc_push.experiments.executors`: local processes or Dask); and, here,
the run store and the summary::

    sweep = load_sweep("configs/sweeps/mass_mismatch.yaml")   # everything validated
    outcome = run_sweep(sweep, Path("results/sweeps"), workers=2)

Finished runs are stored as ``<out>/<name>/runs/<hash>.json``
(:func:`~mpc_push.experiments.sweep_definition.run_hash`); running the sweep
again skips them.  Only the parent process writes files.  The summary
(``runs.csv`` and the report of :mod:`mpc_push.reporting.sweep`) is rebuilt
from the stored runs of the current definition each time.  The names of the
other two modules are importable from here too.
"""

from __future__ import annotations

import csv
import datetime as _dt
import io
import json
import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mpc_push.errors import OutputError
from mpc_push.experiments.executors import (
    WORKER_ENVIRONMENT,
    SweepError,
    default_workers,
    execute_run,
    local_pool,
    run_dask,
    run_local,
    run_on_executor,
    worker_environment,
)
from mpc_push.experiments.outputs import dumps_json, git_commit, inside, write_text_atomic
from mpc_push.experiments.sweep_definition import MAX_RUNS, Axis, RunSpec, Sweep, load_sweep, run_hash
from mpc_push.metrics.registry import success_metrics, timing_pattern

__all__ = [
    "MAX_RUNS",
    "WORKER_ENVIRONMENT",
    "Axis",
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
    """What :func:`run_sweep` did: where, how many runs were executed, reused, failed."""

    folder: Path
    runs: list[SweepRun]
    executed: int
    cached: int
    lost: int
    report_files: list[Path]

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
            # Same files, other scenarios: the code resolves them differently now
            # (e.g. a new scenario key spelled out with its default).
            raise OutputError(
                f"{folder} holds runs of sweep {sweep.name!r} from the same sweep and base files, "
                "but they now resolve to different scenarios (the scenario schema or its defaults "
                "changed), so no stored run matches; rerun with --force to recompute them all, "
                "or choose another --out"
            )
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


def _load_stored(path: Path, spec: RunSpec) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None  # missing or unreadable: run it (again)
    if (
        not isinstance(data, dict)
        or data.get("run_id") != spec.run_id
        or data.get("status") not in ("ok", "error")
        or not isinstance(data.get("metrics"), dict)
    ):
        return None
    return data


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
) -> SweepOutcome:
    """Run every not-yet-stored run of ``sweep``; write ``out_root/<name>/``.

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

    Raises
    ------
    OutputError
        The folder holds a different sweep (without ``force``), or is unsafe.
    SweepError
        ``scheduler`` given but Dask is not installed or not reachable.
    """
    if sum(x is not None for x in (workers, scheduler, executor)) > 1:
        raise SweepError("give one of workers, scheduler and executor")
    if workers is not None and workers < 1:
        raise SweepError(f"workers must be >= 1, got {workers}")
    folder = inside(Path(out_root), sweep.name)
    _check_folder(folder, sweep, force)
    runs_dir = folder / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    commit = git_commit()
    write_text_atomic(folder / "sweep.json", dumps_json({**sweep.definition(), "git_commit": commit}))

    results: dict[str, dict[str, Any]] = {}
    commits: dict[str, str | None] = {}  # run id -> git commit that computed it
    todo: list[RunSpec] = []
    queued: set[str] = set()
    for spec in sweep.runs:
        if spec.run_id in results or spec.run_id in queued:
            continue  # the same run twice in one grid (e.g. an axis value equal to an override)
        stored = _load_stored(runs_dir / f"{spec.run_id}.json", spec)
        if stored is not None:
            results[spec.run_id] = stored
            provenance = stored.get("provenance")
            commits[spec.run_id] = provenance.get("git_commit") if isinstance(provenance, dict) else None
        else:
            todo.append(spec)
            queued.add(spec.run_id)
    cached = len(results)
    total = cached + len(todo)
    if progress is not None:
        progress(cached, total)

    executed = lost = 0
    if todo:
        if executor is not None:
            stream, where = run_on_executor(todo, executor), type(executor).__name__
        elif scheduler is not None:
            stream, where = run_dask(todo, scheduler), f"dask {scheduler}"
        else:
            n_workers = workers or default_workers()
            stream, where = run_local(todo, n_workers), f"local x{n_workers}"
        for spec, outcome in stream:
            if outcome.pop("lost", False):
                lost += 1
            else:
                executed += 1
                record = {
                    "run_id": spec.run_id,
                    "sweep": sweep.name,
                    "controller": spec.controller,
                    "seed": spec.seed,
                    "point": [[a.key, v] for a, v in zip(sweep.axes, spec.point, strict=True)],
                    **outcome,
                    "scenario": spec.scenario_yaml,
                    "provenance": {
                        "git_commit": commit,
                        "executor": where,
                        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                    },
                }
                write_text_atomic(runs_dir / f"{spec.run_id}.json", dumps_json(record))
                commits[spec.run_id] = commit
            results[spec.run_id] = outcome
            if progress is not None:
                progress(cached + executed + lost, total)

    rows = [
        SweepRun(
            spec,
            results[spec.run_id]["status"],
            results[spec.run_id].get("error") or "",
            dict(results[spec.run_id]["metrics"]),
        )
        for spec in sweep.runs
    ]
    files: list[Path] = []
    if summary:
        write_text_atomic(folder / "runs.csv", runs_csv(sweep, rows))
        files = [folder / "runs.csv"]
        if report is not None:
            used = sorted({commits.get(r.spec.run_id) or "unknown" for r in rows if r.spec.run_id in commits})
            files += report(folder, sweep, rows, used)
    return SweepOutcome(folder, rows, executed, cached, lost, files)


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
