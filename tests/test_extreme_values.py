"""Every number the schema accepts either runs or is refused in one located line.

A table test over the schema itself: every numeric field of a scenario
(:class:`mpc_push.config.scenario.Scenario`) is set, one at a time, to each
value of a table of extremes (zero, negative zero, the smallest subnormal,
1e-300, 1e300, the largest floats, 2**31, 2**63, 2**64, a 299-digit
integer), to the ends of the range its declaration accepts (read from the
field's own ``ge``/``le``/``gt``/``lt``: the accepted values nearest the
table's), and to a long list where a list of any length is accepted.  For
each case the scenario text is read, the plant and the controllers are built
and a few control steps are simulated (metrics included), with every warning
an error, stdout and stderr captured at the file descriptors and the working
directory an empty folder.  The case passes when

* all of that finishes (a run that ends early on a non-finite value is a
  run: its log names the step), or
* it raises one :class:`~mpc_push.errors.MpcPushError` whose text is one line
  ``extreme.yaml:LINE KEY: message`` naming the file, the line and a key
  (a list set whole may have one such line per bad item),

and nothing (no numpy ``RuntimeWarning``, no solver or MuJoCo message)
reaches either stream or the folder.  Sweep files
(:class:`mpc_push.config.sweep.SweepFile`) are walked the same way, through
:func:`~mpc_push.experiments.sweep_definition.load_sweep` and their first run;
the command line (a fresh interpreter) is checked on hand-picked hostile values
too: one line on stderr, exit 2, nothing written.

The fields are found by walking the pydantic models (a new numeric field is
walked without a change here; :func:`test_every_numeric_field_is_walked`
fails if one is reachable in the schema but in no context).  A field under an
optional block (an estimator, ``grip``, a disturbance of each type) is walked
in a context that has the block (:data:`CONTEXTS`).  The full table is the
slow tier; the fast tier takes, per field, one end of its range and one value
of the table, in turn (field ``n`` gets the ``n``-th of each), and a few
command-line cases.
"""

from __future__ import annotations

import copy
import math
import re
import subprocess
import sys
import types
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Union, get_args, get_origin

import pytest
from pydantic import BaseModel

from mpc_push.config.safe_yaml import dump_yaml
from mpc_push.config.scenario import Scenario, parse_scenario
from mpc_push.config.sweep import SweepFile
from mpc_push.config.walk import fields_by_key, is_model, unwrap, variants
from mpc_push.errors import MpcPushError, missing_extra

SOURCE = "extreme.yaml"

#: The table of extremes, for every numeric field (an int field is tried with the floats too,
#: a float field with the ints).
FLOATS: tuple[float, ...] = (
    0.0,
    -0.0,
    5e-324,
    -5e-324,
    1e-300,
    -1e-300,
    1e300,
    -1e300,
    1e308,
    -1e308,
    1.7976931348623157e308,
)
INTS: tuple[int, ...] = (0, -1, 2**31 - 1, 2**31, 2**63, 2**64, -(2**63), 10**299)
EXTREMES: tuple[Any, ...] = FLOATS + INTS
#: The sweep's fast tier tries each of its fields with these.
FAST_EXTREMES: tuple[Any, ...] = (5e-324, 1e308, -1e308, 2**64)
#: Items of a "long list" (a list of any length).
LONG = 20_000


def _nominal() -> dict[str, Any]:
    return {
        "name": "extreme",
        "duration": 0.003,  # three control steps
        "plant": {"type": "rigid", "timestep": 1e-4, "actuator_limit": 100.0},
        "task": {
            "trajectory": {"type": "sine", "amplitude": 0.1, "frequency": 0.5},
            "interaction_force": 5.0,
            "schedule": [[0.0, 5.0], [1.0, 6.0]],
        },
        "initial": {"position_error": 0.001, "velocity_error": 0.0},
        "control": {"timestep": 1e-3},
        "sensors": {"position_noise": 1e-5, "velocity_noise": 1e-4, "force_noise": 0.01, "delay_steps": 1},
        "grip": {"mu": 0.5, "gravity": 9.81},
        "metrics": {"transient": 0.001},
        "disturbances": [
            {"type": "impulse", "time": 0.001, "impulse": 0.001},
            {"type": "step", "time": 0.001, "force": 0.5},
            {"type": "sine", "amplitude": 0.5, "frequency": 5.0, "phase": 0.1},
        ],
        "controllers": {
            "paper": {
                "type": "paper",
                "planner": "actual",
                "acceleration": "measured",
                "acceleration_filter": 0.005,
                "delay_compensation": 1,
                "force_feedback": "measured",
            },
            "mpc": {
                "type": "mpc",
                "horizon": 5,
                "delay_compensation": 1,
                "constraints": {"tau_max": 50.0, "rate_max": 2000.0, "mass_uncertainty": 0.1},
                "solver": {"rho": 0.1},
            },
        },
    }


