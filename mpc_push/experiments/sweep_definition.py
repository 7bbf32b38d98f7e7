"""A sweep file -> every run it asks for, each a validated single-controller scenario.

:func:`load_sweep` reads the sweep file (its schema is
:class:`mpc_push.config.sweep.SweepFile`), then checks it against its base
scenario and expands it: the axes' values (``linspace`` points, seeded
``random`` draws), then every grid point x controller x seed.  Each run's
scenario is built by the scenario layer itself, base file + ``overrides`` +
the point's axis values + ``seed``, as ``--set`` items
(:func:`mpc_push.config.scenario.parse_scenario`), so an axis value is read
and validated exactly like the same value in a scenario file.  Every problem
names the sweep file, the line and the key, like the schema's own errors::

    configs/sweeps/x.yaml:8 axes[0].values[1]: plant.params.mo: Input should be greater than 0, got -2.0

A run is identified by :func:`run_hash`: the SHA-256 of its resolved scenario
(reduced to its one controller) and the controller's name.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mpc_push.config.diagnostics import closest, error_at
from mpc_push.config.safe_yaml import Document, read_yaml_file
from mpc_push.config.scenario import Scenario, apply_overrides, parse_scenario
from mpc_push.config.sweep import AxisSpec, load_sweep_file, show
from mpc_push.core.validated import KeyPath
from mpc_push.errors import ConfigError

__all__ = ["MAX_RUNS", "Axis", "RunSpec", "Sweep", "axis_values", "load_sweep", "run_hash"]

MAX_RUNS = 100_000
"""Most runs one sweep may expand to (points x controllers x seeds)."""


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

    def base_text(self) -> str:
        """The base scenario file's text, as it is now."""
        return read_text(self.base)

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
            "base_scenario": self.base_text(),
        }


def run_hash(scenario_yaml: str, controller: str) -> str:
    """SHA-256 (hex) of a resolved scenario's YAML and the controller's name."""
    return hashlib.sha256(f"{scenario_yaml}\ncontroller: {controller}\n".encode()).hexdigest()


def read_text(path: Path) -> str:
    """A file's text as the YAML reader sees it (UTF-8, a BOM dropped)."""
    return path.read_bytes().decode("utf-8-sig")


def _override(key: str, value: Any) -> str:
    """``key=value`` for the scenario layer's ``--set`` reader; JSON text is valid flow YAML."""
    return f"{key}={show(value)}"


def _clean_float(x: float) -> float:
    """``0.30000000000000004`` -> ``0.3``: linspace points rounded to 12 significant digits."""
    return float(f"{x:.12g}")


