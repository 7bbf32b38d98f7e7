"""``mpc-push sweep-diff A B``: two folders of one sweep, compared result cell by result cell.

Each cell is identical (the same text in runs.csv: the same double), within the
metric's registry tolerance, or beyond it; timing metrics are not compared.
Exit 0: nothing beyond; 1: something beyond; 2: bad input, one line naming the
path (and the line and column).  Most cases run on small hand-made folders; the
slow ones on two runs of a real tiny sweep.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import re
import shutil
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from mpc_push_cli.main import main

from mpc_push.experiments.sweep import load_sweep, run_sweep
from mpc_push.experiments.sweep_diff import (
    BEYOND,
    IDENTICAL,
    WITHIN,
    cell_tolerance,
    diff_sweeps,
    format_diff,
)
from mpc_push.metrics.registry import DEFAULT_TOLERANCE, spec

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "configs" / "paper_nominal.yaml"

# ---------------------------------------------------------------------------
# Hand-made sweep folders: sweep.json and runs.csv as mpc-push sweep writes them
# ---------------------------------------------------------------------------

HEADER = [
    "initial.position_error",
    "controller",
    "seed",
    "run_id",
    "status",
    "success",
    "error",
    "controller.iteration_cap_steps",
    "controller.osqp_run_time_us_p50",
    "max_abs_tau",
    "max_gap",
    "separation_time",
    "wall_time",
]


def run_id(i: int) -> str:
    return hashlib.sha256(f"run {i}".encode()).hexdigest()


ROWS = [
    [
        "0.0",
        "paper-actual",
        "0",
        run_id(0),
        "ok",
        "true",
        "",
        "",
        "",
        "6.3676634724787995",
        "0.0",
        "0.0",
        "0.31",
    ],
    [
        "0.0",
        "mpc",
        "0",
        run_id(1),
        "ok",
        "true",
        "",
        "50.0",
        "33.1",
        "6.3676634724787995",
        "0.0",
        "0.0",
        "0.52",
    ],
    ["0.07", "paper-actual", "0", run_id(2), "ok", "false", "", "", "", "7.25", "0.0012", "0.004", "0.3"],
    ["0.07", "mpc", "0", run_id(3), "ok", "true", "", "0.0", "35.2", "8.125", "0.0", "0.0", "0.5"],
]


def make_folder(
    root: Path,
    rows: list[list[str]] = ROWS,
    header: list[str] = HEADER,
    **record: Any,
) -> Path:
    folder = root / "t"
    folder.mkdir(parents=True)
    doc = {
        "name": "t",
        "fingerprint": "f" * 64,
        "runs": len(rows),
        "success": None,
        "code": {"code_id": "c1"},
    }
    (folder / "sweep.json").write_text(json.dumps({**doc, **record}))
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows([header, *rows])
    (folder / "runs.csv").write_text(buf.getvalue())
    return folder


def changed(row: int, column: str, text: str) -> list[list[str]]:
    rows = [list(r) for r in ROWS]
    rows[row][HEADER.index(column)] = text
    return rows


def sweep_diff(*args: str) -> Any:
    return CliRunner().invoke(main, ["sweep-diff", *args], catch_exceptions=False)


@pytest.fixture
def here(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Work in ``tmp_path``, so the folders are ``a/t`` and ``b/t`` in the messages."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


TAU = 6.3676634724787995
CELLS = [
    # (row, column, B's text, class): A's text is ROWS'
    (1, "max_abs_tau", repr(TAU), IDENTICAL),
    (1, "max_abs_tau", repr(TAU * (1 + 3.7e-7)), WITHIN),  # rel 1e-6
    (1, "max_abs_tau", repr(TAU * (1 + 2.3e-6)), BEYOND),
    (1, "max_gap", "4e-10", WITHIN),  # 0 -> 4e-10: within abs 1e-9
    (1, "max_gap", "3.1e-09", BEYOND),
    (2, "max_gap", "", BEYOND),  # a value against n/a
    (0, "max_gap", "-0.0", WITHIN),  # the same value, other text
    (1, "controller.iteration_cap_steps", "51.0", BEYOND),  # a count off by one
    (0, "controller.iteration_cap_steps", "0.0", BEYOND),  # n/a (a paper run) against a count
    (3, "status", "error", BEYOND),
    (2, "success", "true", BEYOND),
]


@pytest.mark.parametrize(("row", "column", "text", "kind"), CELLS)
def test_each_cell_is_identical_within_or_beyond_its_registry_tolerance(
    here: Path, row: int, column: str, text: str, kind: str
) -> None:
    a, b = make_folder(here / "a"), make_folder(here / "b", changed(row, column, text))
    diff = diff_sweeps(a, b)
    compared = len(ROWS) * (len(HEADER) - 7 - 2 + 2)  # metrics less two timing ones, status and success
    assert sum(diff.cells.values()) == compared
    assert diff.cells[kind] == (compared if kind == IDENTICAL else 1)
    assert diff.exit_code == (1 if kind == BEYOND else 0)
    assert diff.skipped == ("controller.osqp_run_time_us_p50", "wall_time")
    res = sweep_diff("a/t", "b/t")
    assert res.exit_code == diff.exit_code, res.output
    if kind == IDENTICAL:
        assert "largest differences" not in res.output
        return
    cell = diff.largest[0]
    assert (cell.line, cell.controller, cell.metric, cell.kind) == (row + 2, ROWS[row][1], column, kind)
    assert f"{ROWS[row][1]}, line {row + 2}, run {run_id(row)[:10]}" in res.output
    assert f"      {column}: " in res.output
    label = {WITHIN: "within tolerance", BEYOND: "beyond tolerance"}[kind]
    assert re.search(rf"^  {label} +1$", res.output, re.M), res.output


def test_timing_metrics_are_never_compared(here: Path) -> None:
    rows = changed(1, "wall_time", "97.0")
    rows[3][HEADER.index("controller.osqp_run_time_us_p50")] = ""
    diff = diff_sweeps(make_folder(here / "a"), make_folder(here / "b", rows))
    assert diff.cells[WITHIN] == diff.cells[BEYOND] == 0 and diff.exit_code == 0
    assert "wall_time" not in diff.columns and sweep_diff("a/t", "b/t").exit_code == 0


def test_the_largest_differences_come_beyond_first_then_by_relative_size(here: Path) -> None:
    rows = changed(1, "max_abs_tau", repr(TAU * (1 + 4e-7)))  # within, rel 4e-7
    rows[3][HEADER.index("max_abs_tau")] = repr(8.125 * (1 + 3e-5))  # beyond, rel 3e-5
    rows[2][HEADER.index("max_gap")] = repr(0.0012 * (1 + 0.25))  # beyond, rel 0.25
    rows[0][HEADER.index("max_gap")] = "5e-10"  # within, rel inf (from 0)
    diff = diff_sweeps(make_folder(here / "a"), make_folder(here / "b", rows), top=3)
    assert [(c.kind, c.line, c.metric) for c in diff.largest] == [
        (BEYOND, 4, "max_gap"),
        (BEYOND, 5, "max_abs_tau"),
        (WITHIN, 2, "max_gap"),
    ]
    assert diff.largest[0].rel == pytest.approx(0.25) and diff.columns["max_gap"].beyond == 1
    assert (
        diff.largest[1].at_cap is False
        and diff_sweeps(here / "a" / "t", here / "b" / "t", top=0).largest == []
    )


def test_a_run_at_the_iteration_cap_is_marked(here: Path) -> None:
    diff = diff_sweeps(make_folder(here / "a"), make_folder(here / "b", changed(1, "max_gap", "0.5")))
    assert diff.largest[0].at_cap and diff.cap_runs == {"a": (2, 1), "b": (2, 1)}
    text = "\n".join(format_diff(diff))
    assert "(at cap)" in text and "runs with a solve at the QP iteration cap: A 1 of 2, B 1 of 2" in text


def test_a_metric_on_one_side_only_is_named_and_its_values_are_beyond(here: Path) -> None:
    header = [*HEADER, "slip_time"]
    rows = [[*r, v] for r, v in zip(ROWS, ["0.0", "0.0", "", "0.0"], strict=True)]
    diff = diff_sweeps(make_folder(here / "a"), make_folder(here / "b", rows, header))
    assert diff.only_b == ("slip_time",) and diff.only_a == ()
    assert diff.columns["slip_time"].beyond == 3 and diff.columns["slip_time"].identical == 1
    res = sweep_diff("a/t", "b/t")
    assert res.exit_code == 1 and "metrics only in B: slip_time" in res.output


def test_success_counts_per_controller_on_both_sides(here: Path) -> None:
    diff = diff_sweeps(make_folder(here / "a"), make_folder(here / "b", changed(2, "success", "true")))
    assert diff.success == {"paper-actual": (2, 1, 2), "mpc": (2, 2, 2)}
    lines = format_diff(diff)
    assert next(s for s in lines if s.startswith("  paper-actual")).split() == [
        "paper-actual",
        "1",
        "2",
        "2",
        "differs",
    ]
    assert next(s for s in lines if s.startswith("  mpc")).split() == ["mpc", "2", "2", "2"]


def test_other_success_rules_leave_the_success_column_out(here: Path) -> None:
    a = make_folder(here / "a")
    b = make_folder(here / "b", changed(2, "success", "true"), success=["max_gap <= 0.01"])
    diff = diff_sweeps(a, b)
    assert not diff.success_compared and "success" not in diff.columns and diff.exit_code == 0
    assert "success rules differ" in "\n".join(format_diff(diff))


def test_the_summary_fits_80_columns(here: Path) -> None:
    """Long controller and metric names, values in full precision: every line but the folders'."""
    header = [*HEADER, "controller.raw_violation_first_max_N", "max_abs_interaction_force_error_steady"]
    names = {"paper-actual": "paper-actual-estimated-mass-x", "mpc": "mpc-adaptive-robust-daqp"}

    def rows(scale: float) -> list[list[str]]:
        return [
            [
                *r[:1],
                names[r[1]],
                *r[2:],
                repr(0.1234567890123456 * (i + scale)),
                repr(1.2345678901234567e-5 * scale),
            ]
            for i, r in enumerate(ROWS)
        ]

    make_folder(here / "a", rows(1.0), header)
    make_folder(here / "b", rows(1.3), header)
    diff = diff_sweeps(Path("a/t"), Path("b/t"), top=12)
    lines = format_diff(diff)
    assert len(diff.largest) == 8 and diff.beyond == 8
    assert lines[:2] == ["A  a/t", "B  b/t"]
    assert all(len(line) <= 80 for line in lines[2:]), [s for s in lines if len(s) > 80]


