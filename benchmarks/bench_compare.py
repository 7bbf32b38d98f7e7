"""Wall time of ``mpc-push compare`` before and after a change, and where it goes.  A script.

    python benchmarks/bench_compare.py [--config configs/paper_initial_error.yaml] [--reps 7]
        [--base HEAD | --base DIR] [--after DIR] [--phase-reps 3]
        [--out results/bench/compare_bench.json]

``--base`` is the code before: a git ref (checked out for the run into a
temporary ``git worktree``, removed afterwards) or a folder holding a checkout;
``--after`` the code after (default: this checkout).  Without ``--base`` only
this checkout is measured.  Each code path runs from a folder that puts its
``mpc_push`` and its ``cli/`` (as ``mpc_push_cli``) first on ``PYTHONPATH``.

Measured, for each code path, ``--reps`` times, the paths interleaved (the
order alternates between repetitions, so a drift of the machine's load hits
both alike):

* **wall**: the whole command, ``python -m mpc_push_cli.main compare CONFIG --out TMP``
  in a fresh interpreter, as a user runs it, and the **CPU** seconds (user +
  system) of it and its worker processes (``RUSAGE_CHILDREN``): on a shared
  machine the CPU seconds move less than the wall time;
* **import**: ``python -c "import mpc_push_cli.main"`` minus ``python -c pass``
  (what every command pays before it reads its arguments);
* **phases** (``--phase-reps`` times; 0: skipped), in one fresh child process,
  serially (no figure worker): the imports of the compare path, matplotlib's
  import, then per controller the simulation and its metrics, every figure
  (the per-run ones and the overlay, PNG + SVG), and the rest of the report
  (markdown, HTML, metrics.csv, the controller folders, written to a
  temporary folder).  Their sum is the work; the wall time is lower than it
  by what the figure workers overlap.

Reported: median, p10 and p90 (and the extremes) of each, and the ratio
after / before of the medians.  The simulated time (duration x controllers)
gives the real-time factor ``simulated / wall``.  The load average before and
after is recorded; rerun when the machine is quiet.  Writes the JSON to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "paper_initial_error.yaml"


def phases(config: Path) -> dict[str, float]:
    """One compare's work, phase by phase [s], in this (fresh) process.

    Uses only what a checkout without the figure workers also has
    (``render_run_figures``, ``fig_overlay``), so it runs on both code paths.
    """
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


def summary(values: list[float]) -> dict[str, float]:
    """Median, p10, p90 (inclusive quantiles), min, max, count."""
    qs = statistics.quantiles(values, n=10, method="inclusive") if len(values) > 1 else values * 9
    return {
        "median": statistics.median(values),
        "p10": qs[0],
        "p90": qs[-1],
        "min": min(values),
        "max": max(values),
        "n": len(values),
    }


class CodePath:
    """One version of the code: a folder that puts its ``mpc_push`` and ``mpc_push_cli`` first."""

    def __init__(self, label: str, checkout: Path, scratch: Path) -> None:
        self.label = label
        self.checkout = checkout
        self.path_dir = scratch / f"path-{label}"
        self.path_dir.mkdir()
        (self.path_dir / "mpc_push").symlink_to(checkout / "mpc_push")
        (self.path_dir / "mpc_push_cli").symlink_to(checkout / "cli")
        self.env = {**os.environ, "PYTHONPATH": str(self.path_dir)}
        self.cwd = scratch  # not a checkout: '' on sys.path finds nothing

    def run(self, args: list[str]) -> tuple[float, float]:
        """Wall and CPU seconds (this child and the workers it waited for) of ``python ARGS``."""
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, *args],
            cwd=self.cwd,
            env=self.env,
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        return wall, cpu

    def check(self) -> None:
        """Fail early if the folder does not import this checkout's code."""
        out = subprocess.run(
            [
                sys.executable,
                "-c",
                "import mpc_push, mpc_push_cli.main as m; print(mpc_push.__file__, m.__file__)",
            ],
            cwd=self.cwd,
            env=self.env,
            check=True,
            capture_output=True,
            text=True,
        ).stdout.split()
        for f in out:
            if not Path(f).resolve().is_relative_to(self.checkout.resolve()):
                raise SystemExit(f"{self.label}: imports {f}, not the code in {self.checkout}")


_WHERE = "import mpc_push, mpc_push_cli.main as m; print(mpc_push.__file__, m.__file__)"


def _worktree(ref: str, scratch: Path) -> Path:
    where = scratch / "base-worktree"
    subprocess.run(
        ["git", "worktree", "add", "--detach", str(where), ref], cwd=ROOT, check=True, capture_output=True
    )
    return where


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=CONFIG)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--phase-reps", type=int, default=3)
    ap.add_argument("--base", default=None, help="code before: a git ref or a checkout folder")
    ap.add_argument("--after", type=Path, default=ROOT, help="code after: a checkout folder")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench" / "compare_bench.json")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    config = args.config.resolve()
    if args.child:
        print(json.dumps(phases(config)))
        return
    scratch = Path(tempfile.mkdtemp(prefix="bench-compare-"))
    worktree = None
    try:
        paths = []
        if args.base is not None:
            base = Path(args.base)
            if not base.is_dir():
                base = worktree = _worktree(args.base, scratch)
            paths.append(CodePath("before", base, scratch))
        paths.append(CodePath("after", args.after.resolve(), scratch))
        for p in paths:
            p.check()
        out = measure(paths, config, args.reps, args.phase_reps, scratch, args.base)
    finally:
        if worktree is not None:
            subprocess.run(["git", "worktree", "remove", "--force", str(worktree)], cwd=ROOT, check=False)
        shutil.rmtree(scratch, ignore_errors=True)
    from mpc_push.experiments.outputs import dumps_json, manifest, write_text_atomic

    out["manifest"] = manifest(0)
    write_text_atomic(args.out, dumps_json(out))
    report(out)


