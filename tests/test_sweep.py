"""Sweeps: expansion, strict sweep files, resume, failing runs, local pool vs Dask.

Runs are kept short (``duration=0.2`` or less) so the whole file stays well
under a minute; the local pool and the Dask cluster start real processes.
"""

from __future__ import annotations

import csv
import io
import json
import re
import sqlite3
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from mpc_push_cli.main import main

from mpc_push.config.scenario import parse_scenario
from mpc_push.errors import ConfigError, OutputError
from mpc_push.experiments.outputs import cpu_model
from mpc_push.experiments.store import RunStore
from mpc_push.experiments.sweep import (
    TIMING_METRIC,
    SweepError,
    execute_run,
    is_success,
    load_sweep,
    run_hash,
    run_sweep,
)
from mpc_push.reporting.sweep import write_sweep_report

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "configs" / "paper_nominal.yaml"


def write_sweep(tmp_path: Path, body: str, name: str = "s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(f"name: t\nbase: {NOMINAL}\n" + body)
    return path


def line_of(path: Path, text: str) -> int:
    return next(i for i, s in enumerate(path.read_text().splitlines(), 1) if text in s)


# ---------------------------------------------------------------------------
# Expansion
# ---------------------------------------------------------------------------


def test_grid_is_the_cartesian_product_in_order_and_each_run_carries_its_values(
    tmp_path: Path,
) -> None:
    path = write_sweep(
        tmp_path,
        """\
controllers: [paper-actual, paper-desired]
seeds: [3, 7]
overrides: [duration=0.1]
axes:
  - key: plant.params.mo
    values: [0.5, 2.0]
  - key: initial.position_error
    linspace: [0.0, 0.3, 4]
""",
    )
    sweep = load_sweep(path)
    assert sweep.axes[1].values == (0.0, 0.1, 0.2, 0.3)  # rounded, not 0.30000000000000004
    assert len(sweep.runs) == 2 * 4 * 2 * 2
    first = sweep.runs[:4]
    assert [(r.point, r.controller, r.seed) for r in first] == [
        ((0.5, 0.0), "paper-actual", 3),
        ((0.5, 0.0), "paper-actual", 7),
        ((0.5, 0.0), "paper-desired", 3),
        ((0.5, 0.0), "paper-desired", 7),
    ]
    for run in sweep.runs:
        sc = parse_scenario(run.scenario_yaml)
        assert (sc.plant.params.mo, sc.initial.position_error) == run.point
        assert sc.seed == run.seed and sc.duration == 0.1
        assert list(sc.controllers) == [run.controller]  # one controller per run
        assert run.run_id == run_hash(run.scenario_yaml, run.controller)
    assert len({r.run_id for r in sweep.runs}) == len(sweep.runs)
    assert [r.run_id for r in load_sweep(path).runs] == [r.run_id for r in sweep.runs]  # deterministic


@pytest.mark.slow
def test_random_axes_are_seeded_by_the_sweep_seed_and_independent_of_other_axes(
    tmp_path: Path,
) -> None:
    body = """\
seed: {seed}
controllers: [paper-desired, paper-actual]
repetitions: 2
overrides: [duration=0.05]
axes:
{extra}  - key: initial.position_error
    random: {{uniform: [-0.2, 0.1]}}
    count: 5
  - key: sensors.position_noise
    random: {{normal: [0.001, 0.0001]}}
    count: 3
"""
    a = load_sweep(write_sweep(tmp_path, body.format(seed=1, extra=""), "a.yaml"))
    b = load_sweep(write_sweep(tmp_path, body.format(seed=1, extra=""), "b.yaml"))
    c = load_sweep(write_sweep(tmp_path, body.format(seed=2, extra=""), "c.yaml"))
    assert a.axes == b.axes and a.axes != c.axes
    errors = a.axes[0].values
    assert len(errors) == 5 and all(-0.2 <= v < 0.1 for v in errors) and list(errors) == sorted(errors)
    assert len(a.axes[1].values) == 3 and all(abs(v - 0.001) < 0.001 for v in a.axes[1].values)
    assert len(a.runs) == 5 * 3 * 2 * 2 and a.seeds == (0, 1)
    # An axis added in front changes the axis index, hence the draws of the others...
    shifted = load_sweep(
        write_sweep(
            tmp_path,
            body.format(seed=1, extra="  - key: plant.params.mo\n    values: [1.0]\n"),
            "d.yaml",
        )
    )
    assert shifted.axes[1].values != errors  # ...documented: draws depend on (seed, axis index)


def test_integer_linspace_stays_integer_and_a_swept_seed_is_the_seed_column(tmp_path: Path) -> None:
    sweep = load_sweep(
        write_sweep(tmp_path, "controllers: [paper-actual]\naxes:\n  - {key: seed, linspace: [0, 4, 3]}\n")
    )
    assert sweep.axes[0].values == (0, 2, 4)
    assert [r.seed for r in sweep.runs] == [0, 2, 4]


# ---------------------------------------------------------------------------
# Strict sweep files: file:line key: message
# ---------------------------------------------------------------------------

BAD = [
    (
        "axes:\n  - key: plant.params.mox\n    values: [1.0]\n",
        "key: plant.params.mox",
        "axes[0].key",
        "plant.params.mox: unknown key, did you mean 'mo'?",
    ),
    (
        "axes:\n  - key: plant.params.mo\n    values: [1.0, -2.0]\n",
        "values: [1.0, -2.0]",
        "axes[0].values[1]",
        "plant.params.mo: Input should be greater than or equal to 0.000001",
    ),
    (
        "axes:\n  - key: plant.params.mo\n    values: [1.0, 1.0]\n",
        "values: [1.0, 1.0]",
        "axes[0].values[1]",
        "duplicate of item 0",
    ),
    (
        "axes:\n  - key: plant.params.mo\n    linspace: [0.5, 2.0]\n",
        "linspace: [0.5, 2.0]",
        "axes[0].linspace",
        "expected [start, stop, count]",
    ),
    (
        "axes:\n  - key: plant.params.mo\n    random: {uniform: [0.5, 2.0]}\n",
        "- key: plant.params.mo",
        "axes[0]",
        "random draws need count",
    ),
    (
        "axes:\n  - key: plant.params.mo\n    random: {uniform: [0.5, -2.0]}\n    count: 2\n",
        "random: {uniform",
        "axes[0].random.uniform",
        "expected low < high",
    ),
    (
        "axes:\n  - key: plant.params.mo\n    value: [1.0]\n",
        "value: [1.0]",
        "axes[0].value",
        "unknown key, did you mean 'values'?",
    ),
    ("axis: []\n", "axis: []", "axis", "unknown key, did you mean 'axes'?"),
    (
        "seeds: [0]\nrepetitions: 2\n",
        "repetitions: 2",
        "repetitions",
        "seeds or repetitions, not both",
    ),
    (  # the scenario's wording: one set of diagnostics for both files
        "repetitions: 0\n",
        "repetitions: 0",
        "repetitions",
        "Input should be greater than or equal to 1, got 0",
    ),
    (
        "controllers: [paper-desird]\n",
        "controllers:",
        "controllers[0]",
        "no controller named 'paper-desird' in the base, did you mean 'paper-desired'?",
    ),
    (
        "overrides: [duration=0.1, plant.params.m0=2.0]\n",
        "overrides:",
        "overrides[1]",
        "plant.params.m0: unknown key",
    ),
    (
        "overrides: [duration=-1.0]\n",
        "overrides:",
        "overrides[0]",
        "duration: Input should be greater than 0",
    ),
    (
        "axes:\n  - key: plant.timestep\n    values: [1.0e-4, 2.0e-4]\n"  # each valid alone...
        "  - key: control.timestep\n    values: [4.0e-4, 5.0e-4]\n",  # ...not 2e-4 with 5e-4
        "axes:",
        "axes",
        "the point plant.timestep=0.0002, control.timestep=0.0005 is not a valid scenario: "
        "control.timestep: must be an integer multiple",
    ),
]


BAD += [  # the sweep file's own schema (mpc_push.config.sweep), through the scenario's diagnostics
    ("seeds: [1, 1]\n", "seeds: [1, 1]", "seeds[1]", "duplicate of item 0 (1)"),
    ("seed: -1\n", "seed: -1", "seed", "Input should be greater than or equal to 0, got -1"),
    (
        "controllers: [paper-actual, paper-actual]\n",
        "controllers:",
        "controllers[1]",
        'duplicate of item 0 ("paper-actual")',
    ),
    (
        "axes:\n  - key: plant.params.mo\n    values: [1.0]\n    linspace: [0.5, 2.0, 3]\n",
        "- key: plant.params.mo",
        "axes[0]",
        "give exactly one of values, linspace, random, got values and linspace",
    ),
    (
        "axes:\n  - key: plant.params.mo\n    values: [1.0]\n    count: 3\n",
        "count: 3",
        "axes[0].count",
        "count belongs to random draws only",
    ),
    (
        "axes:\n  - key: plant.params.mo\n    values: null\n",
        "values: null",
        "axes[0].values",
        "expected a list, got null",
    ),
    (
        "axes:\n  - key: plant.params.mo\n    linspace: [0.5, 2.0, 1]\n",
        "linspace:",
        "axes[0].linspace[2]",
        "Input should be greater than or equal to 2, got 1",
    ),
    (
        "axes:\n  - key: plant.params.mo\n    linspace: [0.5, '2', 3]\n",
        "linspace:",
        "axes[0].linspace[1]",
        "expected a number, got the string '2' (a quoted number is a string: remove the quotes)",
    ),
    (
        "axes:\n  - key: plant.params.mo\n    linspace: [1.0, 1.0, 3]\n",
        "linspace:",
        "axes[0].linspace",
        "start and stop are equal (1.0): use values: [1.0]",
    ),
    (
        "axes:\n  - key: plant.params.mo\n    random: {normal: [1.0, 0.0]}\n    count: 2\n",
        "random:",
        "axes[0].random.normal[1]",
        "the standard deviation must be > 0, got 0.0",
    ),
    (
        "axes:\n  - key: plant.params.mo\n    random: {unifrom: [0.5, 2.0]}\n    count: 2\n",
        "random:",
        "axes[0].random.unifrom",
        "unknown key, did you mean 'uniform'?",
    ),
    (
        "axes:\n  - {key: plant.params.mo, values: [1.0]}\n  - key: plant.params.mo\n    values: [2.0]\n",
        "- key: plant.params.mo",  # the second axis
        "axes[1].key",
        "'plant.params.mo' is already swept by an earlier axis",
    ),
    (
        "repetitions: 2\naxes:\n  - key: seed\n    values: [1, 2]\n",
        "key: seed",
        "axes[0].key",
        "the seed is swept by seeds/repetitions already: drop one",
    ),
    (
        "success:\n  - separation_time <= 0\n  - max_pul_demand <= 0.05\n",
        "max_pul_demand",
        "success[1]",
        "unknown metric 'max_pul_demand', did you mean 'max_pull_demand'?",
    ),
    (
        "success:\n  - separation_time =< 0\n",
        "=< 0",
        "success[0]",
        "expected 'metric op number' with op one of <=, <, >=, >, ==",
    ),
    (
        "success:\n  - max_gap <= inf\n",
        "max_gap",
        "success[0]",
        "the bound of max_gap must be finite, got 'inf'",
    ),
    (
        "success:\n  - max_gap < 1e-6\n  - max_gap  <  1e-6\n",
        "max_gap  <",
        "success[1]",
        'duplicate of item 0 ("max_gap  <  1e-6" is "max_gap < 1e-6")',
    ),
    (
        "success: []\n",
        "success:",
        "success",
        "at least 1 item",
    ),
]


@pytest.mark.parametrize(("body", "at", "key", "message"), BAD, ids=[b[2] + ":" + b[3][:20] for b in BAD])
def test_a_bad_sweep_file_names_file_line_and_key(
    tmp_path: Path, body: str, at: str, key: str, message: str
) -> None:
    path = write_sweep(tmp_path, body)
    with pytest.raises(ConfigError) as info:
        load_sweep(path)
    assert str(info.value).startswith(f"{path}:{line_of(path, at)} {key}: "), str(info.value)
    assert message in str(info.value)


def test_an_error_inside_the_base_scenario_names_both_files(tmp_path: Path) -> None:
    base = tmp_path / "base.yaml"
    base.write_text(NOMINAL.read_text().replace("duration: 4.0", "duration: -4.0"))
    path = tmp_path / "s.yaml"
    path.write_text("name: t\nbase: base.yaml\n")  # relative to the sweep file
    with pytest.raises(
        ConfigError,
        match=rf"s.yaml:2 base: the base scenario is invalid: .*base.yaml:"
        rf"{line_of(base, 'duration: -4.0')} duration",
    ):
        load_sweep(path)


def test_every_problem_of_a_sweep_file_is_reported_in_line_order(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("name: a b\nbase: x.yaml\nseed: 1.5\naxis: []\n")
    with pytest.raises(ConfigError) as info:
        load_sweep(path)
    assert str(info.value).splitlines() == [
        f"{path}:1 name: names must match [A-Za-z0-9_-]+ (at most 64 characters), got 'a b'",
        f"{path}:3 seed: expected an integer, got the number 1.5",
        f"{path}:4 axis: unknown key, did you mean 'axes'?",
    ]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "- a\n",
            r"s\.yaml:1: expected a mapping of keys \(name, base, \.\.\.\) at the top level, got a list$",
        ),
        ("name: t\n", r"s\.yaml:1 base: required key is missing$"),
        (
            "name: t\nbase: nope.yaml\n",
            r"s\.yaml:2 base: cannot read the base scenario: .*nope\.yaml: no such file$",
        ),
    ],
)
def test_a_sweep_file_that_is_not_a_sweep(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_sweep(path)


def test_sweep_and_scenario_share_the_name_rule_and_the_hint() -> None:
    from mpc_push.config.diagnostics import unknown_key
    from mpc_push.config.names import NAME_RULE, is_name
    from mpc_push.config.sweep import SweepFile
    from mpc_push.experiments.outputs import check_name

    assert is_name("a-b_1") and not is_name("a b") and not is_name("x" * 65) and is_name("x" * 64)
    with pytest.raises(OutputError, match=re.escape(f"must match {NAME_RULE}, got 'x y'")):
        check_name("x y")
    with pytest.raises(ConfigError, match=re.escape(f"names must match {NAME_RULE}, got '{'x' * 65}'")):
        parse_scenario(f"name: {'x' * 65}\nduration: 1.0\ncontrollers: {{p: {{type: paper}}}}\n")
    assert unknown_key("axis", list(SweepFile.model_fields)) == "unknown key, did you mean 'axes'?"


# ---------------------------------------------------------------------------
# Running: resume, failures, folders
# ---------------------------------------------------------------------------


def small_sweep(tmp_path: Path, values: str = "[0.5, 1.0]") -> Path:
    return write_sweep(
        tmp_path,
        f"""\
controllers: [paper-desired, paper-actual]
overrides: [duration=0.05]
axes:
  - key: initial.position_error
    values: {values}
""",
    )


def read_csv(path: Path) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(path.read_text())))