def _with(base: dict[str, Any], **changes: Any) -> dict[str, Any]:
    out = copy.deepcopy(base)
    out.update(copy.deepcopy(changes))
    return out


def _estimator(gain: str) -> dict[str, Any]:
    return {"noise": {"position": 1e-5, "velocity": 1e-4, "force": 0.01}, "delay": 1, "gain": gain}


@dataclass(frozen=True)
class Context:
    """A base scenario and the key paths (prefixes) whose numeric fields are walked in it."""

    tree: dict[str, Any]
    prefixes: tuple[tuple[Any, ...], ...] = ((),)
    needs: str | None = None  # an extra the context needs
    slow_only: bool = False


CONTEXTS: dict[str, Context] = {
    # every block with numbers, rigid plant, the paper law and the OSQP MPC
    "rigid": Context(_nominal()),
    "min_jerk": Context(
        _with(
            _nominal(),
            task={"trajectory": {"type": "min_jerk", "start": 0.0, "goal": 0.1, "duration": 1.0}},
        ),
        prefixes=(("task", "trajectory"),),
    ),
    # the estimator, identification, monitor and the adaptive MPC
    "estimator": Context(
        _with(
            _nominal(),
            controllers={
                "paper": {"type": "paper", "planner": "actual", "estimator": _estimator("steady")},
                "mpc": {
                    "type": "mpc",
                    "horizon": 5,
                    "estimator": _estimator("covariance"),
                    "adaptive": {
                        "mass": True,
                        "robust": True,
                        "disturbance": "filter",
                        "force_objective": "least_squeeze",
                    },
                },
            },
        ),
        prefixes=(("controllers",),),
    ),
    "daqp": Context(
        _with(
            _nominal(),
            controllers={"mpc": {"type": "mpc", "horizon": 5, "solver": {"backend": "daqp"}}},
        ),
        prefixes=(("controllers",),),
    ),
    "mujoco": Context(
        _with(_nominal(), plant={"type": "mujoco", "variant": "slide", "timestep": 1e-4}),
        prefixes=(("plant",), ("initial",), ("disturbances",), ("grip",)),
        needs="mujoco",
    ),
    "mujoco_held": Context(
        _with(_nominal(), plant={"type": "mujoco", "variant": "held", "timestep": 1e-4}, disturbances=[]),
        prefixes=(("plant",), ("grip",)),
        needs="mujoco",
    ),
    "cvxpy": Context(
        _with(_nominal(), controllers={"cvx": {"type": "mpc-cvxpy", "horizon": 3}}),
        prefixes=(("controllers",),),
        slow_only=True,
    ),
}


# ---------------------------------------------------------------------------
# The walk: numeric leaves of a pydantic model alongside a raw tree
# ---------------------------------------------------------------------------

_UNIONS = (Union, types.UnionType)


def _numeric(tp: Any) -> bool:
    """A number: int, float, or a union of them (the sweep's ``Number``)."""
    if tp in (int, float):
        return True
    if get_origin(tp) in _UNIONS:
        return all(_numeric(unwrap(a)[0]) for a in get_args(tp) if a is not type(None))
    return False


@dataclass(frozen=True)
class Leaf:
    """A numeric field at ``path`` of a raw tree: a number, a fixed list of numbers, a list of any length."""

    path: tuple[Any, ...]
    owner: type[BaseModel]
    name: str
    kind: str  # "number" | "fixed" (a list of n numbers) | "list" (any length)
    size: int = 0  # items of a fixed list
    item: Any = None  # a list's item type (unwrapped)
    integer: bool = False


def _list_shape(tp: Any) -> tuple[str, int, Any] | None:
    """``("fixed", n, None)`` for ``tuple[num, ..., num]``; ``("list", 0, item)`` for ``tuple[item, ...]``."""
    if get_origin(tp) is not tuple:
        return None
    args = get_args(tp)
    if len(args) == 2 and args[1] is Ellipsis:
        item = unwrap(args[0])[0]
        if _numeric(item) or _list_shape(item) is not None:
            return "list", 0, item
        return None
    if args and all(_numeric(unwrap(a)[0]) for a in args):
        return "fixed", len(args), None
    return None


