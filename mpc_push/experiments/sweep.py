"""Sweeps: one base scenario, axes over any key path, every point x controller x seed.

A sweep file (see ``docs/sweeps.md``) names a base scenario, ``overrides``
applied to it, ``axes`` whose values are combined as a grid, the
controllers and the seeds.  Each run's scenario is built by the scenario
layer itself, base file + ``overrides`` + the point's axis values + ``seed``,
as ``--set`` items (:func:`mpc_push.config.scenario.parse_scenario`), so an axis
value is read and validated exactly like the same value in a scenario file::

    sweep = load_sweep("configs/sweeps/mass_mismatch.yaml")   # everything validated
    outcome = run_sweep(sweep, Path("results/sweeps"), workers=2)

A run is identified by :func:`run_hash`: the SHA-256 of its resolved scenario
(reduced to its one controller) and the controller's name.  Finished runs
are stored as ``<out>/<name>/runs/<hash>.json``; running the sweep again
skips them.  Workers receive only the scenario's YAML text and the
controller's name (:func:`execute_run`) and return a plain dict, so the same
function runs in a local spawn-started process pool or on a Dask cluster.

Only the parent process writes files.  The summary (``runs.csv`` and the
report of :mod:`mpc_push.reporting.sweep`) is rebuilt from the stored runs of
the current definition each time.
"""

from __future__ import annotations

import csv
import datetime as _dt
import difflib
import hashlib
import io
import itertools
import json
import math
import multiprocessing
import os
import re
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from concurrent.futures import as_completed as _futures_as_completed
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mpc_push.config.safe_yaml import Document, KeyPath, describe, format_path, read_yaml_file
from mpc_push.config.scenario import NAME_PATTERN, Scenario, apply_overrides, parse_scenario
from mpc_push.errors import ConfigError, MpcPushError, OutputError
from mpc_push.experiments.outputs import dumps_json, git_commit, inside, write_text_atomic
from mpc_push.experiments.processes import worker_initializer

__all__ = [
    "Axis",
    "RunSpec",
    "Sweep",
    "SweepError",
    "SweepOutcome",
    "SweepRun",
    "default_workers",
    "execute_run",
    "is_success",
    "load_sweep",
    "local_pool",
    "run_hash",
    "run_sweep",
    "csv_cell",
    "runs_csv",
]

MAX_RUNS = 100_000
"""Most runs one sweep may expand to (points x controllers x seeds)."""

SUCCESS_ZERO_METRICS = ("separation_time", "slip_time", "dropped")
"""A run succeeds when it completed and each of these metrics that it has is 0."""

TIMING_METRIC = re.compile(r"(^|\.)wall_time$|_us_|run_time")
"""Metrics that measure the computer, not the controller (differ run to run)."""

_TOP_KEYS = (
    "name",
    "description",
    "base",
    "controllers",
    "seeds",
    "repetitions",
    "seed",
    "overrides",
    "axes",
    "metrics",
)
_AXIS_KEYS = ("key", "values", "linspace", "random", "count")
_AXIS_KINDS = ("values", "linspace", "random")
_DISTRIBUTIONS = ("uniform", "normal")
_NAME = re.compile(NAME_PATTERN)


class SweepError(MpcPushError):
    """A sweep cannot be executed as asked (e.g. no Dask, scheduler unreachable)."""


# ---------------------------------------------------------------------------
# The definition
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Axis:
    """One swept key path and its values, in order (after expansion)."""

    key: str
    values: tuple[Any, ...]
    kind: str  # "values" | "linspace" | "random"

    @property
    def numeric(self) -> bool:
        """True when every value is a number (not a bool): plotted on a numeric x axis."""
        return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in self.values)


