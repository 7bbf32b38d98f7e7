"""Wall time of ``mpc-push compare`` and where it goes (issue 15).  A script.

    python benchmarks/bench_compare.py [--config configs/paper_initial_error.yaml] [--reps 5]
        [--out results/bench/compare_bench.json]

Three measurements, each repeated ``--reps`` times (interleaved) and reported
as the median and the fastest repetition (the least disturbed on a shared
machine):

* **wall**: the whole command, ``mpc-push compare CONFIG --out TMP``, in a
  fresh interpreter (``python -m mpc_push_cli.main``), as a user runs it;
* **import**: ``python -c "import mpc_push_cli.main"`` minus ``python -c pass``
  (what every command pays before it reads its arguments); the modules a
  ``compare`` imports on top (scenario, runner, report, matplotlib) are timed
  in the phase child below;
* **phases**, in one fresh child process, serially (no figure worker): the
  imports of the compare path, matplotlib's import, then per controller the
  simulation (:func:`~mpc_push.sim.simulate`) and its metrics, every
  figure (the per-run ones and the overlay, PNG + SVG), and the rest of the
  report (markdown, HTML, metrics.csv, the controller folders, written to a
  temporary folder).  Their sum is the work; ``wall`` is lower than it by
  what the figure worker overlaps.

The simulated time (duration x controllers) gives the real-time factor
``simulated / wall``.  The load average before and after is recorded; rerun
when the machine is quiet.  Writes the JSON to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "paper_initial_error.yaml"


def _wall(cmd: list[str], cwd: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def phases(config: Path) -> dict[str, float]:
    """One compare's work, phase by phase [s], in this (fresh) process."""
    t0 = time.perf_counter()
    from mpc_push.config.scenario import load_scenario
    from mpc_push.experiments import runner
    from mpc_push.experiments.outputs import atomic_dir
    from mpc_push.metrics.compute import compute_metrics
    from mpc_push.reporting import compare
    from mpc_push.reporting.layout import write_controller_folders

    t1 = time.perf_counter()
    from mpc_push.reporting.figures import pyplot

    pyplot()
    t2 = time.perf_counter()
    out = {"import_compare_path_s": t1 - t0, "import_matplotlib_s": t2 - t1}
    sc = load_scenario(config)
    sim = met = figs = 0.0
    results = []
    for name in sc.controllers:
        a = time.perf_counter()
        plant, ctrl = runner.build_plant(sc), runner.build_controller(sc, name)
        log = runner.simulate_scenario(sc, plant, ctrl)
        b = time.perf_counter()
        metrics = compute_metrics(
            log,
            scale=sc.task_object().scale,
            transient=runner.transient_of(sc),
            grip=runner.grip_of(sc),
            true_mass=sc.plant_params().mo,
        )
        c = time.perf_counter()
        result = runner.RunResult(sc, name, log, metrics)
        compare.render_run_figures(result)
        d = time.perf_counter()
        sim, met, figs = sim + b - a, met + c - b, figs + d - c
        results.append(result)
    with tempfile.TemporaryDirectory() as tmp:
        a = time.perf_counter()
        compare.fig_overlay(results, Path(tmp) / "overlay.png")
        b = time.perf_counter()
        augmented = {r.controller: compare.augment_metrics(r) for r in results}
        cmp = compare.Comparison(sc.name, results, augmented)
        md = compare.markdown(cmp, ["overlay.png"])
        (Path(tmp) / "report.md").write_text(md)
        compare.html_report(cmp, md, Path(tmp))
        compare.tidy_csv(cmp)
        with atomic_dir(Path(tmp) / "out") as folder:
            write_controller_folders(results, folder, None)
        c = time.perf_counter()
    out.update(
        {
            "simulate_s": sim,
            "metrics_s": met,
            "run_figures_s": figs,
            "overlay_figure_s": b - a,
            "report_and_folders_s": c - b,
            "simulated_s": float(sc.duration) * len(sc.controllers),
        }
    )
    return out


def _summary(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "best": min(values)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=CONFIG)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench" / "compare_bench.json")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    config = args.config.resolve()
    if args.child:
        print(json.dumps(phases(config)))
        return
    load_before = os.getloadavg()
    py = sys.executable
    walls, imports, parts = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.reps):
            walls.append(
                _wall([py, "-m", "mpc_push_cli.main", "compare", str(config), "--out", f"{tmp}/r{i}"], ROOT)
            )
            base = _wall([py, "-c", "pass"], ROOT)
            imports.append(_wall([py, "-c", "import mpc_push_cli.main"], ROOT) - base)
            child = subprocess.run(
                [py, __file__, "--child", "--config", str(config)], capture_output=True, text=True, check=True
            )
            parts.append(json.loads(child.stdout))
    phase = {k: _summary([p[k] for p in parts]) for k in parts[0] if k != "simulated_s"}
    simulated = parts[0]["simulated_s"]
    wall = _summary(walls)
    out = {
        "config": str(config.relative_to(ROOT)) if config.is_relative_to(ROOT) else str(config),
        "reps": args.reps,
        "simulated_s": simulated,
        "wall_s": wall,
        "real_time_factor_median": simulated / wall["median"],
        "cli_import_s": _summary(imports),
        "phases_s": phase,
        "phases_sum_median_s": sum(v["median"] for v in phase.values()),
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
    }
    from mpc_push.experiments.outputs import dumps_json, manifest, write_text_atomic

    out["manifest"] = manifest(0)
    write_text_atomic(args.out, dumps_json(out))
    print(f"compare {out['config']}: {simulated:.1f} s simulated")
    rtf = out["real_time_factor_median"]
    print(f"  wall      median {wall['median']:.2f} s  best {wall['best']:.2f} s  (real-time x{rtf:.1f})")
    print(f"  CLI import median {out['cli_import_s']['median']:.2f} s")
    for k, v in phase.items():
        print(f"  {k:24s} median {v['median']:.3f} s  best {v['best']:.3f} s")
    print(f"  load average before {load_before[0]:.2f}, after {out['load_average_after'][0]:.2f}")


if __name__ == "__main__":
    main()