def leaves(model: type[BaseModel], tree: Any, path: tuple[Any, ...] = ()) -> Iterator[Leaf]:
    """The numeric leaves of ``model`` at ``path``, following ``tree`` into its optional blocks, variants."""
    node = tree if isinstance(tree, dict) else {}
    for key, field in fields_by_key(model).items():
        tp, discriminated = unwrap(field.annotation, field.discriminator is not None)
        value = node.get(key)
        here = (*path, key)
        found = variants(tp, discriminated)
        if found is not None:
            if isinstance(value, dict):
                chosen = found.get(value.get("type"))
            else:
                default = field.get_default(call_default_factory=True)
                chosen = type(default) if isinstance(default, BaseModel) else None
            if chosen is not None:
                yield from leaves(chosen, value, here)
            continue
        if is_model(tp):
            if value is None and field.get_default(call_default_factory=True) is None:
                continue  # an optional block this tree does not have
            yield from leaves(tp, value, here)
            continue
        if get_origin(tp) is dict:  # a mapping of names (controllers)
            inner, disc = unwrap(get_args(tp)[1])
            for name, item in (value or {}).items():
                kinds = variants(inner, disc)
                sub = kinds.get(item.get("type")) if kinds else inner
                if is_model(sub):
                    yield from leaves(sub, item, (*here, name))
            continue
        if get_origin(tp) is tuple:
            args = get_args(tp)
            if len(args) == 2 and args[1] is Ellipsis:
                inner, disc = unwrap(args[0])
                kinds = variants(inner, disc)
                if kinds is not None or is_model(inner):
                    for i, item in enumerate(value or ()):
                        sub = kinds.get(item.get("type")) if kinds else inner
                        if is_model(sub):
                            yield from leaves(sub, item, (*here, i))
                    continue
            shape = _list_shape(tp)
            if shape is not None:
                kind, size, item = shape
                yield Leaf(here, model, key, kind, size, item)
            continue
        if _numeric(tp):
            yield Leaf(here, model, key, "number", integer=tp is int)


def all_numeric_fields(model: type[BaseModel], seen: set[type] | None = None) -> set[tuple[str, str]]:
    """``(model, field)`` of every numeric field reachable from ``model`` (every variant, every block)."""
    seen = set() if seen is None else seen
    if model in seen:
        return set()
    seen.add(model)
    out: set[tuple[str, str]] = set()
    for key, field in fields_by_key(model).items():
        for tp in _types_in(field.annotation):
            if is_model(tp):
                out |= all_numeric_fields(tp, seen)
            elif _numeric(tp) or _list_shape(tp) is not None:
                out.add((model.__qualname__, key))
    return out


def _types_in(tp: Any) -> Iterator[Any]:
    tp = unwrap(tp)[0]
    origin = get_origin(tp)
    if origin in _UNIONS:
        for a in get_args(tp):
            if a is not type(None):
                yield from _types_in(a)
    elif origin is dict:
        yield from _types_in(get_args(tp)[1])
    elif origin is tuple and _list_shape(tp) is None:
        for a in get_args(tp):
            if a is not Ellipsis:
                yield from _types_in(a)
    else:
        yield tp


# ---------------------------------------------------------------------------
# Cases
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    id: str
    context: str
    path: tuple[Any, ...]  # where the value goes in the tree
    value: Any
    controllers: tuple[str, ...]  # the controllers built and run
    lines: int = 1  # lines a refusal may have: one per item of a list set whole


def _constraints(tp: Any) -> Iterator[Any]:
    """The ``annotated_types`` bounds (Ge, Gt, Le, Lt) declared on ``tp`` and inside it."""
    for meta in getattr(tp, "__metadata__", ()):
        yield from getattr(meta, "metadata", (meta,))
    for arg in get_args(tp):
        if arg is not Ellipsis and arg is not type(None):
            yield from _constraints(arg)