def measure(
    paths: list[CodePath], config: Path, reps: int, phase_reps: int, scratch: Path, base: str | None
) -> dict[str, Any]:
    load_before = os.getloadavg()
    walls: dict[str, list[float]] = {p.label: [] for p in paths}
    cpus: dict[str, list[float]] = {p.label: [] for p in paths}
    imports: dict[str, list[float]] = {p.label: [] for p in paths}
    loads = []
    for i in range(reps):
        loads.append(os.getloadavg()[0])
        for p in paths if i % 2 == 0 else paths[::-1]:
            wall, cpu = p.run(
                ["-m", "mpc_push_cli.main", "compare", str(config), "--out", str(scratch / f"out-{p.label}")]
            )
            walls[p.label].append(wall)
            cpus[p.label].append(cpu)
            nothing = p.run(["-c", "pass"])[0]
            imports[p.label].append(p.run(["-c", "import mpc_push_cli.main"])[0] - nothing)
    parts: dict[str, list[dict[str, float]]] = {p.label: [] for p in paths}
    for _ in range(phase_reps):
        for p in paths:
            child = subprocess.run(
                [sys.executable, str(Path(__file__).resolve()), "--child", "--config", str(config)],
                cwd=p.cwd,
                env=p.env,
                capture_output=True,
                text=True,
                check=True,
            )
            parts[p.label].append(json.loads(child.stdout))
    simulated = None
    code: dict[str, Any] = {}
    for p in paths:
        entry: dict[str, Any] = {
            "checkout": str(p.checkout),
            "wall_s": summary(walls[p.label]),
            "cpu_s": summary(cpus[p.label]),
            "cli_import_s": summary(imports[p.label]),
            "wall_runs_s": walls[p.label],
        }
        if parts[p.label]:
            ph = parts[p.label]
            simulated = ph[0]["simulated_s"]
            phase = {k: summary([x[k] for x in ph]) for k in ph[0] if k != "simulated_s"}
            entry["phases_s"] = phase
            entry["phases_sum_median_s"] = sum(v["median"] for v in phase.values())
        code[p.label] = entry
    if simulated is None:
        from mpc_push.config.scenario import load_scenario

        sc = load_scenario(config)
        simulated = float(sc.duration) * len(sc.controllers)
    for entry in code.values():
        entry["real_time_factor_median"] = simulated / entry["wall_s"]["median"]
    out: dict[str, Any] = {
        "config": str(config.relative_to(ROOT)) if config.is_relative_to(ROOT) else str(config),
        "reps": reps,
        "phase_reps": phase_reps,
        "base": base,
        "simulated_s": simulated,
        "code": code,
        "load_average_before": load_before,
        "load_average_per_rep": loads,
        "load_average_after": os.getloadavg(),
    }
    if "before" in code:
        b, a = code["before"], code["after"]
        out["ratio_after_over_before"] = {
            "wall_median": a["wall_s"]["median"] / b["wall_s"]["median"],
            "cpu_median": a["cpu_s"]["median"] / b["cpu_s"]["median"],
            "cli_import_median": a["cli_import_s"]["median"] / b["cli_import_s"]["median"],
        }
    return out


def report(out: dict[str, Any]) -> None:
    print(f"compare {out['config']}: {out['simulated_s']:.1f} s simulated, {out['reps']} runs per code path")
    print(f"  {'':8s} {'':10s} {'median':>8s} {'p10':>8s} {'p90':>8s} {'min':>8s} {'max':>8s}")
    for label, entry in out["code"].items():
        for what in ("wall_s", "cpu_s", "cli_import_s"):
            s = entry[what]
            print(
                f"  {label:8s} {what:10s} {s['median']:8.3f} {s['p10']:8.3f} {s['p90']:8.3f} "
                f"{s['min']:8.3f} {s['max']:8.3f}"
            )
        print(f"  {label:8s} real-time factor x{entry['real_time_factor_median']:.1f} (median wall)")
    ratio = out.get("ratio_after_over_before")
    if ratio:
        print(
            f"  after / before: wall {ratio['wall_median']:.2f}, CPU {ratio['cpu_median']:.2f}, "
            f"CLI import {ratio['cli_import_median']:.2f} (medians)"
        )
    for label, entry in out["code"].items():
        for k, v in entry.get("phases_s", {}).items():
            print(f"  {label:8s} {k:24s} median {v['median']:.3f} s  min {v['min']:.3f} s")
    la, lb = out["load_average_after"], out["load_average_before"]
    print(f"  load average before {lb[0]:.2f}, after {la[0]:.2f}")


if __name__ == "__main__":
    main()
