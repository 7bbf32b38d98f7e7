"""results/ cannot go stale: every shipped config's committed metrics are reproduced.

Regenerate with the README's command::

    mpc-push compare configs/*.yaml --out results

The metric set must be unchanged; every metric must match the committed
metrics.csv to its registry tolerance (``MetricSpec.golden_tolerance`` in
mpc_push/metrics/registry.py: rel 1e-6 / abs 1e-9 unless an entry says
otherwise); timing metrics (wall time, solve times) are machine-dependent and
not compared.
"""

import csv
from pathlib import Path

import pytest

from mpc_push.config.scenario import load_scenario
from mpc_push.metrics.registry import golden_mismatches
from mpc_push.reporting.compare import augment_metrics

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))


def committed(name: str) -> dict[tuple[str, str], float | None]:
    path = ROOT / "results" / name / "metrics.csv"
    if not path.exists():
        pytest.fail(f"{path} is missing: run `mpc-push compare configs/*.yaml --out results`")
    with path.open() as fh:
        return {
            (r["controller"], r["metric"]): (float(r["value"]) if r["value"] else None)
            for r in csv.DictReader(fh)
        }


@pytest.mark.slow
@pytest.mark.parametrize("config", CONFIGS, ids=[c.stem for c in CONFIGS])
def test_committed_metrics_are_reproduced(config: Path, shipped_run) -> None:
    sc = load_scenario(config)
    if sc.plant.type == "mujoco":
        pytest.importorskip("mujoco")
    want = committed(sc.name)
    controllers = {c for c, _ in want}
    assert controllers == set(sc.controllers), "results/ was made with other controllers"
    for name in sc.controllers:
        # the report's metrics: what metrics.csv holds; the run is shared with the other tests of the session
        got = augment_metrics(shipped_run(config, name))
        committed_run = {m: v for (c, m), v in want.items() if c == name}
        problems = golden_mismatches(committed_run, got)
        assert not problems, f"{sc.name}/{name}: " + "; ".join(problems)
