"""Sweep files: the schema of a sweep definition (``docs/sweeps.md``).

A sweep file names a base scenario, ``overrides`` applied to it, ``axes``
whose values are combined as a grid, the controllers and the seeds::

    spec, doc = load_sweep_file("configs/sweeps/mass_mismatch.yaml")

It is read by the same strict YAML reader and validated by the same
machinery as a scenario (:mod:`mpc_push.config.diagnostics`): every problem is
one ``file:line key.path: message`` line, unknown keys get a "did you mean".
This module checks the file on its own; what needs the base scenario (does
an axis's key path exist, is each value valid there, is every point a valid
scenario) is checked where the sweep is expanded,
:func:`mpc_push.experiments.sweep_definition.load_sweep`, reporting on the
same document with :func:`~mpc_push.config.diagnostics.error_at`.
"""

from __future__ import annotations

import json
import math
import operator
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PlainValidator,
    WithJsonSchema,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticKnownError

from mpc_push.config.diagnostics import KeyProblem, closest, validate_document
from mpc_push.config.kinds import wrong_kind
from mpc_push.config.limits import SEED_MAX
from mpc_push.config.names import Name
from mpc_push.config.safe_yaml import Document, read_yaml_file
from mpc_push.core.validated import LocatedError

__all__ = [
    "AXIS_KINDS",
    "MAX_RUNS",
    "AxisSpec",
    "RandomDraws",
    "RatioSpec",
    "ReportSpec",
    "SuccessCriterion",
    "SweepFile",
    "load_sweep_file",
    "parse_criterion",
    "show",
]

MAX_RUNS = 100_000
"""Most runs one sweep may expand to (points x controllers x seeds).

Checked on the counts the file states (a ``linspace`` or ``random`` count, the
length of ``values``, ``repetitions``), before any value is made:
:meth:`SweepFile.run_count`."""

AxisKind = Literal["values", "linspace", "random"]
AXIS_KINDS: tuple[AxisKind, ...] = ("values", "linspace", "random")

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]


def _number(value: Any) -> int | float:
    """An int stays an int (integer end points give integer steps), a float a float; nothing else."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PydanticKnownError("float_type")
    if not math.isfinite(value):
        raise PydanticKnownError("finite_number")
    return value


Number = Annotated[int | float, PlainValidator(_number), WithJsonSchema({"type": "number"})]
"""A finite number that keeps its type (int or float)."""


class _Config(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


def show(value: Any) -> str:
    """A value as the sweep file would spell it (JSON is a subset of our YAML)."""
    return json.dumps(value)


def _duplicates(values: Sequence[Any]) -> Iterator[tuple[int, int]]:
    """``(i, j)`` for each item ``i`` equal to an earlier item ``j``."""
    seen: dict[str, int] = {}
    for i, v in enumerate(values):
        token = json.dumps(v, sort_keys=True)
        if token in seen:
            yield i, seen[token]
        else:
            seen[token] = i


def _unique(values: Sequence[Any], key: str) -> None:
    """Raise at ``key[i]`` for the first item equal to an earlier one."""
    first = next(_duplicates(values), None)
    if first is not None:
        i, j = first
        raise LocatedError((key, i), f"duplicate of item {j} ({show(values[i])})")


_COMPARE: dict[str, Callable[[float, float], bool]] = {
    "<=": operator.le,
    "<": operator.lt,
    ">=": operator.ge,
    ">": operator.gt,
    "==": operator.eq,
}
_CRITERION = re.compile(r"\s*([A-Za-z_][A-Za-z0-9_.]*)\s*(<=|>=|==|<|>)\s*(\S+)\s*")


@dataclass(frozen=True)
class SuccessCriterion:
    """One bound of a sweep's ``success`` rule: ``metric op bound`` (``max_pull_demand <= 0.05``)."""

    metric: str  # a registered metric (mpc_push/metrics/registry.py)
    op: str  # one of <=, <, >=, >, ==
    bound: float

    def holds(self, value: float | None) -> bool:
        """Whether ``value`` meets the bound; a missing or non-finite value never does."""
        return value is not None and math.isfinite(value) and _COMPARE[self.op](value, self.bound)

    @property
    def text(self) -> str:
        return f"{self.metric} {self.op} {self.bound:g}"


