"""Every shipped scenario runs: configs/*.yaml through the CLI, shortened with --set.

A config that stops validating, crashes, or produces non-finite numbers fails
here, so none can rot.  Sweeps (configs/sweeps/) are not scenarios
and are not run.  MuJoCo scenarios are skipped when mujoco is not installed.
The fast tier (``pytest -m "not slow"``) runs ``FAST_CONFIGS`` only; the full
suite runs them all.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest
from click.testing import CliRunner
from mpc_push_cli.main import main

from mpc_push.config.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
DURATION = "0.3"  # s: long enough for the grip to build (force pole -50 1/s)
KEY_METRICS = (
    "max_abs_position_error",
    "max_abs_velocity_error",
    "max_abs_interaction_force_error",
    "separation_time",
    "max_gap",
    "min_F1",
    "max_F2",
    "max_abs_tau",
)


#: One scenario per robustness feature; each compares the paper's two planners
#: with the MPC.
FEATURE_CONFIGS = (
    "model_mismatch",
    "actuator_saturation",
    "sensor_noise",
    "measurement_delay",
    "disturbance_impulse",
    "disturbance_step_sine",
    "force_schedule",
    "control_rate_100hz",
    "control_rate_2khz",
    "transport_min_jerk",
    "grip_slip",
)


@pytest.mark.parametrize("name", FEATURE_CONFIGS)
def test_feature_config_is_shipped_and_compares_all_controllers(name: str) -> None:
    sc = load_scenario(ROOT / "configs" / f"{name}.yaml")
    assert sc.name == name
    assert {"paper-desired", "paper-actual", "mpc"} <= set(sc.controllers)
    assert "choice" in sc.description.lower()  # it says which numbers are ours


#: Shortened runs in the fast tier (``pytest -m "not slow"``); every other config is ``slow``.
FAST_CONFIGS = ("paper_initial_error",)


@pytest.mark.parametrize(
    "config",
    [pytest.param(c, marks=[] if c.stem in FAST_CONFIGS else [pytest.mark.slow]) for c in CONFIGS],
    ids=[c.stem for c in CONFIGS],
)
def test_config_runs_shortened(config: Path, tmp_path: Path) -> None:
    sc = load_scenario(config)
    if sc.plant.type == "mujoco" and importlib.util.find_spec("mujoco") is None:
        pytest.skip("mujoco is not installed (extra: mpc-push[mujoco])")
    assert sc.description.strip(), f"{config.name}: say what it shows in description:"
    out = tmp_path / "out"
    result = CliRunner().invoke(
        main,
        ["run", str(config), "--set", f"duration={DURATION}", "--out", str(out)],
        catch_exceptions=False,
    )
    assert result.exit_code == 0, result.output
    for name in sc.controllers:
        doc = json.loads((out / sc.name / name / "metrics.json").read_text())
        assert doc["failure"] is None, f"{name}: {doc['failure']}"
        m = doc["metrics"]
        assert m["steps"] == round(float(DURATION) / sc.control.timestep), name
        bad = {k: m[k] for k in KEY_METRICS if not (isinstance(m[k], float) and math.isfinite(m[k]))}
        assert not bad, f"{name}: non-finite metrics {bad}"
        if sc.plant.type == "rigid":  # push only, by construction of the plant
            assert m["min_F1"] >= 0.0 and m["max_F2"] <= 0.0, name
