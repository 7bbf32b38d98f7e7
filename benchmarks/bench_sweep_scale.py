"""Scale benchmark of the sweep client (issue 16, item 5).  A script.

    python benchmarks/bench_sweep_scale.py [--runs 2000] [--workers 2] [--out results/bench]

Runs ``N`` very short runs (the paper's nominal scenario with
``duration=0.01``: 10 control steps, so the client's own work is what is
measured: submitting, collecting, storing) through
:func:`mpc_push.experiments.sweep.run_sweep`, at ``N/4`` and ``N`` runs, on

* **local**: a new local pool of ``--workers`` processes, as the CLI does;
* **dask**: a ``distributed.LocalCluster`` of ``--workers`` single-threaded
  worker processes, started before the clock.

Each measurement runs in its own client process (the peak RSS of a process
only grows; the Dask scheduler lives in the parent, not in the measured
client).  Per measurement: runs/s over the whole ``run_sweep`` call (store
and ``runs.csv`` included, no report, the sweep file's expansion excluded
and given separately), the client's peak RSS (``resource.getrusage``), the
peak of Python allocations during ``run_sweep`` (``tracemalloc``), the most
runs in flight, and the store's size on disk (``runs.sqlite`` with its WAL).

Writes ``<out>/sweep_scale.json``; the table and the projection to 1e6 runs
in ``results/bench/sweep_scale.md`` are written from it by hand.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

BASE = Path(__file__).resolve().parents[1] / "configs" / "paper_nominal.yaml"


def sweep_file(folder: Path, runs: int) -> Path:
    """``runs`` runs: 2 controllers x ``runs / 2`` initial position errors."""
    points = max(2, runs // 2)
    path = folder / "scale.yaml"
    path.write_text(
        f"name: scale\nbase: {BASE}\ncontrollers: [paper-desired, paper-actual]\n"
        "overrides: [duration=0.01]\n"
        f"axes:\n  - key: initial.position_error\n    linspace: [-0.3, 0.3, {points}]\n"
    )
    return path


def child(mode: str, runs: int, workers: int, scheduler: str | None) -> dict[str, object]:
    """One measurement, in this (fresh) process."""
    from mpc_push.experiments import executors
    from mpc_push.experiments.sweep import load_sweep, run_sweep

    most = [0]
    real_in_flight = executors.in_flight_bound

    def bound(*args: int | None) -> int:
        most[0] = real_in_flight(*args)  # type: ignore[arg-type]
        return most[0]

    executors.in_flight_bound = bound  # records the bound the client used
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        sweep = load_sweep(sweep_file(Path(tmp), runs))
        expand = time.perf_counter() - t0
        rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        tracemalloc.start()
        t0 = time.perf_counter()
        how = {"scheduler": scheduler} if mode == "dask" else {"workers": workers}
        outcome = run_sweep(sweep, Path(tmp) / "out", **how)  # type: ignore[arg-type]
        wall = time.perf_counter() - t0
        _, py_peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        store = outcome.store
        assert store is not None
        size = sum(p.stat().st_size for p in store.parent.glob(store.name + "*"))
        return {
            "mode": mode,
            "runs": len(sweep.runs),
            "executed": outcome.executed,
            "lost": outcome.lost,
            "errors": outcome.errors,
            "expand_s": expand,
            "run_sweep_s": wall,
            "runs_per_s": len(sweep.runs) / wall,
            "rss_peak_mb_before_run_sweep": rss_before / 1024,
            "rss_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "tracemalloc_peak_mb": py_peak / 2**20,
            "in_flight_bound": most[0],
            "store_bytes": size,
            "store_bytes_per_run": size / len(sweep.runs),
            "runs_csv_bytes": (outcome.folder / "runs.csv").stat().st_size,
        }


def measure(mode: str, runs: int, workers: int, scheduler: str | None) -> dict[str, object]:
    cmd = [sys.executable, __file__, "--child", mode, "--runs", str(runs), "--workers", str(workers)]
    if scheduler:
        cmd += ["--scheduler", scheduler]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    ap.add_argument("--child", choices=("local", "dask"), help=argparse.SUPPRESS)
    ap.add_argument("--scheduler", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.runs, args.workers, args.scheduler)))
        return

    from distributed import LocalCluster

    from mpc_push.experiments.identity import code_identity
    from mpc_push.experiments.outputs import package_versions, write_text_atomic

    sizes = sorted({max(2, args.runs // 4), args.runs})
    results = []
    load = [os.getloadavg()[0]]
    for n in sizes:
        results.append(measure("local", n, args.workers, None))
        print(json.dumps(results[-1]), flush=True)
    for n in sizes:  # a new cluster per measurement: its workers take the code as it is now
        with LocalCluster(
            n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster:
            results.append(measure("dask", n, args.workers, cluster.scheduler_address))
        print(json.dumps(results[-1]), flush=True)
    load.append(os.getloadavg()[0])
    report = {
        "what": "sweep client at scale: N runs of 0.01 s simulated (see the script's docstring)",
        "workers": args.workers,
        "results": results,
        "load_average_1min_before_after": load,
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "code": code_identity().as_dict(),
        "versions": package_versions(),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out / "sweep_scale.json", json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out / 'sweep_scale.json'}")


if __name__ == "__main__":
    main()