def parse_criterion(text: str) -> SuccessCriterion:
    """``"separation_time <= 0"`` -> :class:`SuccessCriterion`; ValueError naming what is wrong."""
    from mpc_push.metrics.registry import METRICS, is_registered

    found = _CRITERION.fullmatch(text)
    if found is None:
        raise ValueError(
            f"expected 'metric op number' with op one of {', '.join(_COMPARE)} "
            f"(e.g. 'max_pull_demand <= 0.05'), got {text!r}"
        )
    metric, op, bound_text = found.groups()
    if not is_registered(metric):
        close = closest(metric, list(METRICS))
        hint = f", did you mean {close!r}?" if close else "; see mpc_push/metrics/registry.py"
        raise ValueError(f"unknown metric {metric!r}{hint}")
    try:
        bound = float(bound_text)
    except ValueError:
        raise ValueError(f"the bound of {metric} is not a number: {bound_text!r}") from None
    if not math.isfinite(bound):
        raise ValueError(f"the bound of {metric} must be finite, got {bound_text!r}")
    return SuccessCriterion(metric, op, bound)


class RandomDraws(_Config):
    """The distribution of a random axis: exactly one of ``uniform`` and ``normal``."""

    uniform: tuple[FiniteFloat, FiniteFloat] | None = Field(
        None, description="[low, high]: uniform on [low, high), low < high"
    )
    normal: tuple[FiniteFloat, FiniteFloat] | None = Field(None, description="[mean, std]: Gaussian, std > 0")

    @model_validator(mode="after")
    def _one(self) -> RandomDraws:
        given = [k for k in ("uniform", "normal") if getattr(self, k) is not None]
        if len(given) != 1:
            raise LocatedError(
                (), "give exactly one distribution: uniform: [low, high] or normal: [mean, std]"
            )
        if self.uniform is not None and not self.uniform[1] > self.uniform[0]:
            low, high = self.uniform
            raise LocatedError(("uniform",), f"expected low < high, got [{low!r}, {high!r}]")
        if self.normal is not None and not self.normal[1] > 0:
            raise LocatedError(("normal", 1), f"the standard deviation must be > 0, got {self.normal[1]!r}")
        return self


class AxisSpec(_Config):
    """One swept key path: ``key`` and exactly one of ``values``, ``linspace``, ``random`` (+ ``count``)."""

    key: str = Field(description="a scenario key path, e.g. plant.params.mo")
    values: tuple[Any, ...] | None = Field(
        None, min_length=1, description="listed values, distinct (any YAML value: numbers, lists, ...)"
    )
    linspace: tuple[Number, Number, Annotated[int, Field(ge=2)]] | None = Field(
        None,
        description="[start, stop, count]: evenly spaced, both ends included, count >= 2; "
        "integer end points on an integer step stay integers",
    )
    random: RandomDraws | None = Field(None, description="{uniform: [low, high]} or {normal: [mean, std]}")
    count: int | None = Field(None, ge=1, description="random only: how many values to draw, >= 1")

    @field_validator("linspace", mode="before")
    @classmethod
    def _three(cls, spec: Any) -> Any:
        if isinstance(spec, (tuple, list)) and len(spec) != 3:
            raise LocatedError((), f"expected [start, stop, count], got a list of {len(spec)} items")
        return spec

    @model_validator(mode="after")
    def _one_kind(self) -> AxisSpec:
        given = [k for k in AXIS_KINDS if k in self.model_fields_set]
        if len(given) != 1:
            got = f", got {' and '.join(given)}" if given else ""
            raise KeyProblem((), f"give exactly one of values, linspace, random{got}")
        kind = given[0]
        if "count" in self.model_fields_set and kind != "random":
            raise KeyProblem(("count",), "count belongs to random draws only")
        if getattr(self, kind) is None:
            expected = "a mapping like {uniform: [low, high]}" if kind == "random" else "a list"
            raise LocatedError((kind,), f"expected {expected}, got null")
        if kind == "random" and self.count is None:
            raise KeyProblem((), "random draws need count: the number of values to draw")
        if self.values is not None:
            _unique(self.values, "values")
        if self.linspace is not None and self.linspace[0] == self.linspace[1]:
            a = self.linspace[0]
            raise LocatedError(("linspace",), f"start and stop are equal ({a!r}): use values: [{a!r}]")
        return self

    @property
    def kind(self) -> AxisKind:
        """Which of ``values``, ``linspace``, ``random`` gives the values."""
        return next(k for k in AXIS_KINDS if getattr(self, k) is not None)

    @property
    def size(self) -> int:
        """How many values the axis has, from its spec alone (none is made)."""
        if self.values is not None:
            return len(self.values)
        if self.linspace is not None:
            return self.linspace[2]
        return self.count or 0

    @property
    def size_key(self) -> tuple[str | int, ...]:
        """The key that states :attr:`size` (``linspace``, ``count`` or ``values``)."""
        return {"values": ("values",), "linspace": ("linspace", 2), "random": ("count",)}[self.kind]


