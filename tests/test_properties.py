"""Property test: over random feasible set-ups the MPC never separates the palms.

Random true parameters (the controllers know them exactly), random sine or
rest-to-rest references, random initial errors; rigid plant, short runs.
The MPC must never let a palm leave the object and never apply a command
whose model-predicted next F1 < 0 or F2 > 0; every metric of both
controllers must be finite.  Derandomised and bounded in time.
"""

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpc_push.config.scenario import parse_scenario
from mpc_push.experiments.runner import run_controller

FINITE_ALWAYS = (
    "max_abs_position_error",
    "rms_position_error",
    "max_abs_velocity_error",
    "max_abs_interaction_force_error",
    "separation_time",
    "max_gap",
    "min_F1",
    "max_F2",
    "max_pull_demand",
    "peak_squeeze",
    "max_abs_tau",
    "max_abs_u",
)


@st.composite
def scenarios(draw):
    p = {k: draw(st.floats(0.3, 3.0)) for k in ("m1", "m2", "mo")}
    p.update({k: draw(st.floats(0.0, 3.0)) for k in ("b1", "b2", "c1", "c2")})
    if draw(st.booleans()):
        traj = (
            f"{{type: sine, amplitude: {draw(st.floats(0.05, 1.0))!r}, "
            f"frequency: {draw(st.floats(0.1, 1.0))!r}}}"
        )
    else:
        traj = (
            f"{{type: min_jerk, start: 0.0, goal: {draw(st.floats(-0.5, 0.5))!r}, "
            f"duration: {draw(st.floats(0.3, 1.0))!r}}}"
        )
    pe = draw(st.floats(-0.1, 0.1))
    ve = draw(st.floats(-0.5, 0.5))
    FI = draw(st.floats(1.0, 10.0))
    params = ", ".join(f"{k}: {v!r}" for k, v in p.items())
    return f"""
name: prop
duration: 0.4
plant: {{type: rigid, timestep: 1.0e-4, params: {{{params}}}}}
task: {{trajectory: {traj}, interaction_force: {FI!r}}}
initial: {{position_error: {pe!r}, velocity_error: {ve!r}}}
controllers:
  mpc: {{type: mpc, horizon: 20}}
  paper-actual: {{type: paper, planner: actual}}
"""


@pytest.mark.slow
@settings(derandomize=True, max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_mpc_never_separates_and_every_metric_is_finite(text: str) -> None:
    sc = parse_scenario(text, source="<property>")
    mpc = run_controller(sc, "mpc")
    m = mpc.metrics
    assert mpc.log.failure is None
    assert m["separation_time"] == 0.0, text
    assert m["max_gap"] == 0.0, text
    assert m["max_pull_demand"] == 0.0, text  # model-predicted next F1 >= 0 and F2 <= 0
    assert m["min_F1"] >= 0.0 and m["max_F2"] <= 0.0
    paper = run_controller(sc, "paper-actual").metrics
    for metrics in (m, paper):
        for key in FINITE_ALWAYS:
            assert math.isfinite(metrics[key]), (key, text)