def edges(leaf: Leaf) -> tuple[Any, ...]:
    """The ends of the range the schema accepts for ``leaf`` (the accepted values nearest the table's)."""
    field = leaf.owner.model_fields[_field_name(leaf)]
    out: list[Any] = []
    for c in (*field.metadata, *_constraints(field.annotation)):
        for name, step in (("ge", 0), ("le", 0), ("gt", 1), ("lt", -1)):
            bound = getattr(c, name, None)
            if isinstance(bound, bool) or not isinstance(bound, (int, float)):
                continue
            if step == 0:
                out.append(bound)
            elif leaf.integer:
                out.append(int(bound) + step)
            else:
                out.append(math.nextafter(bound, step * math.inf))
    return _distinct(out)


def _distinct(values: Any) -> tuple[Any, ...]:
    """``values`` without repeats, by spelling: 0, 0.0 and -0.0 are three cases."""
    return tuple({repr(v): v for v in values}.values())


def _get(tree: dict[str, Any], path: tuple[Any, ...]) -> Any:
    node: Any = tree
    for part in path:
        if isinstance(node, dict):
            node = node.get(part)
        elif isinstance(node, list) and isinstance(part, int) and part < len(node):
            node = node[part]
        else:
            return None
    return node


def _put(tree: dict[str, Any], path: tuple[Any, ...], value: Any) -> None:
    node: Any = tree
    for part in path[:-1]:
        if isinstance(node, dict) and node.get(part) is None:
            node[part] = {}
        node = node[part]
    node[path[-1]] = value


def _current(leaf: Leaf, tree: dict[str, Any]) -> list[Any]:
    """A fixed list's items as the tree (or the field's default) has them."""
    value = _get(tree, leaf.path)
    if value is None:
        value = leaf.owner.model_fields[_field_name(leaf)].get_default(call_default_factory=True)
    return list(value)


def _field_name(leaf: Leaf) -> str:
    return next(n for n, f in leaf.owner.model_fields.items() if (f.alias or n) == leaf.name)


def _label(path: tuple[Any, ...]) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _long_list(leaf: Leaf) -> list[Any]:
    """A list of :data:`LONG` valid-looking items for a list of any length."""
    item = leaf.item
    if _list_shape(item) is not None:  # pairs: [t, F] with t increasing
        return [[float(i), 5.0] for i in range(LONG)]
    return [i for i in range(LONG)] if item is int else [float(i) + 1.0 for i in range(LONG)]


def leaf_cases(leaf: Leaf, name: str, tree: dict[str, Any], ctrls: tuple[str, ...]) -> dict[str, list[Case]]:
    """Every case of one leaf, by group: ``edges`` (the ends of its range), ``table`` (the
    extremes), ``long`` (a long list)."""
    label = _label(leaf.path)
    out: dict[str, list[Case]] = {"edges": [], "table": [], "long": []}
    ends = edges(leaf)
    for group, values in (("table", EXTREMES), ("edges", ends)):
        if group == "table":
            values = tuple(v for v in values if repr(v) not in {repr(e) for e in ends})
        for v in values:
            for tag, value, lines in _settings(leaf, tree, v):
                out[group].append(Case(f"{name}:{label}={tag}", name, leaf.path, value, ctrls, lines))
    if leaf.kind == "list":
        out["long"].append(Case(f"{name}:{label}=long:{LONG}", name, leaf.path, _long_list(leaf), ctrls))
    return out


def _settings(leaf: Leaf, tree: dict[str, Any], v: Any) -> Iterator[tuple[str, Any, int]]:
    """``(tag, value for the leaf, lines a refusal may have)`` that put ``v`` into the leaf."""
    if leaf.kind == "number":
        yield repr(v), v, 1
    elif leaf.kind == "fixed":
        items = _current(leaf, tree)
        for i in range(leaf.size):
            changed = list(items)
            changed[i] = v
            yield f"[{i}]:{v!r}", changed, 1
        yield f"all:{v!r}", [v] * leaf.size, leaf.size
    else:  # a list of any length: its first item's numbers
        first = _get(tree, leaf.path) or []
        sample = list(first[0]) if first and isinstance(first[0], list) else None
        if sample is None:
            yield f"[0]:{v!r}", [v], 1
            return
        for i in range(len(sample)):
            item = list(sample)
            item[i] = v
            yield f"[0][{i}]:{v!r}", [item], 1


