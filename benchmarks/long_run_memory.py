"""Peak resident memory of a closed-loop run against its duration.

Not a test (it simulates a few hundred seconds).  Run::

    python benchmarks/long_run_memory.py [--durations 10 50 100 200] [--controller paper-actual]
        [--out results/bench/long_run_memory.json]

Each duration runs in a fresh process on ``configs/paper_nominal.yaml`` (1 kHz,
the rigid plant).  The peak RSS (``VmHWM``, reset through
``/proc/self/clear_refs`` once the plant and controller are built) is read
after :func:`mpc_push.sim.simulate` (the loop and its log, which streams to
an unnamed temporary file, :mod:`mpc_push.sim.log`), after the metrics and
after the whole run (``run``'s four files, written to a temporary folder).
Growth is peak minus the RSS just before the loop.  The loop's growth should
not depend on the duration; the whole run's grows with it: the metrics read
every row (``trajectory.csv`` is written in chunks of 1024 rows).  What a controller keeps per
step (the MPC's solve statistics: a few numbers per step, by design) grows
with the duration too.  Linux only (``/proc``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "paper_nominal.yaml"


def _status(key: str) -> int:
    """A ``/proc/self/status`` field in bytes."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
    raise KeyError(key)


def child(duration: float, controller: str) -> dict[str, float]:
    """One run in this (fresh) process: peak RSS growth of the loop and of the whole run."""

    from mpc_push.config.scenario import load_scenario
    from mpc_push.experiments import runner

    sc = load_scenario(CONFIG, [f"duration={duration!r}"])
    plant, ctrl = runner.build_plant(sc), runner.build_controller(sc, controller)
    Path("/proc/self/clear_refs").write_text("5")  # VmHWM := VmRSS
    before = _status("VmRSS")
    t0 = time.perf_counter()
    log = runner.simulate_scenario(sc, plant, ctrl)
    loop_s = time.perf_counter() - t0
    loop_peak = _status("VmHWM")
    metrics = runner.compute_metrics(
        log,
        scale=sc.task_object().scale,
        transient=runner.transient_of(sc),
        grip=runner.grip_of(sc),
        true_mass=sc.plant_params().mo,
    )
    metrics_peak = _status("VmHWM")
    with tempfile.TemporaryDirectory() as out:
        runner.write_run(runner.RunResult(sc, controller, log, metrics), Path(out))
        csv_bytes = (Path(out) / sc.name / controller / "trajectory.csv").stat().st_size
    whole_peak = _status("VmHWM")
    return {
        "duration_s": duration,
        "steps": len(log),
        "columns": len(log.columns),
        "loop_wall_s": loop_s,
        "rss_before_loop_mb": before / 1e6,
        "loop_peak_growth_mb": (loop_peak - before) / 1e6,
        "metrics_peak_growth_mb": (metrics_peak - before) / 1e6,
        "run_peak_growth_mb": (whole_peak - before) / 1e6,
        "whole_log_in_memory_mb": len(log) * len(log.columns) * 8 / 1e6,
        "trajectory_csv_mb": csv_bytes / 1e6,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[10.0, 50.0, 100.0, 200.0])
    ap.add_argument("--controller", default="paper-actual")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench" / "long_run_memory.json")
    ap.add_argument("--child", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        print(json.dumps(child(args.child, args.controller)))
        return

    from mpc_push.experiments.outputs import dumps_json, manifest, write_text_atomic

    rows = []
    print(
        "duration [s]  steps    peak RSS growth [MB]: loop  +metrics  whole run  log as arrays [MB]  csv [MB]"
    )
    for d in args.durations:
        cmd = [sys.executable, __file__, "--child", repr(d), "--controller", args.controller]
        row = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
        rows.append(row)
        print(
            f"{d:12.0f}  {row['steps']:7d}  {row['loop_peak_growth_mb']:26.1f}  "
            f"{row['metrics_peak_growth_mb']:8.1f}  {row['run_peak_growth_mb']:9.1f}  "
            f"{row['whole_log_in_memory_mb']:18.1f}  "
            f"{row['trajectory_csv_mb']:8.1f}"
        )
    out = {"config": str(CONFIG.relative_to(ROOT)), "controller": args.controller, "runs": rows}
    out["manifest"] = manifest(0)
    write_text_atomic(args.out, dumps_json(out))


if __name__ == "__main__":
    main()
