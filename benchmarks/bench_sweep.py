"""Benchmark of sweep throughput with 1 and 2 local workers.  A script.

    python benchmarks/bench_sweep.py [--reps 5] [--out results/bench]

Runs one fixed 40-run sweep (20 grid points x 2 paper controllers, 4 s of
simulated time each at 1 kHz on the rigid plant) through
:func:`mpc_push.experiments.sweep.run_sweep` with 1 and 2 local workers, each time into a
fresh folder (nothing cached), repetitions interleaved.  Two timings:

* **cold**: ``run_sweep(workers=w)`` as the CLI calls it, a new spawn pool per
  sweep: hashing, starting the pool (each worker imports numpy, scipy, osqp,
  pydantic: about 0.7 s), the runs, storing each run's JSON;
* **warm**: the same on a pool whose workers were started and warmed before
  the clock starts (``run_sweep(executor=pool)``): the throughput of a long
  sweep, where the start-up is paid once.

The throughput is runs / time; a ratio is that of the medians, and also that
of the fastest repetitions (the least disturbed by other jobs).  The base
scenario is written by this script, so edits to ``configs/`` do not move the
numbers.  The report is not part of the timing.

What the machine itself allows is measured alongside, interleaved: the same
kind of pool with 1 and 2 workers on 40 tasks of pure-Python arithmetic
(about as long as a run; no I/O, nothing shared).  Its ratio is the ceiling
of any process-parallel work here; on a virtual machine whose two vCPUs are
not two idle physical cores it is below 2.

Timing is noisy on a shared machine: the load average before and after is
recorded; rerun when the machine is quiet.  Writes ``<out>/sweep_bench.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

from mpc_push.experiments.outputs import git_commit, package_versions, write_text_atomic
from mpc_push.experiments.sweep import (
    Sweep,
    execute_run,
    load_sweep,
    local_pool,
    run_sweep,
    worker_environment,
)

TARGET_RATIO = 1.8
SPIN = 5_000_000
"""Loop iterations of one calibration task (about a quarter of a second)."""

BASE = """\
name: bench_sweep
description: The paper's initial-error task; fixed here for the sweep benchmark.
duration: 4.0
seed: 0
plant:
  type: rigid
  timestep: 1.0e-4
  params: {m1: 1.0, m2: 1.0, mo: 1.0, b1: 1.0, b2: 1.0, c1: 1.0, c2: 1.0}
task:
  trajectory: {type: sine, amplitude: 1.0, frequency: 0.5}
  interaction_force: 5.0
initial: {position_error: -0.1, velocity_error: -0.5}
control: {timestep: 1.0e-3}
controllers:
  paper-desired: {type: paper, planner: desired, motion_poles: [-20, -20, -20], force_pole: -50}
  paper-actual: {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50}
"""

SWEEP = """\
name: bench
base: base.yaml
overrides: [model.params.mo=1.0]
axes:
  - key: plant.params.mo
    linspace: [0.5, 2.0, 5]
  - key: initial.position_error
    values: [-0.2, -0.1, 0.0, 0.1]
"""


def spin(n: int) -> int:
    """Pure-Python arithmetic: a calibration task."""
    total = 0
    for i in range(n):
        total += i * i
    return total


def spawn_pool(workers: int) -> ProcessPoolExecutor:
    """A plain spawn pool with the sweep's worker environment (for the calibration)."""
    with worker_environment():
        pool = ProcessPoolExecutor(workers, mp_context=get_context("spawn"))
        list(pool.map(spin, [1] * workers))  # start every worker now, under the environment
    return pool


def timed_sweep(sweep: Sweep, out: Path, **how: object) -> float:
    t0 = time.perf_counter()
    outcome = run_sweep(sweep, out, summary=False, **how)  # type: ignore[arg-type]
    elapsed = time.perf_counter() - t0
    if outcome.executed != len(sweep.runs) or outcome.errors:
        sys.exit(f"benchmark sweep did not run cleanly: {outcome.executed} executed, {outcome.errors} errors")
    return elapsed