def all_cases(fast: bool = False) -> list[Case]:
    """The table; ``fast``: per leaf one case of its edges and one of the extremes, taken in
    turn (leaf ``n`` gets the ``n``-th of each, cyclically), so the sample covers every field
    and, over the fields, every value of the table."""
    out: list[Case] = []
    n = 0
    for name, ctx in CONTEXTS.items():
        if fast and ctx.slow_only:
            continue
        tree = ctx.tree
        for leaf in leaves(Scenario, tree):
            if not any(leaf.path[: len(p)] == p for p in ctx.prefixes):
                continue
            ctrls = (leaf.path[1],) if leaf.path[0] == "controllers" else tuple(tree["controllers"])
            groups = leaf_cases(leaf, name, tree, ctrls)
            if not fast:
                out += groups["edges"] + groups["table"] + groups["long"]
                continue
            for group in ("edges", "table"):
                if groups[group]:
                    out.append(groups[group][n % len(groups[group])])
            n += 1
    return out


# ---------------------------------------------------------------------------
# The check
# ---------------------------------------------------------------------------

#: The messages of the cases refused (for a reader of the table: ``python -c``).
REFUSALS: list[str] = []
_LOCATED = re.compile(rf"{re.escape(SOURCE)}:(\d+) (\S+): (.+)")


def scenario_text(case: Case) -> str:
    tree = copy.deepcopy(CONTEXTS[case.context].tree)
    _put(tree, case.path, case.value)
    return dump_yaml(tree)


def outcome(case: Case) -> str | None:
    """What went wrong with ``case`` (None: it ran, or was refused in one located line)."""
    from mpc_push.experiments.runner import check_buildable, run_controller

    text = scenario_text(case)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            sc = parse_scenario(text, source=SOURCE)
            built = check_buildable(sc, list(case.controllers))
            for name in case.controllers:
                run_controller(sc, name, built.pop(name))
        except MpcPushError as exc:
            message = str(exc)
            REFUSALS.append(message)
            lines = message.splitlines()
            if len(lines) > case.lines:
                return f"{len(lines)} lines: {message[:300]!r}"
            unlocated = [line for line in lines if _LOCATED.fullmatch(line) is None]
            if unlocated:
                return f"not located: {unlocated[0][:300]!r}"
        except Exception as exc:  # a warning turned error, or a crash
            return f"{type(exc).__name__}: {str(exc)[:300]!r} at {_where(exc)}"
    return None


def _where(exc: BaseException) -> str:
    tb = exc.__traceback__
    last = None
    while tb is not None:
        last = tb
        tb = tb.tb_next
    if last is None:
        return "?"
    return f"{Path(last.tb_frame.f_code.co_filename).name}:{last.tb_lineno}"