@dataclass(frozen=True)
class RunSpec:
    """One run: what a worker needs (``scenario_yaml``, ``controller``) and its labels."""

    run_id: str
    point: tuple[Any, ...]  # one value per axis, in axis order
    controller: str
    seed: int
    scenario_yaml: str


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file; :meth:`runs` holds every run, each scenario validated."""

    name: str
    description: str
    source: Path
    text: str
    base: Path
    controllers: tuple[str, ...]
    seeds: tuple[int, ...]
    overrides: tuple[str, ...]
    axes: tuple[Axis, ...]
    seed: int
    metrics: tuple[str, ...]
    runs: tuple[RunSpec, ...] = field(repr=False)

    @property
    def axis_keys(self) -> tuple[str, ...]:
        return tuple(a.key for a in self.axes)

    @property
    def points(self) -> list[tuple[Any, ...]]:
        """The grid: the cartesian product of the axes' values (one empty point if no axes)."""
        return list(itertools.product(*(a.values for a in self.axes)))

    def fingerprint(self) -> str:
        """Identity of the definition: axis keys and runs (hash, controller, seed) in order."""
        data = {
            "axes": list(self.axis_keys),
            "runs": [[r.run_id, r.controller, r.seed] for r in self.runs],
        }
        return hashlib.sha256(json.dumps(data, separators=(",", ":")).encode()).hexdigest()

    def definition(self) -> dict[str, Any]:
        """What ``sweep.json`` records: the expanded definition and the file it came from."""
        return {
            "name": self.name,
            "description": self.description,
            "source": str(self.source),
            "base": str(self.base),
            "controllers": list(self.controllers),
            "seeds": list(self.seeds),
            "overrides": list(self.overrides),
            "seed": self.seed,
            "axes": [{"key": a.key, "kind": a.kind, "values": list(a.values)} for a in self.axes],
            "runs": len(self.runs),
            "fingerprint": self.fingerprint(),
            "sweep_file": self.text,
            "base_scenario": _base_text(self.base),
        }


def run_hash(scenario_yaml: str, controller: str) -> str:
    """SHA-256 (hex) of a resolved scenario's YAML and the controller's name."""
    return hashlib.sha256(f"{scenario_yaml}\ncontroller: {controller}\n".encode()).hexdigest()


class _Reader:
    """Typed access to a parsed sweep file; every complaint names file:line key."""

    def __init__(self, doc: Document) -> None:
        self.doc = doc

    def line(self, path: KeyPath, *, key_line: bool = False) -> int | None:
        for n in range(len(path), -1, -1):
            origin = self.doc.origins.get(path[:n])
            if origin is not None:
                return origin.key_line if key_line else origin.value_line
        return None

    def fail(self, path: KeyPath, message: str, *, key_line: bool = False) -> ConfigError:
        return ConfigError(
            message,
            source=self.doc.source,
            line=self.line(path, key_line=key_line),
            key=format_path(path) or None,
        )

    def check_keys(self, node: dict[str, Any], path: KeyPath, allowed: Sequence[str]) -> None:
        for key in node:
            if key not in allowed:
                close = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.5)
                hint = (
                    f"unknown key, did you mean {close[0]!r}?"
                    if close
                    else "unknown key; expected one of: " + ", ".join(allowed)
                )
                raise self.fail(path + (key,), hint, key_line=True)

    def string(self, node: Any, path: KeyPath) -> str:
        if not isinstance(node, str):
            raise self.fail(path, f"expected a string, got {describe(node)}")
        return node

    def integer(self, node: Any, path: KeyPath, minimum: int) -> int:
        if isinstance(node, bool) or not isinstance(node, int):
            raise self.fail(path, f"expected an integer, got {describe(node)}")
        if node < minimum:
            raise self.fail(path, f"must be >= {minimum}, got {node}")
        return node

    def number(self, node: Any, path: KeyPath) -> float:
        if isinstance(node, bool) or not isinstance(node, (int, float)):
            raise self.fail(path, f"expected a number, got {describe(node)}")
        return float(node)

    def items(self, node: Any, path: KeyPath, *, min_length: int = 1) -> tuple[Any, ...]:
        if not isinstance(node, tuple):
            raise self.fail(path, f"expected a list, got {describe(node)}")
        if len(node) < min_length:
            raise self.fail(path, f"expected at least {min_length} item(s), got {len(node)}")
        return node

    def unique(self, values: Sequence[Any], path: KeyPath) -> None:
        seen: dict[str, int] = {}
        for i, v in enumerate(values):
            token = json.dumps(v, sort_keys=True)
            if token in seen:
                raise self.fail(path + (i,), f"duplicate of item {seen[token]} ({_show(v)})")
            seen[token] = i


def _show(value: Any) -> str:
    """A value as the sweep file would spell it (JSON is a subset of our YAML)."""
    return json.dumps(value)


def _override(key: str, value: Any) -> str:
    """``key=value`` for the scenario layer's ``--set`` reader; JSON text is valid flow YAML."""
    return f"{key}={_show(value)}"


def _clean_float(x: float) -> float:
    """``0.30000000000000004`` -> ``0.3``: linspace points rounded to 12 significant digits."""
    return float(f"{x:.12g}")