def axis_values(axis: AxisSpec, sweep_seed: int, index: int) -> tuple[Any, ...]:
    """The values of a validated axis, in order: listed, evenly spaced, or drawn and sorted.

    A random axis draws from ``numpy.random.default_rng([sweep_seed, index])``:
    one generator per axis, so adding or reordering *another* axis after it
    never changes its draws.
    """
    if axis.values is not None:
        return axis.values
    if axis.linspace is not None:
        a, b, n = axis.linspace
        if isinstance(a, int) and isinstance(b, int) and (b - a) % (n - 1) == 0:
            step = (b - a) // (n - 1)  # integer end points on an integer step stay integers (a horizon)
            return tuple(a + i * step for i in range(n))
        return tuple(_clean_float(x) for x in np.linspace(a, b, n))
    if axis.random is None or axis.count is None:  # pragma: no cover - excluded by the schema
        raise ValueError(f"axis {axis.key!r} has no values")
    rng = np.random.default_rng([sweep_seed, index])
    if axis.random.uniform is not None:
        draws = rng.uniform(*axis.random.uniform, axis.count)
    elif axis.random.normal is not None:
        draws = rng.normal(*axis.random.normal, axis.count)
    else:  # pragma: no cover - excluded by the schema
        raise ValueError(f"axis {axis.key!r} has no distribution")
    return tuple(sorted(float(x) for x in draws))  # sorted: tables and plots read in order


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file and every scenario it expands to.

    Raises
    ------
    ConfigError
        Naming the sweep file, the line and the key (``axes[1].key`` ...);
        a problem inside the base scenario names the base file too.
    """
    source = Path(path)
    spec, doc = load_sweep_file(source)
    base = Path(os.path.normpath(source.parent / spec.base))  # absolute stays absolute
    seeds = spec.seed_list

    # The base and the overrides, each override checked on its own line.
    try:
        base_doc = read_yaml_file(base)
    except ConfigError as exc:
        raise error_at(doc, ("base",), f"cannot read the base scenario: {exc}") from None
    tree: dict[str, Any] = dict(base_doc.value) if isinstance(base_doc.value, dict) else {}
    for i, item in enumerate(spec.overrides):
        try:
            tree = apply_overrides(tree, [item])
        except ConfigError as exc:
            raise error_at(doc, ("overrides", i), _inner(exc)) from None
    base_yaml = read_text(base)
    try:
        resolved = parse_scenario(base_yaml, str(base), spec.overrides)
    except ConfigError as exc:
        raise _blame(doc, exc, spec.overrides) from None

    # Axes: key path first (on the key's line), then each value (on its line).
    axes: list[Axis] = []
    for i, axis in enumerate(spec.axes):
        apath: KeyPath = ("axes", i)
        try:
            apply_overrides(tree, [f"{axis.key}=null"])  # the key path alone, no value validation
        except ConfigError as exc:
            raise error_at(doc, apath + ("key",), _inner(exc)) from None
        kind = axis.kind
        values = axis_values(axis, spec.seed, i)
        for j, value in enumerate(values):
            vpath = apath + ((kind, j) if kind == "values" else (kind,))
            try:
                parse_scenario(base_yaml, str(base), (*spec.overrides, _override(axis.key, value)))
            except ConfigError as exc:
                message = _inner(exc) if kind == "values" else f"value {show(value)}: {_inner(exc)}"
                raise error_at(doc, vpath, message) from None
        axes.append(Axis(axis.key, values, kind))

    # Controllers.
    if spec.controllers is not None:
        for i, name in enumerate(spec.controllers):
            if name not in resolved.controllers:
                close = closest(name, list(resolved.controllers))
                raise error_at(
                    doc,
                    ("controllers", i),
                    f"no controller named {name!r} in the base"
                    + (f", did you mean {close!r}?" if close else "")
                    + f" (it has: {', '.join(resolved.controllers)})",
                )
        controllers = spec.controllers
    else:
        controllers = tuple(resolved.controllers)

    n_points = math.prod(len(a.values) for a in axes)
    n_runs = n_points * len(controllers) * (len(seeds) if seeds is not None else 1)
    if n_runs > MAX_RUNS:
        raise error_at(doc, ("axes",), f"expands to {n_runs} runs, more than {MAX_RUNS}: split the sweep")

    # Every run, validated as a whole (values valid alone may clash together).
    runs: list[RunSpec] = []
    seed_list: list[int | None] = list(seeds) if seeds is not None else [None]
    for point in itertools.product(*(a.values for a in axes)):
        point_sets = [_override(a.key, v) for a, v in zip(axes, point, strict=True)]
        scenarios = []
        for s in seed_list:
            items = (*spec.overrides, *point_sets, *(() if s is None else (f"seed={s}",)))
            try:
                scenarios.append(parse_scenario(base_yaml, str(base), items))
            except ConfigError as exc:
                where = ", ".join(f"{a.key}={show(v)}" for a, v in zip(axes, point, strict=True))
                raise error_at(
                    doc,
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
        name=spec.name,
        description=spec.description,
        source=source,
        text=read_text(source),
        base=base,
        controllers=controllers,
        seeds=used_seeds,
        overrides=spec.overrides,
        axes=tuple(axes),
        seed=spec.seed,
        metrics=spec.metrics,
        runs=tuple(runs),
    )


def _single_controller(scenario: Scenario, name: str) -> Scenario:
    """The scenario with only controller ``name``: a run of it is the same run
    (one controller at a time, same seed), and its hash ignores the others."""
    return scenario.model_copy(update={"controllers": {name: scenario.controllers[name]}})


def _inner(exc: ConfigError) -> str:
    """A scenario-layer error without its ``--set`` prefix: ``key: message``."""
    if exc.source == "--set":
        return f"{exc.key}: {exc.detail}" if exc.key else exc.detail
    return str(exc)


def _blame(doc: Document, exc: ConfigError, overrides: Sequence[str]) -> ConfigError:
    """Point a scenario error at the override that caused it, or at ``base``."""
    if exc.source == "--set":
        key = exc.key or ""
        for i in range(len(overrides) - 1, -1, -1):
            k = overrides[i].partition("=")[0].strip()
            if key == k or key.startswith(k + ".") or key.startswith(k + "["):
                return error_at(doc, ("overrides", i), _inner(exc))
        return error_at(doc, ("overrides",), _inner(exc), key_line=True)
    return error_at(doc, ("base",), f"the base scenario is invalid: {exc}")