def test_json_output_has_every_count_and_the_same_exit_code(here: Path) -> None:
    make_folder(here / "a")
    make_folder(here / "b", changed(3, "max_abs_tau", "8.5"))
    res = sweep_diff("a/t", "b/t", "--json")
    assert res.exit_code == 1
    doc = json.loads(res.stdout)
    assert doc["cells"] == {IDENTICAL: 23, WITHIN: 0, BEYOND: 1} and doc["exit_code"] == 1
    assert doc["columns"]["max_abs_tau"]["beyond"] == 1
    assert doc["columns"]["max_abs_tau"]["max_rel"] == pytest.approx(0.375 / 8.125)
    assert doc["largest"][0] | {"rel": None} == {
        "line": 5,
        "run_id": run_id(3),
        "controller": "mpc",
        "metric": "max_abs_tau",
        "a": "8.125",
        "b": "8.5",
        "class": BEYOND,
        "rel": None,
        "at_cap": False,
    }
    assert doc["success"]["mpc"] == {"runs": 2, "a": 2, "b": 2}
    assert doc["skipped_timing"] == ["controller.osqp_run_time_us_p50", "wall_time"]
    assert sweep_diff("a/t", "a/t", "--json").exit_code == 0


def test_the_tolerance_is_the_registrys_and_chosen_in_one_place() -> None:
    assert cell_tolerance("max_gap") == spec("max_gap").golden_tolerance
    assert (
        cell_tolerance("controller.iteration_cap_steps") == spec("controller.iteration_cap_steps").tolerance
    )
    assert cell_tolerance("wall_time") is None and cell_tolerance("controller.step_time_us_p99") is None
    assert cell_tolerance("a_metric_of_other_code") == DEFAULT_TOLERANCE


