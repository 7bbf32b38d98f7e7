"""The section 3.3 bound two ways, and the squeeze margin.

The paper's bound (``error_bound_excess``) is an identity of the object's
Newton's law: it holds for any ``F1`` and can only fail on a log that breaks
that law.  The bound in the controller's view (``error_bound_excess_own``:
its own ``F1`` target and believed forces against the plant's ``|e_I|``)
fails when the controller's belief of ``F_I`` is wrong, by at most how wrong
it is.  ``min_squeeze_margin`` is the least ``F_I`` at plant-step resolution
minus the squeeze that holds the object.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from mpc_push.config.scenario import load_scenario
from mpc_push.core import model
from mpc_push.core.bound import believed_error_bound, interaction_force_error_bound
from mpc_push.core.model import Params
from mpc_push.experiments.runner import run_controller
from mpc_push.metrics.compute import (
    believed_contact_forces,
    error_bound_excess,
    error_bound_excess_own,
    least_holding_squeeze,
    min_squeeze_margin,
)
from mpc_push.metrics.registry import REPORT_TABLE, is_registered, spec
from mpc_push.reporting.compare import augment_metrics
from mpc_push.sim.log import RunLog

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
#: Rounding of the bounds on a 4 s log (the committed error_bound_excess values are <= 1.5e-14 N).
ROUNDING = 1e-9


# ---------------------------------------------------------------------------
# The two inequalities as properties of random numbers
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_paper_bound_holds_for_any_F1_where_newton_holds(seed: int) -> None:
    """Any F1, any accelerations, masses and f_ext: with F2 from m a = F1 + F2 + f the bound holds."""
    rng = np.random.default_rng(seed)
    n = 2000
    F1 = rng.normal(0, 20, n)  # anything: a palm that let go, a pull, a huge push
    a_d, a_o = rng.normal(0, 5, n), rng.normal(0, 5, n)
    F_I_d, f_ext = rng.uniform(0, 10, n), rng.normal(0, 5, n)
    m_model, m_true = rng.uniform(0.1, 5, 2)
    F2 = m_true * a_o - F1 - f_ext
    eI = F_I_d - np.minimum(F1, -F2)
    bound = interaction_force_error_bound(
        a_d, a_o, F1, F_I_d, model_mass=m_model, true_mass=m_true, f_ext=f_ext
    )
    assert np.max(np.abs(eI) - bound) <= 1e-12 * np.max(bound)


def test_paper_bound_fails_only_on_a_log_that_breaks_newtons_law() -> None:
    """Break m a = F1 + F2 (F2 off by 3 N where the palm-2 force decides F_I): the bound fails by ~3 N."""
    rng = np.random.default_rng(11)
    n = 500
    a = rng.normal(0, 2, n)
    F1 = 5.0 + np.maximum(a, 0) + rng.uniform(0, 0.1, n)
    F2 = 1.0 * a - F1 - 3.0  # a log whose F2 does not balance the object's acceleration
    cols = {"t": np.arange(n) * 1e-3, "a_d": a, "a_o": a, "F1": F1, "F2": F2, "F_I_d": np.full(n, 5.0)}
    cols["F_I"] = np.minimum(F1, -F2)
    cols["f_ext"] = np.zeros(n)
    log = RunLog(cols, 1e-3)
    assert error_bound_excess(log, model_mass=1.0, true_mass=1.0) == pytest.approx(3.0, abs=0.2)


@pytest.mark.parametrize("seed", range(5))
def test_own_bound_bounds_the_believed_error_and_fails_by_at_most_the_belief_error(seed: int) -> None:
    """|F_I_d - F_I^| <= B_own for any target; |e_I| - B_own <= |F_I^ - F_I| for any plant forces."""
    rng = np.random.default_rng(100 + seed)
    n = 2000
    F1_t = rng.normal(5, 10, n)
    F1_b, F2_b = rng.normal(5, 10, n), rng.normal(-5, 10, n)
    F_I_d = rng.uniform(0, 10, n)
    F_I_true = rng.normal(3, 5, n)
    bound = believed_error_bound(F1_t, F1_b, F2_b, F_I_d)
    F_I_b = np.minimum(F1_b, -F2_b)
    assert np.all(np.abs(F_I_d - F_I_b) <= bound + 1e-12)
    assert np.all(np.abs(F_I_d - F_I_true) - bound <= np.abs(F_I_b - F_I_true) + 1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_own_bound_of_an_eq21_target_is_at_most_the_papers_form(seed: int) -> None:
    """F1_t = F_I_d + max(0, m a_t - f): B_own <= |e_1^| + m |a_t - a^| (the paper's form, dm = 0)."""
    rng = np.random.default_rng(200 + seed)
    n = 2000
    m, f = rng.uniform(0.1, 5), rng.normal(0, 3)
    a_t, a_b = rng.normal(0, 5, n), rng.normal(0, 5, n)
    F_I_d = rng.uniform(0, 10, n)
    F1_t = F_I_d + np.maximum(0.0, m * a_t - f)
    F1_b = rng.normal(5, 10, n)
    F2_b = m * a_b - f - F1_b
    bound = believed_error_bound(F1_t, F1_b, F2_b, F_I_d)
    assert np.all(bound <= np.abs(F1_t - F1_b) + m * np.abs(a_t - a_b) + 1e-12)


# ---------------------------------------------------------------------------
# The controller's belief read from a log
# ---------------------------------------------------------------------------


def _contact_log(rng: np.random.Generator, params: Params, n: int = 300) -> RunLog:
    """A log whose plant forces are the in-contact model's of random states (no delay, no estimator)."""
    x = np.column_stack([rng.normal(0, 1, n), rng.normal(0, 2, n), rng.normal(8, 5, n), rng.normal(-8, 5, n)])
    F1 = x @ model.output_matrix(params)[1]
    F2 = params.mo * (x @ model.T_star(params)[2]) - F1
    cols = {
        "t": np.arange(n) * 1e-3,
        "x_meas": x[:, 0],
        "v_meas": x[:, 1],
        "tau1": x[:, 2],
        "tau2": x[:, 3],
        "u1": rng.normal(0, 50, n),
        "u2": rng.normal(0, 50, n),
        "F1": F1,
        "F2": F2,
        "F_I": np.minimum(F1, -F2),
        "F_I_d": rng.uniform(1, 10, n),
        "F1_d": rng.normal(5, 10, n),  # any target: the belief is exact, so the bound holds
    }
    return RunLog(cols, 1e-3)


@pytest.mark.parametrize("seed", range(3))
def test_an_exact_belief_never_fails_the_own_bound(seed: int) -> None:
    rng = np.random.default_rng(300 + seed)
    params = Params(m1=rng.uniform(0.2, 3), m2=rng.uniform(0.2, 3), mo=rng.uniform(0.2, 3))
    log = _contact_log(rng, params)
    assert error_bound_excess_own(log, params=params) <= ROUNDING


def test_a_wrong_believed_mass_fails_the_own_bound_by_its_force_error() -> None:
    """The plant's object is 2 kg, the controller believes 1 kg: its F1^ is off by m1 dm a / m."""
    rng = np.random.default_rng(7)
    truth, belief = Params(mo=2.0), Params(mo=1.0)
    log = _contact_log(rng, truth)
    F1_b, F2_b = believed_contact_forces(log, belief)
    belief_error = np.abs(np.minimum(F1_b, -F2_b) - log.columns["F_I"])
    excess = error_bound_excess_own(log, params=belief)
    assert 0.0 < excess <= float(np.max(belief_error)) + 1e-12


def test_the_estimate_is_the_belief_when_it_is_logged() -> None:
    rng = np.random.default_rng(8)
    log = _contact_log(rng, Params())
    cols = dict(log.columns, est_mo=np.ones(len(log)), est_F1=log.columns["F1"] + 2.0)
    cols["est_F2"] = log.columns["F2"]
    F1_b, F2_b = believed_contact_forces(dataclasses.replace(log, columns=cols), Params())
    assert np.array_equal(F1_b, cols["est_F1"]) and np.array_equal(F2_b, cols["est_F2"])


def test_rows_without_a_target_or_a_state_are_left_out() -> None:
    rng = np.random.default_rng(9)
    log = _contact_log(rng, Params(), n=20)
    cols = dict(log.columns)
    cols["F1_d"] = np.array(cols["F1_d"])
    cols["F1_d"][-1] = math.nan  # a failed run's last row
    cols["x_meas"] = np.array(cols["x_meas"])
    cols["x_meas"][3] = math.nan  # a bad measurement
    assert error_bound_excess_own(dataclasses.replace(log, columns=cols), params=Params()) <= ROUNDING
    cols["F1_d"][:] = math.nan
    assert math.isnan(error_bound_excess_own(dataclasses.replace(log, columns=cols), params=Params()))


# ---------------------------------------------------------------------------
# On closed-loop runs: holds on the paper's nominal runs, fails where the model is wrong
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("config", "controller"),
    [
        ("paper_nominal", "paper-desired"),
        ("paper_nominal", "paper-actual"),
        ("paper_nominal", "mpc"),
        ("paper_initial_error", "paper-actual"),  # 0.1 m behind, in contact throughout
        ("measurement_delay", "paper-actual-comp"),  # the delay compensation's prediction is the belief
        ("measurement_delay_estimated", "paper-desired-est"),  # the estimate's forces
    ],
)
def test_the_own_bound_holds_where_the_belief_is_exact(config: str, controller: str) -> None:
    sc = load_scenario(CONFIGS / f"{config}.yaml", ["duration=1.0"])
    m = augment_metrics(run_controller(sc, controller))
    assert m["separation_time"] == 0.0
    assert m["error_bound_excess"] <= ROUNDING and m["error_bound_excess_own"] <= ROUNDING