class RatioSpec(_Config):
    """``report.ratio``: ``metric(controller) / metric(baseline)`` per value of the axis ``by``.

    Paired by run (grid point and seed); pairs where either run lost contact
    are shown apart (:mod:`mpc_push.experiments.sweep_ratio`).
    """

    metric: str = Field(description="a registered metric (mpc_push/metrics/registry.py), e.g. peak_squeeze")
    baseline: str = Field(description="the controller each controller's runs are divided by")
    by: str = Field(description="the swept key whose values are the bins, e.g. plant.params.mo")

    @field_validator("metric")
    @classmethod
    def _registered(cls, metric: str) -> str:
        from mpc_push.metrics.registry import METRICS, is_registered

        if not is_registered(metric):
            close = closest(metric, list(METRICS))
            hint = f", did you mean {close!r}?" if close else "; see mpc_push/metrics/registry.py"
            raise LocatedError((), f"unknown metric {metric!r}{hint}")
        return metric


class ReportSpec(_Config):
    """``report``: what the sweep's report adds to its standard tables and figures."""

    ratio: RatioSpec | None = Field(
        None,
        description="{metric, baseline, by}: the per-bin median of per-run ratios to a baseline "
        "controller (table, figure, ratio.csv, sweep.json)",
    )


class SweepFile(_Config):
    """A sweep definition as written: what to run, before it is expanded into runs."""

    name: Name = Field(description="sweep name, [A-Za-z0-9_-]+: the output folder OUT/<name>/")
    description: str = Field("", description="free text")
    base: str = Field(description="the base scenario file, relative to the sweep file (or absolute)")
    controllers: tuple[str, ...] | None = Field(
        None,
        min_length=1,
        description="names of the base's controllers to run (after overrides), distinct; omitted = all",
    )
    seeds: tuple[Annotated[int, Field(ge=0, le=SEED_MAX)], ...] | None = Field(
        None,
        min_length=1,
        description="seeds, 0 .. 2**63 - 1 (a signed 64-bit integer, as the run table holds it), "
        "distinct, each applied as the scenario's seed",
    )
    repetitions: int | None = Field(None, ge=1, description="n: seeds 0 .. n-1 (instead of seeds)")
    seed: int = Field(0, ge=0, le=SEED_MAX, description="seeds the random axes, 0 .. 2**63 - 1")
    overrides: tuple[str, ...] = Field((), description="key.path=value items applied to the base, as --set")
    axes: tuple[AxisSpec, ...] = Field((), description="swept key paths, combined as a grid")
    metrics: tuple[str, ...] = Field((), description="metric names the report plots; empty = a standard set")
    success: tuple[str, ...] | None = Field(
        None,
        min_length=1,
        description="when a completed run succeeds: every 'metric op number' holds "
        "(e.g. 'max_pull_demand <= 0.05'); omitted = no separation, slip or drop",
    )

    report: ReportSpec | None = Field(None, description="{ratio: {metric, baseline, by}}; omitted = none")

    @field_validator("success")
    @classmethod
    def _criteria(cls, success: tuple[str, ...] | None) -> tuple[str, ...] | None:
        seen: dict[SuccessCriterion, int] = {}
        texts = success or ()
        for i, text in enumerate(texts):
            try:
                criterion = parse_criterion(text)
            except ValueError as exc:
                raise LocatedError((i,), str(exc)) from None
            if criterion in seen:
                j = seen[criterion]
                raise LocatedError((i,), f"duplicate of item {j} ({show(text)} is {show(texts[j])})")
            seen[criterion] = i
        return success

    @property
    def success_criteria(self) -> tuple[SuccessCriterion, ...] | None:
        """The ``success`` rule parsed; None = the default rule."""
        return None if self.success is None else tuple(parse_criterion(t) for t in self.success)

    @field_validator("metrics")
    @classmethod
    def _registered(cls, metrics: tuple[str, ...]) -> tuple[str, ...]:
        from mpc_push.metrics.registry import METRICS, is_registered

        for i, name in enumerate(metrics):
            if not is_registered(name):
                close = closest(name, list(METRICS))
                hint = f", did you mean {close!r}?" if close else "; see mpc_push/metrics/registry.py"
                raise LocatedError((i,), f"unknown metric {name!r}{hint}")
        return metrics

    @model_validator(mode="after")
    def _consistent(self) -> SweepFile:
        if self.seeds is not None and self.repetitions is not None:
            raise KeyProblem(("repetitions",), "give seeds or repetitions, not both")
        self.check_size(len(self.controllers) if self.controllers is not None else 1)
        if self.seeds is not None:
            _unique(self.seeds, "seeds")
        if self.controllers is not None:
            _unique(self.controllers, "controllers")
        keys: list[str] = []
        for i, axis in enumerate(self.axes):
            if axis.key in keys:
                raise LocatedError(("axes", i, "key"), f"{axis.key!r} is already swept by an earlier axis")
            if axis.key == "controllers":
                raise LocatedError(
                    ("axes", i, "key"),
                    "the controllers a sweep runs are its controllers list: sweep a key of one "
                    "(e.g. controllers.mpc.horizon)",
                )
            if axis.key == "seed" and self.seed_list is not None:
                raise LocatedError(
                    ("axes", i, "key"), "the seed is swept by seeds/repetitions already: drop one"
                )
            keys.append(axis.key)
        ratio = self.report.ratio if self.report is not None else None
        if ratio is not None:
            if ratio.by not in keys:
                swept = ", ".join(keys) if keys else "none"
                close = closest(ratio.by, keys)
                hint = f", did you mean {close!r}?" if close else ""
                raise LocatedError(
                    ("report", "ratio", "by"), f"{ratio.by!r} is not a swept key{hint} (the axes: {swept})"
                )
            if self.controllers is not None and ratio.baseline not in self.controllers:
                close = closest(ratio.baseline, list(self.controllers))
                hint = f", did you mean {close!r}?" if close else ""
                raise LocatedError(
                    ("report", "ratio", "baseline"),
                    f"{ratio.baseline!r} is not one of the sweep's controllers{hint} "
                    f"({', '.join(self.controllers)})",
                )
        return self

    @property
    def seed_count(self) -> int:
        """Seeds each point runs with: ``len(seeds)``, ``repetitions`` or 1 (the base's)."""
        if self.seeds is not None:
            return len(self.seeds)
        return self.repetitions if self.repetitions is not None else 1

    def run_count(self, controllers: int) -> int:
        """Runs the sweep expands to with ``controllers`` controllers: arithmetic on the counts."""
        return math.prod(a.size for a in self.axes) * controllers * self.seed_count

    def check_size(self, controllers: int) -> None:
        """Refuse a sweep of more than :data:`MAX_RUNS` runs before any value is made.

        The key named is the one count that alone exceeds the limit (an axis's
        ``linspace`` count or ``count``, ``repetitions``), else ``axes``.
        """
        runs = self.run_count(controllers)
        if runs <= MAX_RUNS:
            return
        parts = [f"{a.size} values of {a.key}" for a in self.axes]
        if self.seed_count > 1:
            parts.append(f"{self.seed_count} seeds")
        if controllers > 1:
            parts.append(f"{controllers} controllers")
        message = f"the sweep expands to {runs} runs ({' x '.join(parts)}), more than {MAX_RUNS}: split it"
        for i, axis in enumerate(self.axes):
            if axis.size > MAX_RUNS:
                raise LocatedError(("axes", i, *axis.size_key), message)
        if self.repetitions is not None and self.repetitions > MAX_RUNS:
            raise LocatedError(("repetitions",), message)
        raise LocatedError(("axes",) if self.axes else ("controllers",), message)

    @property
    def seed_list(self) -> tuple[int, ...] | None:
        """The seeds each point runs with (``seeds`` or ``0 .. repetitions-1``); None = the base's."""
        if self.seeds is not None:
            return self.seeds
        if self.repetitions is not None:
            return tuple(range(self.repetitions))
        return None


def load_sweep_file(path: str | Path, doc: Document | None = None) -> tuple[SweepFile, Document]:
    """Read and validate a sweep file on its own; also return the document (for its lines).

    ``doc``: the file already read (:func:`~mpc_push.config.safe_yaml.read_yaml_file`),
    so that it is read once.

    Raises
    ------
    ConfigError
        Naming the file, the line and the key (``axes[1].linspace``), every problem in line order.
    """
    if doc is None:
        doc = read_yaml_file(path)
    wrong = wrong_kind(doc, "sweep")  # a scenario: one line saying so, not one per key
    if wrong is not None:
        raise wrong
    return validate_document(SweepFile, doc), doc