# ---------------------------------------------------------------------------
# Bad input: one line naming the path, exit 2
# ---------------------------------------------------------------------------


def _write(path: str, text: str) -> Any:
    def apply(b: Path) -> None:
        (b / path).write_text(text)

    return apply


def _remove(path: str) -> Any:
    return lambda b: (b / path).unlink()


def _rows(rows: list[list[str]], header: list[str] = HEADER) -> Any:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows([header, *rows])
    return _write("runs.csv", buf.getvalue())


BAD = [
    ("missing", None, "b/x: no such folder"),
    ("a file", lambda b: None, "b/t/sweep.json: not a folder"),
    ("no sweep.json", _remove("sweep.json"), "b/t: not a sweep folder (no sweep.json)"),
    ("no runs.csv", _remove("runs.csv"), "b/t: no runs.csv"),
    ("sweep.json not JSON", _write("sweep.json", '{\n  "name": \n'), "b/t/sweep.json:3: not JSON"),
    ("sweep.json a list", _write("sweep.json", "[1, 2]"), "b/t/sweep.json: not a JSON object"),
    (
        "no fingerprint",
        _write("sweep.json", '{"name": "t", "runs": 4}'),
        "b/t/sweep.json fingerprint: missing",
    ),
    (
        "other definition",
        _write("sweep.json", json.dumps({"name": "t", "fingerprint": "e" * 64, "runs": 4})),
        "",
    ),
    ("empty runs.csv", _write("runs.csv", ""), "b/t/runs.csv:1: empty"),
    (
        "no run_id column",
        _rows([], [h for h in HEADER if h != "run_id"]),
        "b/t/runs.csv:1 run_id: no such column",
    ),
    ("a column twice", _rows([], [*HEADER, "max_gap"]), "b/t/runs.csv:1 max_gap: column twice"),
    (
        "a short row",
        _rows([*ROWS[:2], ROWS[2][:-1], ROWS[3]]),
        "b/t/runs.csv:4: 12 fields, the header has 13",
    ),
    (
        "not a number",
        _rows(changed(2, "max_gap", "12 mm")),
        "b/t/runs.csv:4 max_gap: '12 mm' is not a number",
    ),
    ("runs in another order", _rows([ROWS[1], ROWS[0], *ROWS[2:]]), "b/t/runs.csv:2 run_id: "),
    ("a run missing", _rows(ROWS[:3]), "b/t/runs.csv: 3 runs, a/t/runs.csv lists more"),
    ("a run more", _rows([*ROWS, ROWS[3]]), "a/t/runs.csv: 4 runs, b/t/runs.csv lists more"),
]