def _axis_values(
    r: _Reader, node: dict[str, Any], path: KeyPath, index: int, sweep_seed: int
) -> tuple[str, tuple[Any, ...]]:
    kinds = [k for k in _AXIS_KINDS if k in node]
    if len(kinds) != 1:
        raise r.fail(
            path,
            "give exactly one of values, linspace, random"
            + (f", got {' and '.join(kinds)}" if kinds else ""),
            key_line=True,
        )
    kind = kinds[0]
    if "count" in node and kind != "random":
        raise r.fail(path + ("count",), "count belongs to random draws only", key_line=True)
    here = path + (kind,)
    if kind == "values":
        values = r.items(node["values"], here)
        r.unique(values, here)
        return kind, tuple(values)
    if kind == "linspace":
        spec = r.items(node["linspace"], here)
        if len(spec) != 3:
            raise r.fail(here, f"expected [start, stop, count], got a list of {len(spec)} items")
        a, b = r.number(spec[0], here + (0,)), r.number(spec[1], here + (1,))
        n = r.integer(spec[2], here + (2,), 2)
        if a == b:
            raise r.fail(here, f"start and stop are equal ({a!r}): use values: [{a!r}]")
        ints = all(isinstance(x, int) for x in spec[:2]) and (spec[1] - spec[0]) % (n - 1) == 0
        if ints:  # integer end points on an integer step stay integers (e.g. a horizon)
            step = (spec[1] - spec[0]) // (n - 1)
            return kind, tuple(spec[0] + i * step for i in range(n))
        return kind, tuple(_clean_float(x) for x in np.linspace(a, b, n))
    # random
    spec = node["random"]
    if not isinstance(spec, dict):
        raise r.fail(here, f"expected a mapping like {{uniform: [a, b]}}, got {describe(spec)}")
    r.check_keys(spec, here, _DISTRIBUTIONS)
    if len(spec) != 1:
        raise r.fail(here, "give exactly one distribution: uniform: [low, high] or normal: [mean, std]")
    if "count" not in node:
        raise r.fail(path, "random draws need count: the number of values to draw", key_line=True)
    count = r.integer(node["count"], path + ("count",), 1)
    ((dist, params),) = spec.items()
    ppath = here + (dist,)
    params = r.items(params, ppath)
    if len(params) != 2:
        raise r.fail(ppath, f"expected 2 numbers, got a list of {len(params)} items")
    p0, p1 = r.number(params[0], ppath + (0,)), r.number(params[1], ppath + (1,))
    # One generator per axis from (sweep seed, axis index): adding or reordering
    # another axis never changes this axis's draws.
    rng = np.random.default_rng([sweep_seed, index])
    if dist == "uniform":
        if not p1 > p0:
            raise r.fail(ppath, f"expected low < high, got [{p0!r}, {p1!r}]")
        draws = rng.uniform(p0, p1, count)
    else:
        if not p1 > 0:
            raise r.fail(ppath + (1,), f"the standard deviation must be > 0, got {p1!r}")
        draws = rng.normal(p0, p1, count)
    return kind, tuple(sorted(float(x) for x in draws))  # sorted: tables and plots read in order


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file and every scenario it expands to.

    Raises
    ------
    ConfigError
        Naming the sweep file, the line and the key (``axes[1].key`` ...);
        a problem inside the base scenario names the base file too.
    """
    source = Path(path)
    doc = read_yaml_file(source)
    r = _Reader(doc)
    top = doc.value
    if not isinstance(top, dict):
        raise r.fail((), f"expected a mapping of keys (name, base, axes, ...), got {describe(top)}")
    r.check_keys(top, (), _TOP_KEYS)
    for required in ("name", "base"):
        if required not in top:
            raise r.fail((), f"required key {required!r} is missing")
    name = r.string(top["name"], ("name",))
    if not _NAME.fullmatch(name) or len(name) > 64:
        raise r.fail(("name",), f"names must match [A-Za-z0-9_-]+ (at most 64 characters), got {name!r}")
    description = r.string(top.get("description", ""), ("description",))
    base_text = r.string(top["base"], ("base",))
    base = Path(os.path.normpath(source.parent / base_text))  # absolute stays absolute
    sweep_seed = r.integer(top.get("seed", 0), ("seed",), 0)

    if "seeds" in top and "repetitions" in top:
        raise r.fail(("repetitions",), "give seeds or repetitions, not both", key_line=True)
    seeds: tuple[int, ...] | None = None
    if "seeds" in top:
        items = r.items(top["seeds"], ("seeds",))
        seeds = tuple(r.integer(s, ("seeds", i), 0) for i, s in enumerate(items))
        r.unique(seeds, ("seeds",))
    elif "repetitions" in top:
        seeds = tuple(range(r.integer(top["repetitions"], ("repetitions",), 1)))

    overrides = tuple(
        r.string(o, ("overrides", i))
        for i, o in enumerate(r.items(top.get("overrides", ()), ("overrides",), min_length=0))
    )
    metrics = tuple(
        r.string(m, ("metrics", i))
        for i, m in enumerate(r.items(top.get("metrics", ()), ("metrics",), min_length=0))
    )

    # The base and the overrides, each override checked on its own line.
    try:
        base_doc = read_yaml_file(base)
    except ConfigError as exc:
        raise r.fail(("base",), f"cannot read the base scenario: {exc}") from None
    base_body = base_doc.value if isinstance(base_doc.value, dict) else {}
    tree: dict[str, Any] = dict(base_body)
    for i, item in enumerate(overrides):
        try:
            tree = apply_overrides(tree, [item])
        except ConfigError as exc:
            raise r.fail(("overrides", i), _inner(exc)) from None
    base_yaml = _base_text(base)
    try:
        resolved = parse_scenario(base_yaml, str(base), overrides)
    except ConfigError as exc:
        raise _blame(r, exc, base, overrides, ("overrides",)) from None

    # Axes: key path first (on the key's line), then each value (on its line).
    axes: list[Axis] = []
    axis_nodes = r.items(top.get("axes", ()), ("axes",), min_length=0)
    for i, node in enumerate(axis_nodes):
        apath: KeyPath = ("axes", i)
        if not isinstance(node, dict):
            raise r.fail(
                apath,
                f"expected a mapping with key and values/linspace/random, got {describe(node)}",
            )
        r.check_keys(node, apath, _AXIS_KEYS)
        if "key" not in node:
            raise r.fail(
                apath,
                "required key 'key' is missing (a scenario key path, e.g. plant.params.mo)",
                key_line=True,
            )
        key = r.string(node["key"], apath + ("key",))
        if key in (a.key for a in axes):
            raise r.fail(apath + ("key",), f"{key!r} is already swept by an earlier axis")
        if key == "seed" and seeds is not None:
            raise r.fail(apath + ("key",), "the seed is swept by seeds/repetitions already: drop one")
        try:
            apply_overrides(tree, [f"{key}=null"])  # the key path alone, no value validation
        except ConfigError as exc:
            raise r.fail(apath + ("key",), _inner(exc)) from None
        kind, values = _axis_values(r, node, apath, i, sweep_seed)
        for j, value in enumerate(values):
            vpath = apath + ((kind, j) if kind == "values" else (kind,))
            try:
                parse_scenario(base_yaml, str(base), (*overrides, _override(key, value)))
            except ConfigError as exc:
                message = _inner(exc) if kind == "values" else f"value {_show(value)}: {_inner(exc)}"
                raise r.fail(vpath, message) from None
        axes.append(Axis(key, values, kind))

    # Controllers.
    if "controllers" in top:
        cpath: KeyPath = ("controllers",)
        names = tuple(r.string(c, cpath + (i,)) for i, c in enumerate(r.items(top["controllers"], cpath)))
        r.unique(names, cpath)
        for i, n in enumerate(names):
            if n not in resolved.controllers:
                close = difflib.get_close_matches(n, list(resolved.controllers), n=1, cutoff=0.5)
                raise r.fail(
                    cpath + (i,),
                    f"no controller named {n!r} in the base"
                    + (f", did you mean {close[0]!r}?" if close else "")
                    + f" (it has: {', '.join(resolved.controllers)})",
                )
        controllers = names
    else:
        controllers = tuple(resolved.controllers)

    n_points = math.prod(len(a.values) for a in axes)
    n_runs = n_points * len(controllers) * (len(seeds) if seeds is not None else 1)
    if n_runs > MAX_RUNS:
        raise r.fail(("axes",), f"expands to {n_runs} runs, more than {MAX_RUNS}: split the sweep")

    # Every run, validated as a whole (values valid alone may clash together).
    runs: list[RunSpec] = []
    seed_list: list[int | None] = list(seeds) if seeds is not None else [None]
    for point in itertools.product(*(a.values for a in axes)):
        point_sets = [_override(a.key, v) for a, v in zip(axes, point, strict=True)]
        scenarios = []
        for s in seed_list:
            items = (*overrides, *point_sets, *(() if s is None else (f"seed={s}",)))
            try:
                scenarios.append(parse_scenario(base_yaml, str(base), items))
            except ConfigError as exc:
                where = ", ".join(f"{a.key}={_show(v)}" for a, v in zip(axes, point, strict=True))
                raise r.fail(
                    ("axes",),
                    f"the point {where}"
                    + (f" with seed {s}" if s is not None else "")
                    + f" is not a valid scenario: {_inner(exc)}",
                    key_line=True,
                ) from None
        for c in controllers:  # order: point, controller, seed
            for scenario in scenarios:
                yaml_text = _single_controller(scenario, c).to_yaml()
                runs.append(RunSpec(run_hash(yaml_text, c), tuple(point), c, scenario.seed, yaml_text))
    used_seeds = tuple(dict.fromkeys(run.seed for run in runs))
    return Sweep(
        name=name,
        description=description,
        source=source,
        text=_base_text(source),
        base=base,
        controllers=controllers,
        seeds=used_seeds,
        overrides=overrides,
        axes=tuple(axes),
        seed=sweep_seed,
        metrics=metrics,
        runs=tuple(runs),
    )


def _base_text(path: Path) -> str:
    return path.read_bytes().decode("utf-8-sig")


def _single_controller(scenario: Scenario, name: str) -> Scenario:
    """The scenario with only controller ``name``: a run of it is the same run
    (one controller at a time, same seed), and its hash ignores the others."""
    return scenario.model_copy(update={"controllers": {name: scenario.controllers[name]}})


def _inner(exc: ConfigError) -> str:
    """A scenario-layer error without its ``--set`` prefix: ``key: message``."""
    if exc.source == "--set":
        return f"{exc.key}: {exc.detail}" if exc.key else exc.detail
    return str(exc)


def _blame(r: _Reader, exc: ConfigError, base: Path, overrides: Sequence[str], path: KeyPath) -> ConfigError:
    """Point a scenario error at the override that caused it, or at ``base``."""
    if exc.source == "--set":
        key = exc.key or ""
        for i in range(len(overrides) - 1, -1, -1):
            k = overrides[i].partition("=")[0].strip()
            if key == k or key.startswith(k + ".") or key.startswith(k + "["):
                return r.fail(path + (i,), _inner(exc))
        return r.fail(path, _inner(exc), key_line=True)
    return r.fail(("base",), f"the base scenario is invalid: {exc}")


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


def _run_executor(specs: Sequence[RunSpec], pool: Executor) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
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
    Pass it to :func:`run_sweep` as ``executor`` to share it between sweeps;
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


def _run_local(specs: Sequence[RunSpec], workers: int) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
    pool = local_pool(workers)
    clean = False
    try:
        yield from _run_executor(specs, pool)
        clean = True
    finally:
        pool.shutdown(wait=clean, cancel_futures=not clean)


def _run_dask(specs: Sequence[RunSpec], address: str) -> Iterator[tuple[RunSpec, dict[str, Any]]]:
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

#: Writes a sweep's report: ``report(folder, sweep, rows, commits) -> files written``.
#: The reporting layer provides one (:func:`mpc_push.reporting.sweep.write_sweep_report`);
#: the experiments layer does not import it.
SweepReporter = Callable[[Path, "Sweep", Sequence["SweepRun"], Sequence[str]], list[Path]]
"""``progress(done, total)``: once at the start (``done`` = stored runs), then per run."""


def _check_folder(folder: Path, sweep: Sweep, force: bool) -> None:
    marker = folder / "sweep.json"
    if marker.is_file():
        try:
            stored = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            stored = {}
        if stored.get("fingerprint") == sweep.fingerprint() or force:
            return
        if stored.get("sweep_file") == sweep.text and stored.get("base_scenario") == _base_text(sweep.base):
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
        From :func:`load_sweep`.
    out_root : Path
        Results root; the sweep's folder is ``out_root / sweep.name``.
    workers : int, optional
        Local worker processes (default :func:`default_workers`).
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
            stream, where = _run_executor(todo, executor), type(executor).__name__
        elif scheduler is not None:
            stream, where = _run_dask(todo, scheduler), f"dask {scheduler}"
        else:
            n_workers = workers or default_workers()
            stream, where = _run_local(todo, n_workers), f"local x{n_workers}"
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
