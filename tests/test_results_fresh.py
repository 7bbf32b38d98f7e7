"""results/ cannot go stale: every shipped config's committed metrics are reproduced.

Regenerate with the README's command::

    mpc-push compare configs/*.yaml --out results

Timing metrics (wall time, solve times) are machine-dependent and skipped;
everything else must match the committed metrics.csv to ``REL``/``ABS``.
"""

import csv
import math
from pathlib import Path

import pytest

from mpc_push.config.scenario import load_scenario
from mpc_push.experiments.runner import run_controller
from mpc_push.reporting.compare import augment_metrics

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
REL, ABS = 1e-6, 1e-9
TIMING_MARKERS = ("wall_time", "_us", "time_us", "run_time")


def is_timing(metric: str) -> bool:
    return any(m in metric for m in TIMING_MARKERS)


def committed(name: str) -> dict[tuple[str, str], float | None]:
    path = ROOT / "results" / name / "metrics.csv"
    if not path.exists():
        pytest.fail(f"{path} is missing: run `mpc-push compare configs/*.yaml --out results`")
    with path.open() as fh:
        return {
            (r["controller"], r["metric"]): (float(r["value"]) if r["value"] else None)
            for r in csv.DictReader(fh)
        }


@pytest.mark.parametrize("config", CONFIGS, ids=[c.stem for c in CONFIGS])
def test_committed_metrics_are_reproduced(config: Path) -> None:
    sc = load_scenario(config)
    if sc.plant.type == "mujoco":
        pytest.importorskip("mujoco")
    want = committed(sc.name)
    controllers = {c for c, _ in want}
    assert controllers == set(sc.controllers), "results/ was made with other controllers"
    for name in sc.controllers:
        got = augment_metrics(run_controller(sc, name))
        keys = {m for c, m in want if c == name}
        assert keys == set(got), f"{name}: metric set changed"
        for key in sorted(keys):
            if is_timing(key):
                continue
            w, g = want[(name, key)], got[key]
            if w is None:
                assert g is None or not math.isfinite(g), f"{name}.{key}: was n/a, now {g}"
            else:
                assert g == pytest.approx(w, rel=REL, abs=ABS), f"{sc.name}/{name}.{key}"