@pytest.mark.parametrize(
    ("config", "controller", "at_least"),
    [
        ("mass_error_adaptive", "paper-desired", 4.9),  # separated 3.9 s; its model keeps F1 on F1_d
        ("paper_exact", "paper-desired", 4.9),  # separated 0.34 s
        ("model_mismatch", "paper-actual", 1.0),  # never separates: the wrong mass alone
        ("measurement_delay", "paper-actual", 0.05),  # acts on a 30 ms old state
    ],
)
def test_the_own_bound_fails_where_the_model_is_wrong_while_the_papers_holds(
    config: str, controller: str, at_least: float
) -> None:
    """The paper's bound stays at rounding on every one of these runs; the controller-side one does not."""
    sc = load_scenario(CONFIGS / f"{config}.yaml", ["duration=2.0"])
    m = augment_metrics(run_controller(sc, controller))
    assert m["error_bound_excess"] <= ROUNDING
    assert m["error_bound_excess_own"] >= at_least
    assert m["error_bound_excess_own"] <= m["max_abs_interaction_force_error"]


def test_the_own_bound_is_in_the_registry_and_the_comparison_table() -> None:
    for key in ("error_bound_excess_own", "min_squeeze_margin", "min_squeeze_margin_steady"):
        assert is_registered(key) and key in REPORT_TABLE and spec(key).unit == "N"
    assert "min_grip_margin" != "min_squeeze_margin" and is_registered("min_grip_margin")