@pytest.mark.slow
def test_rerunning_skips_finished_runs_and_reruns_only_missing_ones(tmp_path: Path) -> None:
    sweep = load_sweep(small_sweep(tmp_path))
    out = tmp_path / "out"
    first = run_sweep(sweep, out, workers=1, summary=False)
    assert (first.executed, first.cached) == (4, 0) and first.store == out / "t" / "runs.sqlite"
    with RunStore(first.store) as store:
        assert sorted(store.stored_codes()) == sorted(r.run_id for r in sweep.runs)
    calls: list[tuple[int, int]] = []
    again = run_sweep(
        sweep, out, workers=1, progress=lambda d, t: calls.append((d, t)), report=write_sweep_report
    )
    assert (again.executed, again.cached) == (0, 4) and calls == [(4, 4)]
    with sqlite3.connect(first.store) as db:  # a run deleted from the store is run again
        db.execute("DELETE FROM runs WHERE run_id IN (?, ?)", (sweep.runs[2].run_id, sweep.runs[3].run_id))
    third = run_sweep(sweep, out, workers=1, summary=False)
    assert (third.executed, third.cached) == (2, 2)
    rows = read_csv(out / "t" / "runs.csv")  # written by the second call, from all four runs
    assert [r["run_id"] for r in rows] == [r.run_id for r in sweep.runs]
    assert [r["initial.position_error"] for r in rows] == ["0.5", "0.5", "1.0", "1.0"]
    assert {
        "controller",
        "seed",
        "status",
        "error",
        "success",
        "separation_time",
        "max_gap",
    } <= set(rows[0])
    for name in ("report.md", "report.html", "summary.csv", "sweep.json"):
        assert (out / "t" / name).is_file()


