"""The coverage table of a calibration sweep (mpc_push.experiments.coverage)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mpc_push.experiments.coverage import WILSON_Z, coverage_rows, main, wilson, write_coverage


@pytest.mark.parametrize(("k", "n"), [(0, 7), (3, 11), (61, 64), (128, 128), (1, 1)])
def test_wilson_interval_holds_the_share_and_matches_its_closed_form(k: int, n: int) -> None:
    lo, hi = wilson(k, n)
    p = k / n
    assert 0.0 <= lo <= p <= hi <= 1.0
    z2 = WILSON_Z**2
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    assert (lo + hi) / 2 == pytest.approx(centre, abs=1e-12) or lo == 0.0 or hi == 1.0
    if k == n:  # all covered: the lower end is n / (n + z^2)
        assert lo == pytest.approx(n / (n + z2), rel=1e-12)
    assert all(math.isnan(v) for v in wilson(0, 0))


def _rows(rng: np.random.Generator, n: int) -> list[dict[str, str]]:
    out = []
    for i in range(n):
        z = float(rng.normal(0.0, 1.3))
        sep = float(rng.choice([0.0, 0.0, 0.02]))
        out.append(
            {
                "plant.params.mo": repr(float(rng.choice([0.3, 0.9, 2.2, 4.1]))),
                "controller": "a" if i % 2 else "b",
                "error": "" if i % 17 else "not run (worker process died)",
                "separation_time": repr(sep) if i % 17 else "",
                "est_mass_z_final": repr(z),
                "est_mass_covered": "1.0" if abs(z) <= 1.96 else "0.0",
                "est_alarm_before_separation": ("1.0" if i % 3 == 0 else "0.0") if sep > 0 else "",
            }
        )
    return out


@pytest.mark.parametrize("seed", [4, 9, 31])
def test_rows_count_what_ran_per_controller_and_mass_bin(seed: int) -> None:
    runs = _rows(np.random.default_rng(seed), 90)
    rows = coverage_rows(runs, bins=2)
    ran = [r for r in runs if not r["error"]]
    for name in ("a", "b"):
        mine = [r for r in ran if r["controller"] == name]
        whole = next(r for r in rows if r.controller == name and r.bin == "all")
        assert whole.runs == len(mine)
        assert whole.covered == sum(r["est_mass_covered"] == "1.0" for r in mine)
        sep = [r for r in mine if float(r["separation_time"]) > 0]
        assert whole.separated == len(sep) and whole.warned_first + whole.silent == len(sep)
        zs = sorted(abs(float(r["est_mass_z_final"])) for r in mine)
        assert whole.z_max == zs[-1] and whole.z_median == pytest.approx(float(np.median(zs)))
        parts = [r for r in rows if r.controller == name and r.bin != "all"]
        assert len(parts) == 2 and sum(p.runs for p in parts) == whole.runs


def test_write_coverage_and_its_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    runs = _rows(np.random.default_rng(2), 40)
    with open(tmp_path / "runs.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(runs[0]))
        w.writeheader()
        w.writerows(runs)
    md, js = write_coverage(tmp_path)
    table = json.loads(js.read_text())
    assert {r["controller"] for r in table} == {"a", "b"}
    assert md.read_text().count("\n| a |") + md.read_text().count("\n| b |") == len(table)
    assert main([str(tmp_path)]) == 0 and "wrote" in capsys.readouterr().out
    assert main([str(tmp_path / "nowhere")]) == 2
    assert "no runs.csv" in capsys.readouterr().err
    assert main([]) == 2