# ---------------------------------------------------------------------------
# The squeeze margin
# ---------------------------------------------------------------------------


def _step_log(F1: list[float], F2: list[float], min_F1: list[float], max_F2: list[float]) -> RunLog:
    n = len(F1)
    cols = {
        "t": np.arange(n) * 1e-3,
        "F1": np.array(F1, dtype=float),
        "F2": np.array(F2, dtype=float),
        "min_F1_step": np.array(min_F1, dtype=float),
        "max_F2_step": np.array(max_F2, dtype=float),
    }
    return RunLog(cols, 1e-3)


@pytest.mark.parametrize(
    ("F1", "F2", "min_F1", "max_F2", "grip", "expected"),
    [
        # a dip between samples that only the plant steps see
        ([5, 5, 5], [-5, -5, -5], [5, 0.3, 5], [-5, -5, -5], None, 0.3),
        # palm 2 is the weaker one at a plant step
        ([7, 7, 7], [-6, -6, -6], [7, 7, 7], [-6, -1.5, -6], None, 1.5),
        # a sample below every plant step of its period
        ([2, 7], [-6, -6], [7, 7], [-6, -6], None, 2.0),
        # a palm that let go: F_I = 0 -> not held
        ([5, 0, 5], [-5, -5, -5], [5, 0, 5], [-5, -5, -5], None, 0.0),
        # friction grip: m g / (2 mu) = 1 * 9.81 / (2 * 0.5) = 9.81 N of squeeze needed
        ([12, 12], [-12, -12], [12, 11], [-12, -12], (1.0, 0.5, 9.81), 11 - 9.81),
        # a failed run's last row has no plant step: left out
        ([5, 5, math.nan], [-5, -5, math.nan], [4, 4.5, math.nan], [-5, -5, math.nan], None, 4.0),
    ],
)
def test_min_squeeze_margin_table(
    F1: list[float],
    F2: list[float],
    min_F1: list[float],
    max_F2: list[float],
    grip: tuple[float, float, float] | None,
    expected: float,
) -> None:
    assert min_squeeze_margin(_step_log(F1, F2, min_F1, max_F2), grip) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_squeeze_margin_positive_means_the_friction_holds(seed: int) -> None:
    """A positive squeeze margin implies a positive friction capacity margin: mu (F1 - F2) > m g."""
    rng = np.random.default_rng(400 + seed)
    mo, mu, g = rng.uniform(0.1, 3), rng.uniform(0.1, 1.5), 9.81
    F1, F2 = rng.uniform(0, 40, 200), -rng.uniform(0, 40, 200)
    margin = np.minimum(F1, -F2) - least_holding_squeeze((mo, mu, g))
    held = margin > 0
    assert np.all(mu * (F1 - F2)[held] - mo * g > 0)


def test_squeeze_margin_steady_skips_the_zero_force_start() -> None:
    log = _step_log([0, 5, 5, 5], [0, -5, -5, -5], [0, 4, 4.5, 5], [0, -5, -5, -4.8])
    assert min_squeeze_margin(log) == 0.0 and math.copysign(1, min_squeeze_margin(log)) == 1
    assert min_squeeze_margin(log, after=1e-3) == pytest.approx(4.0)
    assert math.isnan(min_squeeze_margin(log, after=1.0))


def test_squeeze_margin_on_runs() -> None:
    """A separated run's margin after the transient is 0 (a palm let go); a nominal one keeps ~F_I_d."""
    short = ["duration=1.5"]
    sep = run_controller(load_scenario(CONFIGS / "mass_error_adaptive.yaml", short), "paper-desired")
    nominal = run_controller(load_scenario(CONFIGS / "paper_nominal.yaml", short), "paper-actual")
    assert sep.metrics["min_squeeze_margin_steady"] <= 0.0 < nominal.metrics["min_squeeze_margin_steady"]
    assert nominal.metrics["min_squeeze_margin_steady"] == pytest.approx(5.0, abs=0.1)
    assert nominal.metrics["min_squeeze_margin"] == 0.0  # both palms start at zero force