@pytest.mark.slow
def test_a_failing_run_is_recorded_with_its_error_and_the_sweep_goes_on(tmp_path: Path) -> None:
    path = write_sweep(
        tmp_path,
        """\
controllers: [paper-desired]
overrides: [duration=0.05]
axes:
  - key: controllers.paper-desired.force_pole
    values: [-50.0, -1.0e300]
""",
    )
    outcome = run_sweep(load_sweep(path), tmp_path / "out", workers=1, report=write_sweep_report)
    assert [r.status for r in outcome.runs] == ["ok", "error"] and outcome.lost == 0
    # a force pole of -1e300 takes the object 1e274 m away in one step: the loop stops it as diverged
    assert outcome.runs[1].error.startswith("diverged: ") and outcome.runs[1].success is False
    with RunStore(outcome.store) as store:
        stored = dict(store.results())[outcome.runs[1].spec.run_id]
        assert stored.status == "error" and stored.error.startswith("diverged: ")
        assert "force_pole: -1.0e+300" in store.scenario(outcome.runs[1].spec.run_id)  # to reproduce it
    rows = read_csv(tmp_path / "out" / "t" / "runs.csv")
    assert [r["status"] for r in rows] == ["ok", "failed (diverged)"] and "diverged" in rows[1]["error"]
    assert "1 ended with an error" in (tmp_path / "out" / "t" / "report.md").read_text()


