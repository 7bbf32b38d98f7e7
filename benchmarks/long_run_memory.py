"""Long run: 60 s at 1 kHz with the MPC (60,000 solves); resident-memory growth.

Not a test (it takes about a minute). Run::

    python benchmarks/long_run_memory.py [--duration 60] [--out results/bench/long_run_memory.json]

The simulator preallocates its log for the whole run before the loop starts,
so growth measured from the first control steps to the end is what the loop
itself accumulates: per-step statistics the controller keeps (solve times,
iterations: a few numbers per step, by design) and anything leaking.  RSS is
read from /proc/self/status by a sampling thread while the run goes on.
"""

from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path

from mpc_push.config.scenario import load_scenario
from mpc_push.experiments.outputs import dumps_json, manifest, write_text_atomic
from mpc_push.experiments.runner import run_controller

ROOT = Path(__file__).resolve().parents[1]


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench" / "long_run_memory.json")
    args = ap.parse_args()
    sc = load_scenario(ROOT / "configs" / "paper_nominal.yaml", [f"duration={args.duration!r}"])
    samples: list[tuple[float, float]] = []
    done = threading.Event()

    def sample() -> None:
        t0 = time.perf_counter()
        while not done.is_set():
            samples.append((time.perf_counter() - t0, rss_mb()))
            time.sleep(0.25)

    before = rss_mb()
    th = threading.Thread(target=sample, daemon=True)
    th.start()
    t0 = time.perf_counter()
    res = run_controller(sc, "mpc")
    wall = time.perf_counter() - t0
    done.set()
    th.join()
    after = rss_mb()
    # the loop starts after the log is allocated: take the first sample 0.3 s into the run as the base
    base = next((r for t, r in samples if t >= 0.3), samples[0][1])
    peak = max(r for _, r in samples)
    out = {
        "duration_s": args.duration,
        "solves": int(res.metrics["steps"]),
        "wall_s": wall,
        "rss_before_run_mb": before,
        "rss_at_0.3s_mb": base,
        "rss_peak_mb": peak,
        "rss_after_mb": after,
        "growth_during_loop_mb": peak - base,
        "separation_time": res.metrics["separation_time"],
        "fallbacks": res.metrics.get("controller.fallback_total"),
        "manifest": manifest(sc.seed),
    }
    print(
        f"{out['solves']} MPC steps in {wall:.1f} s; RSS {before:.1f} MB before, {base:.1f} MB at 0.3 s, "
        f"peak {peak:.1f} MB: growth during the loop {out['growth_during_loop_mb']:.2f} MB"
    )
    write_text_atomic(args.out, dumps_json(out))


if __name__ == "__main__":
    main()
