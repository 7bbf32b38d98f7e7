"""Benchmark of the headline sweep: wall time, runs per second per worker, per backend.

    python benchmarks/bench_headline.py [--workers 2] [--out results/bench]
                                        [--backends osqp daqp] [--points K]

Runs ``configs/sweeps/mass_mismatch.yaml`` as a user does (``mpc-push sweep``
in a subprocess, a fresh output folder: nothing reused) once per backend:

* ``osqp``: the sweep as shipped.  Its ``runs.csv`` is compared cell by cell
  with the committed ``results/sweeps/mass_mismatch/runs.csv`` (rows matched
  on grid point, controller and seed; timing columns left out): the numbers
  a speed-up must not move.
* ``daqp``: the same sweep with ``solver.backend=daqp`` on every MPC
  controller (overrides in a temporary copy of the sweep file).  Its
  headline numbers (contact share, median peak squeeze per controller) are
  put beside the OSQP run's: what the exact solver changes.

``--points K`` keeps the first ``K`` masses (all starts and seeds) for a quick
look; the table says so.  Per controller: the median and total of the runs'
own ``wall_time`` (the closed loop).  Writes ``<out>/headline_bench.json`` and
``<out>/headline_bench.md``.  Timing is noisy on a shared machine: the load
average before and after is recorded.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "configs" / "sweeps" / "mass_mismatch.yaml"
COMMITTED = ROOT / "results" / "sweeps" / "mass_mismatch" / "runs.csv"
KEYS = ("plant.params.mo", "initial.position_error", "controller", "seed")
#: columns that are timing (or identity) rather than results
TIMING_MARKS = ("_us", "wall", "time_per", "rtf", "real_time")
SKIP = {"run_id", "error", "status"}


def sweep_document(backend: str, points: int | None) -> tuple[dict, list[str]]:
    """The shipped sweep, its base made absolute; with daqp on every MPC controller."""
    doc = yaml.safe_load(SWEEP.read_text())
    doc["base"] = str((SWEEP.parent / doc["base"]).resolve())
    base = yaml.safe_load(Path(doc["base"]).read_text())
    mpcs = [c for c in doc["controllers"] if base["controllers"][c].get("type") == "mpc"]
    doc["name"] = f"{doc['name']}_{backend}"
    if backend == "daqp":
        doc["overrides"] = list(doc.get("overrides", [])) + [
            f"controllers.{c}.solver.backend=daqp" for c in mpcs
        ]
    if points is not None:
        doc["axes"][0]["values"] = doc["axes"][0]["values"][:points]
    return doc, mpcs


def read_runs(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def key_of(row: dict[str, str]) -> tuple[str, ...]:
    return tuple(f"{float(row[k]):.12g}" if k != "controller" else row[k] for k in KEYS)


def is_result_column(name: str) -> bool:
    return name not in SKIP and name not in KEYS and not any(m in name for m in TIMING_MARKS)


def compare(now: list[dict[str, str]], ref: list[dict[str, str]]) -> dict:
    """Cell-by-cell comparison of the result columns of matched rows."""
    ref_by = {key_of(r): r for r in ref}
    cols = [c for c in now[0] if is_result_column(c) and c in ref[0]]
    differ, worst, worst_col, matched = 0, 0.0, "", 0
    for row in now:
        other = ref_by.get(key_of(row))
        if other is None:
            continue
        matched += 1
        for c in cols:
            a, b = row[c], other[c]
            if a == b:
                continue
            try:
                fa, fb = float(a), float(b)
            except ValueError:
                differ += 1
                worst_col = c
                continue
            if math.isnan(fa) and math.isnan(fb):
                continue
            rel = abs(fa - fb) / max(abs(fb), 1e-300)
            if rel > 1e-9:
                differ += 1
            if rel > worst:
                worst, worst_col = rel, c
    return {
        "rows": len(now),
        "matched": matched,
        "columns": len(cols),
        "cells_differing_above_1e-9": differ,
        "max_relative_difference": worst,
        "worst_column": worst_col,
    }


def headline(rows: list[dict[str, str]]) -> dict[str, dict[str, float]]:
    """Per controller: contact share, median peak squeeze, median and total run wall time."""
    out: dict[str, dict[str, float]] = {}
    for c in dict.fromkeys(r["controller"] for r in rows):
        rs = [r for r in rows if r["controller"] == c]
        walls = [float(r["wall_time"]) for r in rs if r["wall_time"]]
        contact = sum(1 for r in rs if r["separation_time"] and float(r["separation_time"]) <= 0.0)
        squeeze = [float(r["peak_squeeze"]) for r in rs if r.get("peak_squeeze")]
        out[c] = {
            "runs": len(rs),
            "not_ok": sum(1 for r in rs if r["status"] != "ok"),
            "errors": sorted({r["error"][:200] for r in rs if r["error"]}),
            "contact_share": contact / len(rs),
            "peak_squeeze_p50": statistics.median(squeeze) if squeeze else math.nan,
            "wall_time_p50_s": statistics.median(walls),
            "wall_time_sum_s": sum(walls),
        }
    return out


def run_one(backend: str, workers: int, points: int | None, tmp: Path) -> dict:
    doc, mpcs = sweep_document(backend, points)
    tmp.mkdir(parents=True, exist_ok=True)
    path = tmp / f"{doc['name']}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = tmp / "out"
    cmd = [sys.executable, "-m", "mpc_push", "sweep", str(path), "--out", str(out), "--workers", str(workers)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{backend}: mpc-push sweep failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    rows = read_runs(out / doc["name"] / "runs.csv")
    return {
        "backend": backend,
        "mpc_controllers": mpcs,
        "runs": len(rows),
        "wall_s": wall,
        "runs_per_s_per_worker": len(rows) / wall / workers,
        "controllers": headline(rows),
        "_rows": rows,
    }


def markdown(doc: dict) -> str:
    env = doc["environment"]
    subset = "" if env["points"] is None else f", first {env['points']} masses only"
    lines = [
        "# Headline sweep benchmark (benchmarks/bench_headline.py)",
        "",
        f"`mpc-push sweep configs/sweeps/mass_mismatch.yaml` in a subprocess, fresh output, "
        f"{env['workers']} workers{subset}; "
        f"load average {env['loadavg_before'][0]:.2f} -> {env['loadavg_after'][0]:.2f}, "
        f"commit {env['git_commit'][:10]}.",
        "",
        "| backend of the MPCs | runs | wall [s] | runs/s/worker | wall / osqp's |",
        "|---|---:|---:|---:|---:|",
    ]
    base = doc["runs"][0]["wall_s"]
    for r in doc["runs"]:
        lines.append(
            f"| {r['backend']} | {r['runs']} | {r['wall_s']:.1f} | {r['runs_per_s_per_worker']:.2f} "
            f"| {r['wall_s'] / base:.2f} |"
        )
    lines += [
        "",
        "Per controller (median / total of the runs' closed-loop wall time; contact = no separation; "
        "squeeze = median over runs of `peak_squeeze`):",
        "",
        "| controller | backend | contact | squeeze p50 [N] | run p50 [s] | runs total [s] |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in doc["runs"]:
        for c, v in r["controllers"].items():
            if r["backend"] != "osqp" and c not in r["mpc_controllers"]:
                continue
            who = r["backend"] if c in r["mpc_controllers"] else "-"
            lines.append(
                f"| {c} | {who} | {v['contact_share']:.0%} | {v['peak_squeeze_p50']:.3f} "
                f"| {v['wall_time_p50_s']:.3f} | {v['wall_time_sum_s']:.1f} |"
            )
    if "committed" in doc and doc["runs"] and doc["runs"][0]["backend"] == "osqp":
        lines += [
            "",
            "Run time per controller against the committed runs.csv (the code it was made with, "
            "see README; median of the runs' closed-loop wall time):",
            "",
            "| controller | committed run p50 [s] | osqp now p50 [s] | now / committed |",
            "|---|---:|---:|---:|",
        ]
        now = doc["runs"][0]["controllers"]
        for c, v in doc["committed"]["controllers"].items():
            if c in now:
                a, b = v["wall_time_p50_s"], now[c]["wall_time_p50_s"]
                lines.append(f"| {c} | {a:.3f} | {b:.3f} | {b / a:.2f} |")
    if "osqp_vs_committed" in doc:
        c = doc["osqp_vs_committed"]
        lines += [
            "",
            f"OSQP run vs the committed `results/sweeps/mass_mismatch/runs.csv`: {c['matched']} of "
            f"{c['rows']} rows matched, {c['columns']} result columns, "
            f"{c['cells_differing_above_1e-9']} cells differ by more than 1e-9 relative "
            f"(largest {c['max_relative_difference']:.1e}"
            f"{', in ' + c['worst_column'] if c['worst_column'] else ''}).",
        ]
    lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    ap.add_argument("--backends", nargs="+", default=["osqp", "daqp"], choices=["osqp", "daqp"])
    ap.add_argument("--points", type=int, default=None, help="first K masses only (a quick look)")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    runs = []
    with tempfile.TemporaryDirectory(prefix="mpc-push-headline-") as tmp:
        for backend in args.backends:
            runs.append(run_one(backend, args.workers, args.points, Path(tmp) / backend))
            print(f"{backend}: {runs[-1]['runs']} runs in {runs[-1]['wall_s']:.1f} s", file=sys.stderr)
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    doc: dict = {
        "runs": [{k: v for k, v in r.items() if not k.startswith("_")} for r in runs],
        "environment": {
            "workers": args.workers,
            "points": args.points,
            "cpu_count": os.cpu_count(),
            "loadavg_before": list(load_before),
            "loadavg_after": list(os.getloadavg()),
            "git_commit": commit,
        },
    }
    osqp_runs = [r for r in runs if r["backend"] == "osqp"]
    if COMMITTED.exists():
        committed = read_runs(COMMITTED)
        # the committed sweep's own run times: the code that made it, on the machine it
        # was regenerated on (docs/benchmarks.md says which), per controller
        doc["committed"] = {"controllers": headline(committed), "runs": len(committed)}
        if osqp_runs:
            doc["osqp_vs_committed"] = compare(osqp_runs[0]["_rows"], committed)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "headline_bench.json").write_text(json.dumps(doc, indent=2) + "\n")
    md = markdown(doc)
    (args.out / "headline_bench.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