def test_execute_run_turns_any_exception_into_an_error_record() -> None:
    out = execute_run("name: x\n", "paper-desired")
    assert out["status"] == "error" and out["error"].startswith("ConfigError: <sweep run>")
    assert out["metrics"] == {}
    json.dumps(out)  # plain data


def test_success_means_no_separation_and_no_slip_or_drop_where_measured() -> None:
    assert is_success("ok", {"separation_time": 0.0})
    assert not is_success("ok", {"separation_time": 0.01})
    assert not is_success("ok", {"separation_time": 0.0, "slip_time": 0.2})
    assert not is_success("ok", {"separation_time": 0.0, "dropped": 1.0})
    assert not is_success("error", {"separation_time": 0.0})


@pytest.mark.slow
def test_a_folder_of_a_different_definition_is_refused_without_force(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_sweep(load_sweep(small_sweep(tmp_path)), out, workers=1, summary=False)
    wider = load_sweep(small_sweep(tmp_path, "[0.5, 1.0, 1.5]"))
    with pytest.raises(OutputError, match="holds runs of a different definition of sweep 't'.*--force"):
        run_sweep(wider, out, workers=1, summary=False)
    forced = run_sweep(wider, out, workers=1, summary=False, force=True)
    assert (forced.executed, forced.cached) == (2, 4)  # stored runs are reused by hash
    # The same files resolving to other scenarios (a new schema default, say): the same
    # definition, taken without --force (the code-aware cache recomputes what changed).
    marker = out / "t" / "sweep.json"
    stored = json.loads(marker.read_text())
    marker.write_text(json.dumps({**stored, "fingerprint": "from older code"}))
    same = run_sweep(wider, out, workers=1, summary=False)
    assert (same.executed, same.cached) == (0, 6)


def test_a_shared_executor_runs_the_sweep_and_is_left_open(tmp_path: Path) -> None:
    from concurrent.futures import ThreadPoolExecutor

    sweep = load_sweep(small_sweep(tmp_path))
    with ThreadPoolExecutor(2) as pool:
        outcome = run_sweep(sweep, tmp_path / "out", executor=pool, summary=False)
        assert outcome.executed == 4 and pool.submit(int).result() == 0
        with pytest.raises(SweepError, match="one of workers, scheduler and executor"):
            run_sweep(sweep, tmp_path / "out", executor=pool, workers=2)


def assert_indexes_like_a_list(seq: Any, same: Callable[[Any], Any]) -> None:
    """Any index or slice of ``seq`` gives what it gives on ``list(seq)`` (compared by ``same``)."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    whole = list(seq)
    assert len(whole) == len(seq) and [same(r) for r in whole] == [same(r) for r in seq]

    @settings(max_examples=40, deadline=None)
    @given(st.integers(-len(whole), len(whole) - 1), st.slices(len(whole) + 2))
    def check(index: int, part: slice) -> None:
        assert same(seq[index]) == same(whole[index])
        assert [same(r) for r in seq[part]] == [same(r) for r in whole[part]]

    check()
    with pytest.raises(IndexError):
        seq[len(whole)]


def test_the_results_and_the_runs_to_compute_index_and_slice_like_lists(tmp_path: Path) -> None:
    """``outcome.runs`` (read back from the store) and the plan's runs to compute are sequences."""
    from array import array
    from concurrent.futures import ThreadPoolExecutor

    from mpc_push.experiments.sweep import _Todo

    sweep = load_sweep(small_sweep(tmp_path, "[0.0, 0.25, 0.5]"))
    with ThreadPoolExecutor(2) as pool:
        table = run_sweep(sweep, tmp_path / "out", executor=pool, summary=False).runs

    def key(row: Any) -> tuple[Any, ...]:  # NaN metrics compare by their text
        return (row.spec, row.status, row.error, repr(sorted(row.metrics.items())))

    assert_indexes_like_a_list(table, key)
    assert_indexes_like_a_list(_Todo(sweep.runs, array("q", [4, 0, 5, 2])), lambda spec: spec)


def test_local_workers_get_single_threaded_blas_unless_the_user_says_otherwise(monkeypatch) -> None:
    import os

    from mpc_push.experiments.sweep import WORKER_ENVIRONMENT, worker_environment

    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    with worker_environment():
        assert os.environ["OPENBLAS_NUM_THREADS"] == "1" and os.environ["OMP_NUM_THREADS"] == "3"
    assert "OPENBLAS_NUM_THREADS" not in os.environ and os.environ["OMP_NUM_THREADS"] == "3"
    assert set(WORKER_ENVIRONMENT) >= {"OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"}


# ---------------------------------------------------------------------------
# Local processes vs a Dask cluster
# ---------------------------------------------------------------------------


def comparable(path: Path) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if not TIMING_METRIC.search(k)} for row in read_csv(path)]


