"""The paper's interpretation choices made explicit (docs/paper_fidelity.md).

* the ``actual`` planner's acceleration, ``acceleration: model | measured``;
* the force feedforward ``dF1_d/dt``, our addition (``feedforward: false`` is the paper's loop).

The runs are the shipped configs unchanged (``configs/paper_initial_error_measured.yaml``,
``configs/paper_exact.yaml``), through the session fixture ``shipped_run``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mpc_push.config.scenario import load_scenario, parse_scenario
from mpc_push.controllers.base import Measurement
from mpc_push.controllers.paper import PaperController, PaperSettings, SampledAcceleration
from mpc_push.core import model
from mpc_push.core.model import Params
from mpc_push.core.planner import plan_F1
from mpc_push.core.task import Task
from mpc_push.core.trajectories import SineTrajectory
from mpc_push.errors import ConfigError
from mpc_push.estimation import EstimatorSettings, NoiseLevels

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
P = Params()
TASK = Task(SineTrajectory(amplitude=1.0, frequency=0.5), 5.0)
DT = 1e-3
STEADY_EI = "max_abs_interaction_force_error_steady"


@pytest.fixture
def run(shipped_run):
    """``run(config_stem, controller)``: the shipped run, computed once per session."""
    return lambda config, controller: shipped_run(CONFIGS / f"{config}.yaml", controller)


# --- acceleration: measured reproduces the paper's finding ---------------------------------


def test_measured_acceleration_degrades_the_steady_grip_like_the_paper_and_never_pulls(run) -> None:
    desired = run("paper_initial_error_measured", "paper-desired").metrics
    model_read = run("paper_initial_error_measured", "paper-actual").metrics
    measured = run("paper_initial_error_measured", "paper-actual-measured").metrics
    # the paper: the 'actual' planner degrades the steady-state force accuracy (measured 16x)
    assert measured[STEADY_EI] > 10.0 * desired[STEADY_EI]
    # ... and avoids the pull of the 'desired' planner
    assert measured["max_pull_demand"] == pytest.approx(0.0, abs=1e-9)
    assert measured["separation_time"] == 0.0 and measured["max_gap"] == 0.0
    assert desired["max_pull_demand"] > 1.0 and desired["separation_time"] > 0.0
    # the other reading: the model's z3 is *more* accurate than the desired planner
    assert model_read[STEADY_EI] < desired[STEADY_EI]
    assert model_read["max_pull_demand"] == pytest.approx(0.0, abs=1e-9)


def test_measured_acceleration_grip_error_is_the_half_period_lag(run) -> None:
    # docs/paper_fidelity.md: the backward difference lags the acceleration by dt/2, so the
    # holding palm is off by m_o |jerk| dt / 2; the sine's peak jerk is A w^3.
    sc = load_scenario(CONFIGS / "paper_initial_error_measured.yaml")
    traj = sc.task.trajectory
    jerk_max = traj.amplitude * (2.0 * math.pi * traj.frequency) ** 3
    lag = sc.model_params().mo * jerk_max * sc.control.timestep / 2.0
    measured = run("paper_initial_error_measured", "paper-actual-measured").metrics
    assert measured[STEADY_EI] == pytest.approx(lag, rel=0.05)


# --- feedforward: false, the paper's force loop ---------------------------------------------


def test_without_the_feedforward_the_actual_planner_pulls_and_separates(run) -> None:
    m = run("paper_exact", "paper-actual").metrics
    assert 5.5 < m["max_pull_demand"] < 7.5  # measured 6.47 N
    assert 0.05 < m["separation_time"] < 0.15  # measured 0.100 s
    assert m["min_F1"] >= 0.0 and m["max_F2"] <= 0.0  # the plant never pulls
    with_ff = run("paper_initial_error_measured", "paper-actual").metrics
    assert with_ff["separation_time"] == 0.0 and with_ff["max_pull_demand"] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("controller", ["paper-desired", "paper-actual", "paper-actual-measured"])
def test_without_the_feedforward_the_steady_grip_error_is_about_12_percent(run, controller: str) -> None:
    m = run("paper_exact", controller).metrics
    assert m[STEADY_EI] == pytest.approx(0.62, abs=0.03)  # measured 0.618 / 0.618 / 0.633 N
    with_ff = run("paper_initial_error_measured", controller).metrics
    assert with_ff[STEADY_EI] < 0.05 * m[STEADY_EI]


# --- acceleration: model is eq. 15-21's law, bit for bit ------------------------------------


def eq_15_21_actual(x: np.ndarray, t: float, p: Params = P) -> np.ndarray:
    """The paper's law with the 'actual' planner on the model's z3 (eq. 15-21), as the paper writes it."""
    k0, k1, k2 = 8000.0, 1200.0, 60.0  # poles -20, -20, -20
    z1, z2, z3, z4 = model.T_star(p) @ x
    xd, vd, ad, jd = TASK.reference_at(t)
    FId, dFId = TASK.force_reference_at(t)
    v1 = jd + k2 * (ad - z3) + k1 * (vd - z2) + k0 * (xd - z1)
    plan = plan_F1(z3, v1, FId, dFId, p.mo, DT)
    v2 = plan.dF1_d + 50.0 * (plan.F1_d - z4)
    K, beta = model.decoupling_gains(p)
    return K @ x + beta @ np.array([v1, v2])


def test_acceleration_model_is_the_default_and_the_law_of_eq_15_21_on_random_states() -> None:
    assert PaperSettings().acceleration == "model"
    rng = np.random.default_rng(12)
    default = PaperController(P, TASK, DT, PaperSettings(planner="actual"))
    explicit = PaperController(P, TASK, DT, PaperSettings(planner="actual", acceleration="model"))
    assert explicit.sampled_acceleration is None
    for _ in range(200):
        x = rng.normal(0.0, [1.0, 3.0, 20.0, 20.0])
        t = float(rng.uniform(0.0, 4.0))
        meas = Measurement(float(x[0]), float(x[1]))
        u_default, info_default = default.law(t, x, meas)
        u_explicit, info_explicit = explicit.law(t, x, meas)
        assert np.array_equal(u_default, u_explicit) and info_default == info_explicit
        np.testing.assert_allclose(u_default, eq_15_21_actual(x, t), rtol=1e-12, atol=1e-9)


def test_acceleration_model_steps_are_unchanged_by_the_measured_machinery() -> None:
    # the same measurements through step(): the model reading never looks at a velocity difference
    rng = np.random.default_rng(5)
    a = PaperController(P, TASK, DT, PaperSettings(planner="actual"))
    b = PaperController(P, TASK, DT, PaperSettings(planner="actual", acceleration="model"))
    tau0 = [0.3, -0.2]
    first = Measurement(0.0, 3.0)
    a.reset(0.0, first, tau0)
    b.reset(0.0, first, tau0)
    for k in range(50):
        meas = Measurement(float(rng.normal()), float(rng.normal(3.0, 1.0)))
        ca, cb = a.step(k * DT, meas), b.step(k * DT, meas)
        assert np.array_equal(ca.u, cb.u) and np.array_equal(ca.tau, cb.tau)


# --- acceleration: measured uses only the sensed velocity ----------------------------------


def test_measured_acceleration_is_the_backward_difference_of_the_sensed_velocity() -> None:
    # velocity samples of a constant 2 m/s^2: from the second step on F1_d = m_o a + F_I_d exactly,
    # whatever the model state implies; the first step has no difference and uses the model's z3
    ctrl = PaperController(P, TASK, DT, PaperSettings(planner="actual", acceleration="measured"))
    tau0 = model.rest_actuator_forces(0.0, 0.0, P)  # zero force: z3 = 0
    ctrl.reset(0.0, Measurement(0.0, 0.0), tau0)
    F1d = []
    for k in range(5):
        t = k * DT
        cmd = ctrl.step(t, Measurement(t * t, 2.0 * t))
        F1d.append(cmd.info["F1_d"] - cmd.info["F_I_d"])
    assert F1d[0] == pytest.approx(0.0, abs=1e-12)  # model z3 = 0 at the zero-force start
    np.testing.assert_allclose(F1d[1:], P.mo * 2.0, rtol=1e-9)
    # reset forgets the samples: the first step of a new run has no difference again (a
    # remembered 0.008 m/s would give (5 - 0.008) / dt ~ 5000 m/s^2), so it uses z3 = 0 again
    ctrl.reset(0.0, Measurement(0.0, 5.0), model.rest_actuator_forces(0.0, 5.0, P))
    cmd = ctrl.step(0.0, Measurement(0.0, 5.0))
    assert cmd.info["F1_d"] - cmd.info["F_I_d"] == pytest.approx(0.0, abs=1e-9)


def test_with_an_estimator_the_sensed_velocity_is_the_estimates() -> None:
    # noisy measurements of the exact in-contact model; the planner differences the estimate's v_o
    noise = NoiseLevels(position=1e-3, velocity=1e-2)
    settings = PaperSettings(
        planner="actual", acceleration="measured", estimator=EstimatorSettings(noise=noise)
    )
    ctrl = PaperController(P, TASK, DT, settings)
    Ad, Bd = model.discrete_x_model(P, DT)
    rng = np.random.default_rng(3)
    x = np.array([0.0, float(TASK.reference(0.0).v), *model.rest_actuator_forces(0.0, math.pi, P)])
    ctrl.reset(0.0, Measurement(x[0], x[1]), x[2:])
    v_est, planned = [], []
    for k in range(200):
        meas = Measurement(x[0] + rng.normal(0.0, 1e-3), x[1] + rng.normal(0.0, 1e-2))
        cmd = ctrl.step(k * DT, meas)
        assert ctrl.estimate is not None
        v_est.append(ctrl.estimate.v_o)
        planned.append((cmd.info["F1_d"] - cmd.info["F_I_d"], ctrl.model_in_use.mo))
        x = Ad @ x + Bd @ cmd.u
    a = np.diff(v_est) / DT
    F1_extra = np.array([f for f, _ in planned[1:]])
    mo = np.array([m for _, m in planned[1:]])
    np.testing.assert_allclose(F1_extra, mo * np.maximum(a, 0.0), rtol=1e-9, atol=1e-9)
    assert np.ptp(a) > 0.0  # a real signal, not a constant


def test_sampled_acceleration_difference_low_pass_and_rate() -> None:
    raw = SampledAcceleration(0.01)
    assert all(math.isnan(v) for v in raw.update(1.0))  # no difference yet
    a, rate = raw.update(1.5)
    assert a == pytest.approx(50.0) and math.isnan(rate)  # no rate yet
    a, rate = raw.update(2.5)
    assert a == pytest.approx(100.0) and rate == pytest.approx(5000.0)
    raw.reset()
    assert all(math.isnan(v) for v in raw.update(7.0))

    lp = SampledAcceleration(0.01, time_constant=0.02)
    alpha = 1.0 - math.exp(-0.5)
    lp.update(0.0)
    assert lp.update(1.0)[0] == pytest.approx(100.0)  # started at the first difference
    a, rate = lp.update(1.0)  # raw difference 0: the filter decays by (1 - alpha)
    assert a == pytest.approx(100.0 * (1.0 - alpha))
    assert rate == pytest.approx((a - 100.0) / 0.01)


# --- bad settings: one line naming the key ---------------------------------------------------

SCENARIO = """\
name: s
duration: 0.1
plant: {type: rigid, timestep: 1.0e-4}
task: {trajectory: {type: sine, amplitude: 1.0, frequency: 0.5}, interaction_force: 5.0}
control: {timestep: 1.0e-3}
controllers:
  p: {type: paper, planner: PLANNER, acceleration: ACCEL, acceleration_filter: FILTER}