def _check(
    case: Case, capfd: pytest.CaptureFixture[str], where: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    need = CONTEXTS[case.context].needs
    if need is not None and missing_extra(need) is not None:
        pytest.skip(f"needs the {need} extra")
    monkeypatch.chdir(where)  # nothing may be written: MuJoCo's own handler writes MUJOCO_LOG.TXT here
    problem = outcome(case)
    out, err = capfd.readouterr()
    assert problem is None, f"{case.id}: {problem}"
    assert (out, err) == ("", ""), f"{case.id}: printed {out[:200]!r} {err[:200]!r}"
    assert list(where.iterdir()) == [], f"{case.id}: wrote {[p.name for p in where.iterdir()]}"


def _ids(cases: list[Case]) -> list[str]:
    return [c.id for c in cases]


FAST = all_cases(fast=True)
FULL = all_cases()


@pytest.mark.parametrize("case", FAST, ids=_ids(FAST))
def test_extreme_value_fast(
    case: Case, capfd: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A sample of the table (every field at a few extremes and the ends of its range): runs or
    one located line, nothing printed, nothing written."""
    _check(case, capfd, tmp_path, monkeypatch)


@pytest.mark.slow
@pytest.mark.parametrize("case", FULL, ids=_ids(FULL))
def test_extreme_value(
    case: Case, capfd: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The whole table: runs or one located line, nothing printed, nothing written."""
    _check(case, capfd, tmp_path, monkeypatch)


def test_every_numeric_field_is_walked() -> None:
    """Each numeric field reachable in the scenario schema is walked in some context."""
    walked = {
        (leaf.owner.__qualname__, leaf.name)
        for ctx in CONTEXTS.values()
        for leaf in leaves(Scenario, ctx.tree)
        if any(leaf.path[: len(p)] == p for p in ctx.prefixes)
    }
    missing = all_numeric_fields(Scenario) - walked
    assert not missing, f"numeric fields in no context: {sorted(missing)}"


# ---------------------------------------------------------------------------
# Sweep files: the same walk over SweepFile, through load_sweep and the first run
# ---------------------------------------------------------------------------

SWEEP_SOURCE = "sweep.yaml"


def _sweep_base() -> dict[str, Any]:
    tree = _nominal()
    tree["controllers"] = {"paper": tree["controllers"]["paper"]}
    return tree


def _sweep(**changes: Any) -> dict[str, Any]:
    tree: dict[str, Any] = {
        "name": "extreme_sweep",
        "base": "base.yaml",
        "controllers": ["paper"],
        "seeds": [0, 1],
        "seed": 3,
        "overrides": ["duration=0.003"],
        "axes": [
            {"key": "plant.params.mo", "values": [1.0, 2.0]},
            {"key": "initial.position_error", "linspace": [0.0, 0.01, 2]},
            {"key": "task.interaction_force", "random": {"uniform": [4.0, 6.0]}, "count": 2},
            {"key": "sensors.position_noise", "random": {"normal": [0.001, 0.0001]}, "count": 2},
        ],
    }
    tree.update(changes)
    return tree


SWEEP_CONTEXTS: dict[str, dict[str, Any]] = {
    "sweep": _sweep(),
    "sweep_repetitions": _sweep(seeds=None, repetitions=2),
}


def sweep_cases(fast: bool = False) -> list[Case]:
    """The table over a sweep file's numbers; ``fast``: one case per field, taken in turn."""
    out: list[Case] = []
    n = 0
    for name, tree in SWEEP_CONTEXTS.items():
        tree = {k: v for k, v in tree.items() if v is not None}
        for leaf in leaves(SweepFile, tree):
            label = _label(leaf.path)
            values = _distinct((*EXTREMES, *edges(leaf)))
            mine: list[Case] = []
            if leaf.kind == "number":
                mine += [Case(f"{name}:{label}={v!r}", name, leaf.path, v, ()) for v in values]
            elif leaf.kind == "fixed":
                current = _get(tree, leaf.path)
                if current is None:
                    continue  # another axis of the context has it
                items = list(current)
                for v in values:
                    for i in range(leaf.size):
                        changed = list(items)
                        changed[i] = v
                        mine.append(Case(f"{name}:{label}=[{i}]:{v!r}", name, leaf.path, changed, ()))
            else:
                mine += [Case(f"{name}:{label}=[0]:{v!r}", name, leaf.path, [v], ()) for v in values]
                if not fast:
                    mine.append(Case(f"{name}:{label}=long:{LONG}", name, leaf.path, list(range(LONG)), ()))
            out += [mine[n % len(mine)]] if fast else mine
            n += 1
    # the axes' values and a swept key nothing else walks: a long list, the controllers mapping
    axis = ("axes", 0, "values")
    if not fast:
        out.append(
            Case(f"sweep:axes[0].values=long:{LONG}", "sweep", axis, [1.0 + i for i in range(LONG)], ())
        )
    for v in FAST_EXTREMES if fast else (*EXTREMES, [1e308, 1e308]):
        out.append(Case(f"sweep:axes[0].values=[{v!r}]", "sweep", axis, [v], ()))
    out.append(
        Case("sweep:axes[0].key=controllers", "sweep", ("axes", 0), {"key": "controllers", "values": [1]}, ())
    )
    out.append(Case("sweep:seeds=[2**64]", "sweep", ("seeds",), [2**64], ()))
    return out


def sweep_outcome(case: Case, folder: Path) -> str | None:
    """``outcome`` for a sweep file in ``folder``: load_sweep, then the first run built and run."""
    from mpc_push.experiments.runner import check_buildable, run_controller
    from mpc_push.experiments.sweep_definition import load_sweep

    tree = copy.deepcopy({k: v for k, v in SWEEP_CONTEXTS[case.context].items() if v is not None})
    _put(tree, case.path, case.value)
    (folder / "base.yaml").write_text(dump_yaml(_sweep_base()), encoding="utf-8")
    path = folder / SWEEP_SOURCE
    path.write_text(dump_yaml(tree), encoding="utf-8")
    located = re.compile(
        rf"({re.escape(str(path))}|{re.escape(str(folder / 'base.yaml'))}):(\d+) (\S+): (.+)"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            sweep = load_sweep(path)
            run = sweep.runs[0]
            sc = parse_scenario(run.scenario_yaml, source=SOURCE)
            built = check_buildable(sc, [run.controller])
            run_controller(sc, run.controller, built[run.controller])
        except MpcPushError as exc:
            lines = str(exc).splitlines()
            if len(lines) > 1:
                return f"{len(lines)} lines: {str(exc)[:300]!r}"
            if located.fullmatch(lines[0]) is None and _LOCATED.fullmatch(lines[0]) is None:
                return f"not located: {lines[0][:300]!r}"
        except Exception as exc:
            return f"{type(exc).__name__}: {str(exc)[:300]!r} at {_where(exc)}"
    return None


SWEEP_FAST = sweep_cases(fast=True)
SWEEP_FULL = sweep_cases()


def _check_sweep(case: Case, capfd: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    folder = tmp_path / "files"
    folder.mkdir()
    problem = sweep_outcome(case, folder)
    out, err = capfd.readouterr()
    assert problem is None, f"{case.id}: {problem}"
    assert (out, err) == ("", ""), f"{case.id}: printed {out[:200]!r} {err[:200]!r}"
    assert sorted(p.name for p in folder.iterdir()) == ["base.yaml", SWEEP_SOURCE]


@pytest.mark.parametrize("case", SWEEP_FAST, ids=_ids(SWEEP_FAST))
def test_extreme_sweep_value_fast(case: Case, capfd: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """A sweep file's numbers at a few extremes: load_sweep and the first run, or one located line."""
    _check_sweep(case, capfd, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("case", SWEEP_FULL, ids=_ids(SWEEP_FULL))
def test_extreme_sweep_value(case: Case, capfd: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """A sweep file's numbers at the whole table: load_sweep and the first run, or one located line."""
    _check_sweep(case, capfd, tmp_path)


def test_every_numeric_field_of_a_sweep_is_walked() -> None:
    walked = {
        (leaf.owner.__qualname__, leaf.name)
        for tree in SWEEP_CONTEXTS.values()
        for leaf in leaves(SweepFile, {k: v for k, v in tree.items() if v is not None})
    }
    missing = all_numeric_fields(SweepFile) - walked
    assert not missing, f"numeric fields in no sweep context: {sorted(missing)}"


# ---------------------------------------------------------------------------
# The command line: hand-picked hostile values, each one line on stderr, exit 2, nothing written
# ---------------------------------------------------------------------------

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "configs" / "paper_nominal.yaml"
MUJOCO = ROOT / "configs" / "paper_nominal_mujoco.yaml"
SHORT = ("--set", "duration=0.01")

#: ``(config, --set items, the key the one line names)``.
CLI_VALUES: tuple[tuple[Path, tuple[str, ...], str], ...] = (
    (NOMINAL, ("controllers.mpc.solver.max_iter=2147483648",), "controllers.mpc.solver.max_iter"),
    (
        NOMINAL,
        ("controllers.mpc.solver.check_termination=100000000000000000000",),
        "controllers.mpc.solver.check_termination",
    ),
    (
        NOMINAL,
        ("controllers.mpc.solver.check_termination=1000", "controllers.mpc.solver.max_iter=999"),
        "controllers.mpc.solver.check_termination",
    ),
    (
        NOMINAL,
        (
            "controllers.mpc.solver.backend=daqp",
            "controllers.mpc.solver.check_termination=100000000000000000000",
        ),
        "controllers.mpc.solver.check_termination",
    ),
    (NOMINAL, ("controllers.mpc.weights.position=1e300",), "controllers.mpc.weights.position"),
    (NOMINAL, ("controllers.mpc.weights.position=5e-324",), "controllers.mpc.weights.position"),
    (NOMINAL, ("controllers.mpc.weights.input=[1e308, 2e-3]",), r"controllers.mpc.weights.input\[0\]"),
    (
        NOMINAL,
        (
            "controllers.mpc.weights={position: 1e-12, velocity: 1e-12, acceleration: 1e-12, "
            "input: [1e12, 1e12]}",
        ),
        "controllers.mpc.weights",
    ),
    (NOMINAL, ("controllers.mpc.constraints.rate_max=5e-324",), "controllers.mpc.constraints.rate_max"),
    (
        NOMINAL,
        ("disturbances=[{type: sine, amplitude: 1e308, frequency: 1.0}]",),
        r"disturbances\[0\].amplitude",
    ),
    (
        NOMINAL,
        ("disturbances=[{type: sine, amplitude: 1.0, frequency: 1e308}]",),
        r"disturbances\[0\].frequency",
    ),
    (NOMINAL, ("duration=1e308",), "duration"),
    (NOMINAL, ("plant.timestep=5e-324",), "plant.timestep"),
    (NOMINAL, ("seed=18446744073709551616",), "seed"),
    (MUJOCO, ("plant.params.mo=1e-300",), "plant.params.mo"),
    (MUJOCO, ("plant.params.b1=1e308",), "plant.params.b1"),
)


def _cli_id(case: tuple[Path, tuple[str, ...], str]) -> str:
    return f"{case[0].stem}:{'+'.join(case[1])[:60]}"


#: The command-line cases of the fast tier (a fresh interpreter each, about 2 s): the rest are slow.
FAST_CLI = {0, 7, 14}


def _cli_params() -> list[Any]:
    out = []
    for i, case in enumerate(CLI_VALUES):
        for command in ("validate", "run"):
            fast = i in FAST_CLI and command == "run"
            marks = () if fast else (pytest.mark.slow,)
            out.append(pytest.param(case, command, marks=marks, id=f"{command}-{_cli_id(case)}"))
    return out


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mpc_push", *args], cwd=cwd, capture_output=True, text=True, timeout=300
    )


def _one_line(stderr: str, source: str, key: str) -> None:
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    # a value of --set has no line; a value of the file has its line
    where = re.escape(source) if source == "--set" else rf"{re.escape(source)}:\d+"
    assert re.fullmatch(rf"(Error: )?{where} {key}: .+", lines[0]), lines[0]
    assert len(lines[0]) < 400 and "Traceback" not in stderr


@pytest.mark.parametrize(("case", "command"), _cli_params())
@pytest.mark.slow
def test_cli_value_is_one_located_line_exit_2_nothing_written(
    case: tuple[Path, tuple[str, ...], str], command: str, tmp_path: Path
) -> None:
    """The real CLI in a fresh interpreter: stderr at the file descriptor, one line, exit 2."""
    config, items, key = case
    if config == MUJOCO and missing_extra("mujoco") is not None:
        pytest.skip("needs the mujoco extra")
    args = [command, str(config), *SHORT]
    for item in items:
        args += ["--set", item]
    if command == "run":
        args += ["--out", str(tmp_path / "out")]
    proc = _cli(args, tmp_path)
    assert proc.returncode == 2, proc.stderr
    _one_line(proc.stderr, "--set", key)
    assert proc.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no out, no MUJOCO_LOG.TXT


def _run_folder(tmp_path: Path) -> Path:
    out = tmp_path / "results"
    proc = _cli(["run", str(NOMINAL), "--controller", "mpc", *SHORT, "--out", str(out)], tmp_path)
    assert proc.returncode == 0, proc.stderr
    return out / "paper_nominal" / "mpc"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("options", "expected"),
    [
        (
            ["--fps", "1e308", "--speed", "5e-324"],
            r"Error: --fps: 1e\+308 is not in the range 0\.01<=x<=100\.0\.",
        ),
        (["--speed", "5e-324"], r"Error: --speed: 5e-324 is not in the range 1e-06<=x<=1000000\.0\."),
        (["--fps", "nan"], r"Error: --fps: expected a number, got 'nan'"),
        (["--fps", "abc"], r"Error: --fps: expected a number, got 'abc'"),
        (["--fps", "100", "--speed", "1e-6"], r"Error: \d+ frames .* exceeds 3000; .*"),
    ],
)
def test_cli_animate_fps_and_speed_are_one_line_exit_2(
    options: list[str], expected: str, tmp_path: Path
) -> None:
    run = _run_folder(tmp_path)
    before = sorted(p.name for p in run.iterdir())
    proc = _cli(["animate", str(run), *options], tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert re.fullmatch(expected, proc.stderr.strip()), proc.stderr
    assert sorted(p.name for p in run.iterdir()) == before


@pytest.mark.parametrize(
    "content",
    ["", pytest.param("t,x_o\n", marks=pytest.mark.slow), pytest.param("\n", marks=pytest.mark.slow)],
)
@pytest.mark.parametrize("command", ["plot", pytest.param("animate", marks=pytest.mark.slow)])
def test_cli_plot_and_animate_on_an_empty_trajectory_are_one_line_exit_2(
    content: str, command: str, tmp_path: Path
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "trajectory.csv").write_text(content)
    proc = _cli([command, str(run)], tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"Error: {run / 'trajectory.csv'}: "), proc.stderr
    assert sorted(p.name for p in run.iterdir()) == ["trajectory.csv"]
