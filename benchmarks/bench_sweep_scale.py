"""Scale benchmark of the sweep client.  A script.

    python benchmarks/bench_sweep_scale.py [--sizes 2000 20000] [--executors local dask]
                                           [--workers 2] [--out results/bench]

Runs ``N`` very short runs (the paper's nominal scenario with
``duration=0.01``: 10 control steps, so the client's own work is what is
measured: submitting, collecting, storing) through
:func:`mpc_push.experiments.sweep.run_sweep`, at each of ``--sizes`` (default
2000 and 20000) on each of ``--executors`` (default: local):

* **local**: a new local pool of ``--workers`` processes, as the CLI does;
* **dask**: a ``distributed.LocalCluster`` of ``--workers`` single-threaded
  worker processes, started before the clock.

Each measurement runs in its own client process (the peak RSS of a process
only grows; the Dask scheduler lives in the parent, not in the measured
client).  Per measurement: runs/s over the whole ``run_sweep`` call (store
and ``runs.csv`` included, no report), the client's CPU time per run over
it, the time to start a pool of warm workers (measured apart), the sweep
file's expansion (excluded from ``run_sweep``: its time, then the allocation
peak of a second expansion and the bytes the expanded run list holds), the
client's peak RSS (``resource.getrusage``), the peak of Python allocations
during ``run_sweep`` (``tracemalloc``, which slows the client: runs/s are a
lower bound), the most runs in flight, the store's size on disk
(``runs.sqlite`` with its WAL), and the 1-minute load average before and
after each measurement (the machine may be shared).

Writes ``<out>/sweep_scale.json`` and prints a Markdown table of it; the
text of ``results/bench/sweep_scale.md`` around it is written by hand.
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
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        path = sweep_file(Path(tmp), runs)
        t0 = time.perf_counter()
        sweep = load_sweep(path)
        expand = time.perf_counter() - t0
        del sweep
        tracemalloc.start()  # a second expansion, for its allocations (tracemalloc slows it)
        sweep = load_sweep(path)
        _, expand_peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        t0 = time.perf_counter()  # worker start: a pool of spawned, warm workers (what run_sweep starts)
        executors.local_pool(workers).shutdown()
        worker_start = time.perf_counter() - t0
        rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        cpu_before = resource.getrusage(resource.RUSAGE_SELF)
        tracemalloc.start()
        t0 = time.perf_counter()
        how = {"scheduler": scheduler} if mode == "dask" else {"workers": workers}
        outcome = run_sweep(sweep, Path(tmp) / "out", **how)  # type: ignore[arg-type]
        wall = time.perf_counter() - t0
        _, py_peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        cpu_after = resource.getrusage(resource.RUSAGE_SELF)
        client_cpu = (cpu_after.ru_utime - cpu_before.ru_utime) + (cpu_after.ru_stime - cpu_before.ru_stime)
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
            "expand_tracemalloc_peak_mb": expand_peak / 2**20,
            "run_list_bytes": sweep.runs.nbytes,
            "run_sweep_s": wall,
            "worker_start_s": worker_start,
            "client_cpu_s": client_cpu,
            "client_cpu_ms_per_run": 1e3 * client_cpu / len(sweep.runs),
            "runs_per_s": len(sweep.runs) / wall,
            "rss_peak_mb_before_run_sweep": rss_before / 1024,
            "rss_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "tracemalloc_peak_mb": py_peak / 2**20,
            "in_flight_bound": most[0],
            "store_bytes": size,
            "store_bytes_per_run": size / len(sweep.runs),
            "runs_csv_bytes": (outcome.folder / "runs.csv").stat().st_size,
            "load_average_1min_before_after": [load_before, os.getloadavg()[0]],
        }


def measure(mode: str, runs: int, workers: int, scheduler: str | None) -> dict[str, object]:
    cmd = [sys.executable, __file__, "--child", mode, "--runs", str(runs), "--workers", str(workers)]
    if scheduler:
        cmd += ["--scheduler", scheduler]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


COLUMNS = (
    ("executor", "mode", "{}"),
    ("runs", "runs", "{}"),
    ("expansion [s]", "expand_s", "{:.2f}"),
    ("expansion alloc peak [MB]", "expand_tracemalloc_peak_mb", "{:.1f}"),
    ("run_sweep [s]", "run_sweep_s", "{:.1f}"),
    ("client CPU [ms/run]", "client_cpu_ms_per_run", "{:.2f}"),
    ("worker start [s]", "worker_start_s", "{:.1f}"),
    ("runs/s", "runs_per_s", "{:.1f}"),
    ("client peak RSS before [MB]", "rss_peak_mb_before_run_sweep", "{:.1f}"),
    ("client peak RSS after [MB]", "rss_peak_mb", "{:.1f}"),
    ("run_sweep alloc peak [MB]", "tracemalloc_peak_mb", "{:.1f}"),
    ("most in flight", "in_flight_bound", "{}"),
    ("store [MB]", "store_bytes", "{:.2f}"),
    ("store bytes/run", "store_bytes_per_run", "{:.0f}"),
)


def table(results: list[dict[str, object]]) -> str:
    """The Markdown table of the measurements."""
    lines = ["| " + " | ".join(c[0] for c in COLUMNS) + " | load before/after |"]
    lines.append("|---|" + "---:|" * (len(COLUMNS) - 1) + "---|")
    for r in results:
        cells = []
        for _, key, fmt in COLUMNS:
            value = r[key]
            cells.append(fmt.format(value / 1e6 if key == "store_bytes" else value))  # type: ignore[operator]
        before, after = r["load_average_1min_before_after"]  # type: ignore[misc]
        lines.append("| " + " | ".join(cells) + f" | {before:.1f} / {after:.1f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[2000, 20000])
    ap.add_argument("--executors", nargs="+", choices=("local", "dask"), default=["local"])
    ap.add_argument("--runs", type=int, default=2000, help=argparse.SUPPRESS)  # the child's size
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results/bench"))
    ap.add_argument("--child", choices=("local", "dask"), help=argparse.SUPPRESS)
    ap.add_argument("--scheduler", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.runs, args.workers, args.scheduler)))
        return

    from mpc_push.experiments.identity import code_identity
    from mpc_push.experiments.outputs import package_versions, write_text_atomic

    sizes = sorted(set(args.sizes))
    results = []
    load = [os.getloadavg()[0]]
    if "local" in args.executors:
        for n in sizes:
            results.append(measure("local", n, args.workers, None))
            print(json.dumps(results[-1]), flush=True)
    if "dask" in args.executors:
        from distributed import LocalCluster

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
    print(table(results))
    print(f"wrote {args.out / 'sweep_scale.json'}")


if __name__ == "__main__":
    main()