"""


@pytest.mark.parametrize(
    ("planner", "accel", "filt", "message"),
    [
        (
            "desired",
            "measured",
            "0.0",
            r"x\.yaml:7 controllers\.p: .*acceleration: measured applies to planner: actual",
        ),
        ("actual", "model", "0.01", r"x\.yaml:7 controllers\.p: .*acceleration_filter \(0\.01\) applies to"),
        ("actual", "sensed", "0.0", r"x\.yaml:7 controllers\.p\.acceleration: "),
        ("actual", "measured", "-1.0", r"x\.yaml:7 controllers\.p\.acceleration_filter: "),
    ],
)
def test_bad_acceleration_settings_name_the_key(planner: str, accel: str, filt: str, message: str) -> None:
    text = SCENARIO.replace("PLANNER", planner).replace("ACCEL", accel).replace("FILTER", filt)
    with pytest.raises(ConfigError, match=message):
        parse_scenario(text, source="x.yaml")


def test_measured_settings_round_trip() -> None:
    text = SCENARIO.replace("PLANNER", "actual").replace("ACCEL", "measured").replace("FILTER", "0.002")
    sc = parse_scenario(text, source="x.yaml")
    assert sc.controllers["p"].acceleration == "measured"
    assert parse_scenario(sc.to_yaml()) == sc
