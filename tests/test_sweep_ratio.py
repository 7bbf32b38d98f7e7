"""The sweep's per-bin ratio: metric(controller) / metric(baseline), paired by (point, seed).

Random tables attack the promises: the pairing does not depend on the run
order, a median is over the pairs that kept contact only, a pair where
either run lost contact is counted apart, a pair without a ratio is
counted as missing; the run-table path and the runs.csv path agree; the
sweep file's ``report`` block is validated like the rest of the file.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mpc_push.errors import ConfigError
from mpc_push.experiments.sweep import load_sweep, run_sweep
from mpc_push.experiments.sweep_ratio import (
    RatioTable,
    lost_contact,
    paired_ratios,
    ratio_from_runs_csv,
)

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "configs" / "paper_nominal.yaml"
COMMITTED = ROOT / "results" / "sweeps" / "mass_mismatch" / "runs.csv"


def _runs(
    rng: np.random.Generator, n_controllers: int = 3, n_bins: int = 4, per_bin: int = 6
) -> dict[str, Any]:
    """Random runs: every controller on every (bin, pair); random values, losses, errors."""
    rows = [
        (c, b * per_bin + p, b) for b in range(n_bins) for p in range(per_bin) for c in range(n_controllers)
    ]
    controller, pair, bins = (np.array(x) for x in zip(*rows, strict=True))
    n = len(rows)
    return {
        "controller": controller,
        "pair": pair,
        "bin": bins,
        "value": rng.lognormal(0.0, 0.5, n),
        "completed": rng.random(n) > 0.1,
        "lost": rng.random(n) < 0.25,
    }


def _table(runs: dict[str, Any], n_controllers: int = 3, n_bins: int = 4, baseline: str = "c0") -> RatioTable:
    return paired_ratios(
        **runs,
        controllers=[f"c{i}" for i in range(n_controllers)],
        bins=[0.25 * 2**k for k in range(n_bins)],
        metric="peak_squeeze",
        baseline=baseline,
        by="plant.params.mo",
    )


def _by_hand(runs: dict[str, Any], controller: int, bin: int) -> tuple[list[float], list[float], int]:
    """(held ratios, lost ratios, missing) of one controller and bin, pair by pair (the definition)."""
    of = {(int(c), int(p)): i for i, (c, p) in enumerate(zip(runs["controller"], runs["pair"], strict=True))}
    pairs = {int(p) for p, b in zip(runs["pair"], runs["bin"], strict=True) if b == bin}
    held, lost, missing = [], [], 0
    for p in sorted(pairs):
        r, b = of.get((controller, p)), of.get((0, p))
        if r is None and b is None:
            continue
        if r is None or b is None or not (runs["completed"][r] and runs["completed"][b]):
            missing += 1
            continue
        if not (math.isfinite(runs["value"][r]) and math.isfinite(runs["value"][b])) or runs["value"][b] == 0:
            missing += 1
            continue
        ratio = runs["value"][r] / runs["value"][b]
        (lost if runs["lost"][r] or runs["lost"][b] else held).append(ratio)
    return held, lost, missing


def _median(xs: list[float]) -> float:
    return float(np.median(xs)) if xs else math.nan


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_each_cell_is_the_pairwise_definition_whatever_the_run_order(seed: int) -> None:
    rng = np.random.default_rng(seed)
    runs = _runs(rng)
    drop = rng.random(len(runs["pair"])) < 0.1  # missing runs, of the baseline too
    runs = {k: v[~drop] for k, v in runs.items()}
    order = rng.permutation(len(runs["pair"]))
    shuffled = {k: v[order] for k, v in runs.items()}
    a, b = _table(runs), _table(shuffled)
    assert a == b
    for ci in (1, 2):
        for j, bv in enumerate(a.bins):
            held, lost, missing = _by_hand(runs, ci, j)
            cell = a.cell(f"c{ci}", bv)
            assert (cell.held, cell.lost, cell.missing) == (len(held), len(lost), missing)
            assert _same(cell.held_median, _median(held)) and _same(cell.lost_median, _median(lost))
        total = a.cell(f"c{ci}", "all")
        assert total.held == sum(a.cell(f"c{ci}", bv).held for bv in a.bins)
        assert total.lost + total.missing == sum(
            a.cell(f"c{ci}", bv).lost + a.cell(f"c{ci}", bv).missing for bv in a.bins
        )


def test_a_bin_where_every_pair_lost_contact_has_no_held_median() -> None:
    rng = np.random.default_rng(21)
    runs = _runs(rng)
    runs["completed"][:] = True
    runs["lost"] = (runs["bin"] == 2) & (runs["controller"] == 0)  # the baseline lets go in bin 2
    t = _table(runs)
    cell = t.cell("c1", t.bins[2])
    assert cell.held == 0 and math.isnan(cell.held_median) and cell.lost == 6 and cell.missing == 0
    assert "n/a (0); lost 6:" in t.text()
    assert all(t.cell("c1", b).lost == 0 for i, b in enumerate(t.bins) if i != 2)


@pytest.mark.parametrize(
    ("change", "held", "missing"),
    [
        ("candidate value nan", 5, 1),
        ("baseline value 0", 5, 1),
        ("baseline value inf", 5, 1),
        ("candidate error", 5, 1),
        ("baseline error", 5, 1),
        ("candidate run absent", 5, 1),
        ("baseline run absent", 5, 1),
    ],
)
def test_a_pair_without_a_ratio_is_missing_never_averaged(change: str, held: int, missing: int) -> None:
    rng = np.random.default_rng(5)
    runs = _runs(rng, n_controllers=2, n_bins=1, per_bin=6)
    runs["completed"][:] = True
    runs["lost"][:] = False
    cand = int(np.flatnonzero(runs["controller"] == 1)[3])
    base = int(np.flatnonzero((runs["controller"] == 0) & (runs["pair"] == runs["pair"][cand]))[0])
    keep = np.ones(len(runs["pair"]), dtype=bool)
    if change == "candidate value nan":
        runs["value"][cand] = math.nan
    elif change == "baseline value 0":
        runs["value"][base] = 0.0
    elif change == "baseline value inf":
        runs["value"][base] = math.inf
    elif change == "candidate error":
        runs["completed"][cand] = False
    elif change == "baseline error":
        runs["completed"][base] = False
    elif change == "candidate run absent":
        keep[cand] = False
    else:
        keep[base] = False
    runs = {k: v[keep] for k, v in runs.items()}
    cell = _table(runs, n_controllers=2, n_bins=1).cell("c1", 0.25)
    assert (cell.held, cell.lost, cell.missing) == (held, 0, missing)
    assert math.isfinite(cell.held_median)


def test_bad_pairings_are_refused() -> None:
    rng = np.random.default_rng(3)
    runs = _runs(rng, n_controllers=2)
    with pytest.raises(ValueError, match="baseline 'nope' is not among the controllers"):
        _table(runs, n_controllers=2, baseline="nope")
    runs["pair"][runs["controller"] == 1] = 0  # every run of c1 on one point and seed
    with pytest.raises(ValueError, match="controller 'c1' has two runs of one grid point and seed"):
        _table(runs, n_controllers=2)


@pytest.mark.parametrize(
    ("separation", "dropped", "lost"),
    [
        (0.0, 0.0, False),
        (0.0, math.nan, False),  # drop not measured (no grip)
        (1e-4, 0.0, True),
        (math.nan, 0.0, True),  # a failed log: not known to have kept contact
        (0.0, 1.0, True),
    ],
)
def test_lost_contact_table(separation: float, dropped: float, lost: bool) -> None:
    assert bool(lost_contact(np.array([separation]), np.array([dropped]))[0]) is lost


# ---------------------------------------------------------------------------
# runs.csv
# ---------------------------------------------------------------------------


HEADER = ["plant.params.mo", "initial.position_error", "controller", "seed", "run_id", "status"]
HEADER += ["success", "error", "dropped", "peak_squeeze", "separation_time"]


def _write_runs_csv(path: Path, runs: dict[str, Any], seeds: int = 2) -> None:
    """The runs as a sweep's runs.csv: axes (mo, start), controller, seed, status, metrics."""
    keys = ("controller", "pair", "bin", "value", "completed", "lost")
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(HEADER)
        for c, p, b, v, ok, lost in zip(*(runs[k] for k in keys), strict=True):
            start = (p // seeds) % 3 * 0.15 - 0.15
            value = repr(float(v)) if math.isfinite(v) else ""
            axes = [repr(0.25 * 2 ** int(b)), repr(start), f"c{c}", p % seeds, "x", "ok" if ok else "error"]
            error = "" if ok else "not run (worker process died)"
            w.writerow([*axes, "", error, "0.0", value, "0.01" if lost else "0.0"])


@pytest.mark.parametrize("seed", range(3))
def test_runs_csv_gives_the_same_table_as_the_arrays(tmp_path: Path, seed: int) -> None:
    rng = np.random.default_rng(50 + seed)
    runs = _runs(rng, per_bin=6)  # pairs 0..5 per bin: 3 starts x 2 seeds
    runs["value"][rng.random(len(runs["value"])) < 0.05] = math.nan
    order = rng.permutation(len(runs["pair"]))
    _write_runs_csv(tmp_path / "runs.csv", {k: v[order] for k, v in runs.items()})
    from_csv = ratio_from_runs_csv(
        tmp_path / "runs.csv", metric="peak_squeeze", baseline="c0", by="plant.params.mo"
    )
    arrays = _table(runs)
    assert from_csv.bins == arrays.bins  # numeric bins sorted, whatever the row order
    for c in arrays.controllers:
        for b in (*arrays.bins, "all"):
            x, y = from_csv.cell(c, b), arrays.cell(c, b)
            assert (x.held, x.lost, x.missing) == (y.held, y.lost, y.missing)
            assert _same(x.held_median, y.held_median) and _same(x.lost_median, y.lost_median)


@pytest.mark.parametrize(
    ("by", "metric", "baseline", "message"),
    [
        (
            "plant.params.m0",
            "peak_squeeze",
            "c0",
            "no column 'plant.params.m0'; the axes are plant.params.mo",
        ),
        ("run_id", "peak_squeeze", "c0", "'run_id' is not an axis column"),
        ("plant.params.mo", "max_gap", "c0", "no column 'max_gap'"),
        ("plant.params.mo", "peak_squeeze", "paper-actual", "no run of the baseline 'paper-actual'"),
    ],
)
def test_a_runs_csv_that_cannot_give_the_ratio_is_named(
    tmp_path: Path, by: str, metric: str, baseline: str, message: str
) -> None:
    _write_runs_csv(tmp_path / "runs.csv", _runs(np.random.default_rng(1)))
    with pytest.raises(ConfigError, match="runs.csv: " + message.replace("(", r"\(").replace(")", r"\)")):
        ratio_from_runs_csv(tmp_path / "runs.csv", metric=metric, baseline=baseline, by=by)


def test_the_committed_mass_sweep_per_mass_bin() -> None:
    """The committed ratio.csv is what ratio_from_runs_csv computes from the committed runs.csv.

    15 pairs per mass; from 2.52 kg on every pair has a run that lost contact (paper-actual's), so no
    held median exists there, and the adaptive MPC itself never lost contact.
    """
    t = ratio_from_runs_csv(COMMITTED, metric="peak_squeeze", baseline="paper-actual", by="plant.params.mo")
    assert t.bins == (0.25, 0.397, 0.63, 1.0, 1.587, 2.52, 4.0)
    cells = [t.cell("mpc-adaptive", b) for b in t.bins]
    assert all(c.held + c.lost + c.missing == 15 for c in cells)
    assert [c.held for c in cells[5:]] == [0, 0] and not any(c.missing for c in cells)
    with open(COMMITTED.with_name("ratio.csv"), newline="", encoding="utf-8") as fh:
        written = {(r["controller"], r["plant.params.mo"]): r for r in csv.DictReader(fh)}
    for b, c in zip(t.bins, cells, strict=True):
        row = written[("mpc-adaptive", f"{b:g}")]
        assert int(row["held_pairs"]) == c.held and int(row["lost_contact_pairs"]) == c.lost
        if c.held:
            assert float(row["held_median"]) == pytest.approx(c.held_median, rel=1e-12)


# ---------------------------------------------------------------------------
# The sweep file's report block, and the sweep's own table
# ---------------------------------------------------------------------------


def _sweep_file(
    tmp_path: Path,
    report: str,
    controllers: str = "controllers: [paper-desired, paper-actual]\n",
    starts: str = "[0.0, -0.3]",
) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(
        f"name: t\nbase: {NOMINAL}\n{controllers}overrides: [duration=0.05]\n"
        "axes:\n  - key: plant.params.mo\n    values: [1.0, 3.0]\n"
        f"  - key: initial.position_error\n    values: {starts}\n" + report
    )
    return path


RATIO = "report:\n  ratio: {{metric: {metric}, baseline: {baseline}, by: {by}{more}}}\n"


def _ratio(
    metric: str = "peak_squeeze", baseline: str = "paper-actual", by: str = "plant.params.mo", more: str = ""
) -> str:
    return RATIO.format(metric=metric, baseline=baseline, by=by, more=more)


BAD_REPORTS = [
    (
        _ratio(metric="peak_squeze"),
        None,
        r"s.yaml:11 report.ratio.metric: unknown metric 'peak_squeze', did you mean 'peak_squeeze'\?",
    ),
    (
        _ratio(by="plant.params.m0"),
        None,
        r"s.yaml:11 report.ratio.by: 'plant.params.m0' is not a swept key, did you mean 'plant.params.mo'\? "
        r"\(the axes: plant.params.mo, initial.position_error\)",
    ),
    (
        _ratio(baseline="paper-actul"),
        None,
        r"s.yaml:11 report.ratio.baseline: 'paper-actul' is not one of the sweep's controllers, "
        r"did you mean 'paper-actual'\?",
    ),
    (
        _ratio(baseline="mpc-x"),
        "",
        r"s.yaml:10 report.ratio.baseline: no controller named 'mpc-x' in the sweep, did you mean 'mpc'\? "
        r"\(it runs: paper-desired, paper-actual, mpc\)",
    ),
    (
        _ratio(more=", mode: x"),
        None,
        r"s.yaml:11 report.ratio.mode: unknown key; expected one of: metric, baseline, by",
    ),
    ("report:\n  ratios: {}\n", None, r"s.yaml:11 report.ratios: unknown key, did you mean 'ratio'\?"),
]


@pytest.mark.parametrize(("report", "controllers", "message"), BAD_REPORTS)
def test_a_bad_report_block_is_one_line_naming_file_line_and_key(
    tmp_path: Path, report: str, controllers: str | None, message: str
) -> None:
    path = _sweep_file(tmp_path, report, *(() if controllers is None else (controllers,)))
    with pytest.raises(ConfigError, match=message) as err:
        load_sweep(path)
    assert "\n" not in str(err.value)


def test_the_sweep_records_its_ratio_and_agrees_with_its_runs_csv(tmp_path: Path) -> None:
    """The run-table path (sweep.json) and the runs.csv path give one table."""
    from concurrent.futures import ThreadPoolExecutor

    report = "report:\n  ratio: {metric: peak_squeeze, baseline: paper-actual, by: plant.params.mo}\n"
    sweep = load_sweep(_sweep_file(tmp_path, report, starts="[-0.3]"))
    with ThreadPoolExecutor(2) as pool:
        outcome = run_sweep(sweep, tmp_path / "out", executor=pool)
    table = outcome.runs.ratio()
    assert table is not None and table.controllers == ("paper-desired",) and table.bins == (1.0, 3.0)
    recorded = json.loads((tmp_path / "out" / "t" / "sweep.json").read_text())["ratio"]
    assert recorded == table.as_dict()
    again = ratio_from_runs_csv(
        tmp_path / "out" / "t" / "runs.csv",
        metric="peak_squeeze",
        baseline="paper-actual",
        by="plant.params.mo",
    )
    assert again.as_dict() == table.as_dict()
    assert (
        sum(table.cell("paper-desired", b).held + table.cell("paper-desired", b).lost for b in table.bins)
        == 2
    )


@pytest.mark.slow
def test_the_report_shows_the_ratio_table_figure_and_csv(tmp_path: Path) -> None:
    from click.testing import CliRunner
    from mpc_push_cli.main import main

    path = _sweep_file(
        tmp_path, "report:\n  ratio: {metric: peak_squeeze, baseline: paper-actual, by: plant.params.mo}\n"
    )
    res = CliRunner().invoke(main, ["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "1"])
    assert res.exit_code == 0, res.output
    assert "peak_squeeze / paper-actual's, paired by run, per plant.params.mo" in res.output
    folder = tmp_path / "out" / "t"
    md = (folder / "report.md").read_text()
    assert "## peak_squeeze relative to `paper-actual`, per plant.params.mo" in md
    assert "figures/ratio_peak_squeeze_by_plant-params-mo.png" in md
    assert (folder / "figures" / "ratio_peak_squeeze_by_plant-params-mo.png").stat().st_size > 0
    assert "relative to" in (folder / "report.html").read_text()
    rows = list(csv.DictReader((folder / "ratio.csv").open()))
    assert [r["plant.params.mo"] for r in rows] == ["1", "3", "all"]
    assert rows[0]["controller"] == "paper-desired"
    # the block removed: the same runs (no --force), and no ratio.csv of the earlier report left behind
    path.write_text(path.read_text().split("report:")[0])
    res = CliRunner().invoke(main, ["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "1"])
    assert res.exit_code == 0, res.output
    assert "paired by run" not in res.output and not (folder / "ratio.csv").exists()
    assert "ratio" not in json.loads((folder / "sweep.json").read_text())