@pytest.mark.slow
def test_local_pool_and_dask_local_cluster_give_identical_runs(tmp_path: Path) -> None:
    from distributed import LocalCluster  # in the test extra: this test must run in CI

    path = write_sweep(
        tmp_path,
        """\
controllers: [paper-desired, paper-actual]
repetitions: 2
overrides: [duration=0.2, sensors.position_noise=1.0e-4]
axes:
  - key: plant.params.mo
    values: [0.5, 2.0]
  - key: initial.position_error
    values: [-0.1, 0.0]
""",
    )
    sweep = load_sweep(path)
    local = run_sweep(sweep, tmp_path / "local", workers=2, summary=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask = run_sweep(sweep, tmp_path / "dask", scheduler=cluster.scheduler_address, summary=False)
    assert local.executed == dask.executed == 16 and dask.lost == 0
    for a, b in zip(local.runs, dask.runs, strict=True):
        timing = {k for k in a.metrics if TIMING_METRIC.search(k)}
        assert "wall_time" in timing
        assert a.status == b.status == "ok"
        assert {k: v for k, v in a.metrics.items() if k not in timing} == {
            k: v for k, v in b.metrics.items() if k not in timing
        }
    assert len({r.metrics["max_abs_position_error"] for r in local.runs}) > 4  # seeds and points differ
    from mpc_push.experiments.sweep import runs_csv

    assert runs_csv(sweep, local.runs).splitlines()[0] == runs_csv(sweep, dask.runs).splitlines()[0]


def test_scheduler_without_dask_installed_is_a_clear_error(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    sweep = load_sweep(small_sweep(tmp_path))
    with pytest.raises(
        SweepError, match=r"--scheduler needs the 'dask' extra: pip install \"mpc-push\[dask\]\""
    ):
        run_sweep(sweep, tmp_path / "out", scheduler="tcp://127.0.0.1:1", summary=False)


# ---------------------------------------------------------------------------
# The command
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_cli_sweep_writes_the_summary_and_bad_input_exits_2(tmp_path: Path) -> None:
    path = small_sweep(tmp_path)
    runner = CliRunner()
    res = runner.invoke(
        main,
        ["sweep", str(path), "--out", str(tmp_path / "o"), "--workers", "1"],
        catch_exceptions=False,
    )
    assert res.exit_code == 0, res.output
    assert "4 runs executed, 0 reused" in res.output and "paper-actual" in res.output
    folder = tmp_path / "o" / "t"
    assert len(read_csv(folder / "runs.csv")) == 4
    html = (folder / "report.html").read_text()
    assert "data:image/png;base64," in html and 'alt="success vs initial-position error"' in html
    assert (folder / "figures" / "success_vs_initial-position_error.png").is_file()

    bad = write_sweep(tmp_path, "axes:\n  - key: plant.params.mox\n    values: [1.0]\n", "bad.yaml")
    res = runner.invoke(main, ["sweep", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and f"bad.yaml:{line_of(bad, 'key: plant')} axes[0].key" in res.output
    assert "Traceback" not in res.output
    res = runner.invoke(main, ["sweep", str(path), "--workers", "1", "--scheduler", "tcp://x:1"])
    assert res.exit_code == 2 and "not both" in res.output


def test_worker_count_is_capped_by_the_runs_and_the_cores(monkeypatch) -> None:
    """`--workers 40` on a 2-run sweep started 40 warm workers (~2.9 GB); now at most one per run and core."""
    import mpc_push.experiments.executors as ex

    monkeypatch.setattr(ex, "default_workers", lambda: 2)
    assert ex.capped_workers(None, 100) == (2, None)
    assert ex.capped_workers(None, 1) == (1, None)
    n, why = ex.capped_workers(40, 2)
    assert n == 2 and why == "--workers 40 capped to 2 (2 runs to compute, 2 cores)"
    n, why = ex.capped_workers(40, 1000)
    assert n == 2 and "2 cores" in why
    assert ex.capped_workers(1, 1000) == (1, None)


@pytest.mark.slow
def test_cli_says_when_it_caps_the_workers(tmp_path: Path) -> None:
    path = write_sweep(
        tmp_path,
        "controllers: [paper-desired]\noverrides: [duration=0.05]\naxes:\n"
        "  - key: initial.position_error\n    values: [0.5]\n",
    )
    res = CliRunner().invoke(main, ["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "40"])
    assert res.exit_code == 0, res.output
    assert "--workers 40 capped to 1 (1 run to compute" in res.output


# ---------------------------------------------------------------------------
# Expansion at scale: ids and texts as every run parsed alone; the run list
# ---------------------------------------------------------------------------


def reference_runs(sweep: Any, every: int = 1) -> list[tuple[int, str, str, int]]:
    """``(index, run_id, scenario_yaml, seed)`` of every ``every``-th run, each scenario parsed
    whole from the base file (the expansion before it validated once per grid point)."""
    from mpc_push.config.sweep import load_sweep_file

    spec, _ = load_sweep_file(sweep.source)
    base = sweep.base.read_text()
    out = []
    for i, run in enumerate(sweep.runs):
        if i % every:
            continue
        items = [
            *sweep.overrides,
            *(f"{a.key}={json.dumps(v)}" for a, v in zip(sweep.axes, run.point, strict=True)),
        ]
        if spec.seed_list is not None:
            items.append(f"seed={run.seed}")
        scenario = parse_scenario(base, str(sweep.base), items)
        single = scenario.model_copy(
            update={"controllers": {run.controller: scenario.controllers[run.controller]}}
        )
        text = single.to_yaml()
        out.append((i, run_hash(text, run.controller), text, scenario.seed))
    return out


@pytest.mark.parametrize("name", ["mass_mismatch.yaml", "region_of_attraction.yaml"])
@pytest.mark.slow
def test_shipped_sweeps_expand_to_the_ids_and_scenarios_of_runs_parsed_one_by_one(name: str) -> None:
    sweep = load_sweep(ROOT / "configs" / "sweeps" / name)
    for i, run_id, text, seed in reference_runs(sweep, every=17):  # every controller and many points
        run = sweep.runs[i]
        assert (run.run_id, run.scenario_yaml, run.seed) == (run_id, text, seed), i


def test_expansion_matches_one_by_one_parsing_with_seeds_random_and_list_values(tmp_path: Path) -> None:
    path = write_sweep(
        tmp_path,
        """\
controllers: [mpc, paper-desired]
seeds: [4, 0]
overrides: [duration=0.1, "controllers.mpc={type: mpc, horizon: 8}"]
axes:
  - key: controllers.paper-desired.motion_poles
    values: [[-20, -20, -20], [-5.0, -6.0, -7.0]]
  - key: sensors.position_noise
    random: {uniform: [0.0, 0.001]}
    count: 2
  - key: initial.position_error
    linspace: [-0.1, 0.1, 3]
""",
    )
    sweep = load_sweep(path)
    assert len(sweep.runs) == 2 * 2 * 3 * 2 * 2 and sweep.seeds == (4, 0)
    got = [(i, r.run_id, r.scenario_yaml, r.seed) for i, r in enumerate(sweep.runs)]
    assert got == reference_runs(sweep)


def test_the_run_list_is_a_sequence_holding_40_bytes_per_run(tmp_path: Path) -> None:
    path = write_sweep(
        tmp_path,
        "controllers: [paper-actual, paper-desired]\nrepetitions: 3\n"
        "axes:\n  - {key: initial.position_error, linspace: [0.0, 0.3, 50]}\n",
    )
    runs = load_sweep(path).runs
    assert len(runs) == 300 and runs.nbytes == 40 * 300
    assert runs[-1] == runs[299] and runs[1:3] == [runs[1], runs[2]]
    assert (runs[0].controller, runs[0].seed, runs[3].controller, runs[6].point) == (
        "paper-actual",
        0,
        "paper-desired",
        (0.00612244897959,),  # linspace points at 12 significant digits
    )
    assert [r.run_id for r in runs] == list(runs.run_ids())
    with pytest.raises(IndexError, match=r"run index 300 out of range \(0 .. 299\)"):
        runs[300]


def test_a_point_invalid_as_a_whole_is_named_once_without_a_seed(tmp_path: Path) -> None:
    path = write_sweep(
        tmp_path,
        "repetitions: 2\naxes:\n  - {key: plant.timestep, values: [1.0e-4, 2.0e-4]}\n"
        "  - {key: control.timestep, values: [4.0e-4, 5.0e-4]}\n",
    )
    with pytest.raises(ConfigError) as info:
        load_sweep(path)
    text = str(info.value)
    assert text.startswith(
        f"{path}:{line_of(path, 'axes:')} axes: the point plant.timestep=0.0002, "
        "control.timestep=0.0005 is not a valid scenario: control.timestep: must be an integer multiple"
    )
    assert "seed" not in text.split(" is not a valid scenario")[0]


# ---------------------------------------------------------------------------
# The success rule
# ---------------------------------------------------------------------------


def test_a_success_rule_holds_on_completed_runs_with_every_criterion_met() -> None:
    from mpc_push.config.sweep import parse_criterion
    from mpc_push.experiments.sweep import SuccessRule

    rule = SuccessRule([parse_criterion("separation_time <= 0"), parse_criterion("max_pull_demand <= 0.05")])
    assert rule("ok", {"separation_time": 0.0, "max_pull_demand": 0.026})
    assert not rule("ok", {"separation_time": 0.0, "max_pull_demand": 0.22})
    assert not rule("ok", {"separation_time": 0.01, "max_pull_demand": 0.0})
    assert not rule("ok", {"separation_time": 0.0})  # a criterion's metric missing: no success
    assert not rule("ok", {"separation_time": 0.0, "max_pull_demand": None})
    assert not rule("error", {"separation_time": 0.0, "max_pull_demand": 0.0})
    assert rule.short == "separation_time <= 0, max_pull_demand <= 0.05"
    default = SuccessRule()
    assert default("ok", {"separation_time": 0.0, "slip_time": 0.0}) and not default(
        "ok", {"separation_time": 0.0, "slip_time": 0.1}
    )
    assert "default rule" in default.describe() and "success rule" in rule.describe()


@pytest.mark.slow
def test_changing_the_success_rule_recomputes_nothing_and_the_summary_follows_it(tmp_path: Path) -> None:
    body = (
        "controllers: [paper-desired]\noverrides: [duration=0.05]\n"
        "axes:\n  - key: initial.position_error\n    values: [0.0, 0.1]\n"
    )
    path = write_sweep(tmp_path, body)
    out = tmp_path / "out"
    first = run_sweep(load_sweep(path), out, workers=1, report=write_sweep_report)
    assert [r["success"] for r in read_csv(out / "t" / "runs.csv")] == ["true", "true"]
    path.write_text(path.read_text() + "success: [max_abs_position_error < 0.05]\n")
    second = run_sweep(load_sweep(path), out, workers=1, report=write_sweep_report)  # no --force
    assert (second.executed, second.cached) == (0, 2) and first.runs.code_id == second.runs.code_id
    errors = [r.metrics["max_abs_position_error"] for r in second.runs]
    assert errors[0] < 0.05 < errors[1]  # the start 0.1 m off never gets within 5 cm... at the start
    assert [r["success"] for r in read_csv(out / "t" / "runs.csv")] == ["true", "false"]
    assert [r.success for r in second.runs] == [True, False]
    report = (out / "t" / "report.md").read_text()
    assert (
        "Success = the run completed and max_abs_position_error < 0.05 (the sweep file's success rule)"
        in report.replace("\\", "")
    )
    record = json.loads((out / "t" / "sweep.json").read_text())
    assert record["success"] == ["max_abs_position_error < 0.05"]
    assert record["cpu"] == cpu_model() and "mujoco" in record["versions"]
    summary = read_csv(out / "t" / "summary.csv")
    assert [r["successes"] for r in summary] == ["1", "0"]