@pytest.mark.parametrize(("what", "damage", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_input_is_one_line_naming_the_path_and_exit_2(
    here: Path, what: str, damage: Any, message: str
) -> None:
    make_folder(here / "a")
    b = make_folder(here / "b")
    target = "b/x" if damage is None else "b/t"
    if what == "a file":
        target = "b/t/sweep.json"
    elif damage is not None:
        damage(b)
    res = sweep_diff("a/t", target)
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.output, res.output
    if what == "other definition":
        assert (
            "a/t and b/t are different sweeps: sweep 't' (4 runs, definition ffffffffffff) against "
            in lines[0]
        )
    else:
        assert message in lines[0], lines[0]
    assert sweep_diff("a/x", "a/t").output.strip() == "Error: a/x: no such folder"


def test_a_runs_csv_of_another_length_than_its_sweep_json_is_refused(here: Path) -> None:
    make_folder(here / "a", runs=5)
    make_folder(here / "b", runs=5)
    res = sweep_diff("a/t", "b/t")
    assert res.exit_code == 2 and "a/t/runs.csv: 4 runs, its sweep.json says 5" in res.output


# ---------------------------------------------------------------------------
# Two runs of one real tiny sweep
# ---------------------------------------------------------------------------

TINY = f"""\
name: tiny
base: {NOMINAL}
controllers: [paper-actual, mpc]
overrides: [duration=0.05, controllers.mpc.solver.max_iter=13]
axes:
  - key: initial.position_error
    values: [0.0, 0.07]
"""


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """The tiny sweep from the command line (a worker process), again in a thread of this
    process, and a sweep of another definition."""
    root = tmp_path_factory.mktemp("two_runs")
    path = root / "tiny.yaml"
    path.write_text(TINY)
    res = CliRunner().invoke(main, ["sweep", str(path), "--out", str(root / "a"), "--workers", "1"])
    assert res.exit_code == 0, res.output
    with ThreadPoolExecutor(1) as pool:
        run_sweep(load_sweep(path), root / "b", executor=pool)
        other = root / "other.yaml"
        other.write_text(TINY.replace("[0.0, 0.07]", "[0.0]"))
        run_sweep(load_sweep(other), root / "c", executor=pool)
    return root / "a" / "tiny", root / "b" / "tiny", root / "c" / "tiny"


def rewrite_cell(folder: Path, controller: str, metric: str, factor: float) -> int:
    """Multiply ``metric`` of the first run of ``controller`` by ``factor``; its line in runs.csv."""
    rows = list(csv.reader(io.StringIO((folder / "runs.csv").read_text())))
    i = next(k for k, r in enumerate(rows) if r[rows[0].index("controller")] == controller)
    j = rows[0].index(metric)
    rows[i][j] = repr(float(rows[i][j]) * factor)
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    (folder / "runs.csv").write_text(buf.getvalue())
    return i + 1


@pytest.mark.slow
def test_two_runs_of_one_sweep_on_one_machine_are_identical(two_runs: tuple[Path, Path, Path]) -> None:
    a, b, _ = two_runs
    res = sweep_diff(str(a), str(b))
    assert res.exit_code == 0, res.output
    diff = diff_sweeps(a, b)
    assert diff.cells[WITHIN] == diff.cells[BEYOND] == 0 and diff.cells[IDENTICAL] > 100
    assert diff.cap_runs == {"a": (2, 2), "b": (2, 2)}  # the MPC at max_iter 13: every run at the cap
    assert "wall_time" in diff.skipped and "controller.step_time_us_p50" in diff.skipped
    assert re.search(r"^  beyond tolerance +0$", res.output, re.M)
    assert "result: nothing beyond tolerance (exit 0)" in res.output


@pytest.mark.slow
@pytest.mark.parametrize(("factor", "kind"), [(1 + 4.1e-5, BEYOND), (1 - 2.9e-7, WITHIN)])
def test_a_doctored_runs_csv_is_found_cell_by_cell(
    two_runs: tuple[Path, Path, Path], tmp_path: Path, factor: float, kind: str
) -> None:
    a, b, _ = two_runs
    doctored = tmp_path / "tiny"
    shutil.copytree(b, doctored)
    line = rewrite_cell(doctored, "mpc", "max_abs_tau", factor)
    res = sweep_diff(str(a), str(doctored))
    diff = diff_sweeps(a, doctored)
    assert diff.cells[kind] == 1 and diff.cells[WITHIN if kind == BEYOND else BEYOND] == 0
    assert res.exit_code == (1 if kind == BEYOND else 0), res.output
    assert f"mpc, line {line}, run " in res.output and "      max_abs_tau: " in res.output
    assert "(at cap)" in res.output


@pytest.mark.slow
def test_two_different_sweeps_are_refused_in_one_line(two_runs: tuple[Path, Path, Path]) -> None:
    a, _, c = two_runs
    res = sweep_diff(str(a), str(c))
    assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1
    assert (
        "are different sweeps: sweep 'tiny' (4 runs" in res.output
        and "against sweep 'tiny' (2 runs" in res.output
    )