def measure(sweep: Sweep, tmp: Path, workers: int, rep: int) -> dict[str, float]:
    """One repetition at one worker count: calibration, cold sweep, warm sweep [s]."""
    n = len(sweep.runs)
    t0 = time.perf_counter()
    with spawn_pool(workers) as pool:
        list(pool.map(spin, [SPIN] * n))
    calibration = time.perf_counter() - t0
    cold = timed_sweep(sweep, tmp / f"cold-{workers}-{rep}", workers=workers)  # as the CLI does
    with local_pool(workers) as pool:  # started and warm before the clock starts
        warm = timed_sweep(sweep, tmp / f"warm-{workers}-{rep}", executor=pool)
    return {"calibration": calibration, "cold": cold, "warm": warm}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=5, help="repetitions per worker count")
    parser.add_argument("--out", type=Path, default=Path("results/bench"))
    args = parser.parse_args()

    kinds = ("cold", "warm", "calibration")
    times: dict[str, dict[int, list[float]]] = {k: {1: [], 2: []} for k in kinds}
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp_text:
        tmp = Path(tmp_text)
        (tmp / "base.yaml").write_text(BASE)
        (tmp / "sweep.yaml").write_text(SWEEP)
        sweep = load_sweep(tmp / "sweep.yaml")
        n = len(sweep.runs)
        if n != 40:
            sys.exit(f"the benchmark sweep should have 40 runs, has {n}")

        load_before = os.getloadavg()
        t0 = time.perf_counter()
        for spec in sweep.runs:  # the same runs in this process, no pool: the serial floor
            execute_run(spec.scenario_yaml, spec.controller)
        in_process = time.perf_counter() - t0
        for rep in range(args.reps):
            for workers in (1, 2):
                got = measure(sweep, tmp, workers, rep)
                for k in kinds:
                    times[k][workers].append(got[k])
                print(
                    f"rep {rep}, {workers} worker(s): cold {got['cold']:.2f} s, warm "
                    f"{got['warm']:.2f} s, calibration {got['calibration']:.2f} s",
                    flush=True,
                )
        load_after = os.getloadavg()

    median = {k: {w: statistics.median(ts) for w, ts in by_w.items()} for k, by_w in times.items()}
    ratio = {k: median[k][1] / median[k][2] for k in kinds}  # = throughput ratio 2 / 1
    best = {k: {w: min(ts) for w, ts in by_w.items()} for k, by_w in times.items()}
    best_ratio = {k: best[k][1] / best[k][2] for k in kinds}  # the least disturbed repetitions
    result = {
        "runs": n,
        "reps": args.reps,
        "seconds": {k: {str(w): ts for w, ts in by_w.items()} for k, by_w in times.items()},
        "median_seconds": {k: {str(w): t for w, t in m.items()} for k, m in median.items()},
        "median_runs_per_second": {
            k: {str(w): n / t for w, t in median[k].items()} for k in ("cold", "warm")
        },
        "ratio_2_over_1": ratio,
        "best_seconds": {k: {str(w): t for w, t in b.items()} for k, b in best.items()},
        "best_ratio_2_over_1": best_ratio,
        "target_ratio": TARGET_RATIO,
        "meets_target": {k: ratio[k] >= TARGET_RATIO for k in ("cold", "warm")},
        "in_process_serial_seconds": in_process,
        "cpu_count": os.cpu_count(),
        "load_average_before": load_before,
        "load_average_after": load_after,
        "platform": platform.platform(),
        "git_commit": git_commit(),
        "versions": package_versions(),
    }
    write_text_atomic(args.out / "sweep_bench.json", json.dumps(result, indent=2) + "\n")
    print(f"{n} runs; in one process without a pool: {in_process:.2f} s")
    for k, what in (("cold", "new pool per sweep (the CLI)"), ("warm", "pool already started")):
        print(
            f"{what}: 1 worker {median[k][1]:.2f} s = {n / median[k][1]:.2f} runs/s, "
            f"2 workers {median[k][2]:.2f} s = {n / median[k][2]:.2f} runs/s, "
            f"ratio {ratio[k]:.2f}x (fastest repetitions: {best_ratio[k]:.2f}x; "
            f"target >= {TARGET_RATIO}x)"
        )
    print(
        f"machine ceiling, calibration tasks on the same pools: {ratio['calibration']:.2f}x "
        f"(fastest: {best_ratio['calibration']:.2f}x); "
        f"load average before {load_before[0]:.2f}, after {load_after[0]:.2f}; "
        f"wrote {args.out / 'sweep_bench.json'}"
    )


if __name__ == "__main__":
    main()
