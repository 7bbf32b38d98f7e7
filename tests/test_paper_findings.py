"""The paper's section 4 findings (docs/design.md section 2) on the shipped configs, rigid plant.

The runs are the shipped configs unchanged, shared with the other test files
through the session fixture ``shipped_run`` (tests/conftest.py).
"""

import math
from pathlib import Path

import numpy as np
import pytest

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@pytest.fixture
def run(shipped_run):
    """``run(config_stem, controller)``: the shipped run, computed once per session."""
    return lambda config, controller: shipped_run(CONFIGS / f"{config}.yaml", controller)


@pytest.mark.parametrize("controller", ["paper-desired", "paper-actual"])
def test_nominal_no_separation_and_push_only(run, controller: str) -> None:
    m = run("paper_nominal", controller).metrics
    assert m["separation_time"] == 0.0
    assert m["max_gap"] <= 1e-6
    assert m["min_F1"] >= 0.0 and m["max_F2"] <= 0.0
    assert m["max_pull_demand"] == pytest.approx(0.0, abs=1e-9)


def test_nominal_palms_swap_roles(run) -> None:
    r = run("paper_nominal", "paper-desired")
    c = r.log.columns
    # a_d = -sin(pi t): the accelerating palm changes at t = 1, 2, 3 s
    assert r.metrics["role_swaps"] >= 3
    for t_push1, t_push2 in [(1.5, 0.5), (3.5, 2.5)]:
        k1, k2 = int(t_push1 / 1e-3), int(t_push2 / 1e-3)
        assert c["F1"][k1] > -c["F2"][k1] + 1.0  # palm 1 accelerates the object, palm 2 holds F_I
        assert -c["F2"][k2] > c["F1"][k2] + 1.0
        assert c["F_I"][k1] == pytest.approx(5.0, rel=0.04)


def test_nominal_interaction_force_converges_first_order_with_small_errors(run) -> None:
    r = run("paper_nominal", "paper-desired")
    c, m = r.log.columns, r.metrics
    assert m["max_rel_interaction_force_error_steady"] < 0.04  # paper: < 4 % where palms swap
    # first order: F_I rises monotonically from 0 towards 5 N with time constant 1/50 s
    FI = c["F_I"][:200]
    assert FI[0] == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.diff(FI[:100]) > -1e-9)
    k_tau = int(round(0.02 / 1e-3))
    assert FI[k_tau] / 5.0 == pytest.approx(1 - math.exp(-1), abs=0.05)


def test_nominal_tracking_errors_are_small(run) -> None:
    m = run("paper_nominal", "paper-desired").metrics
    assert m["max_abs_position_error"] < 0.01 * 1.0  # paper: about 1 % of the amplitude
    assert m["max_abs_velocity_error"] < 0.02 * math.pi  # paper: about 2 % of the peak speed


def test_initial_error_desired_planner_pulls_and_separates(run) -> None:
    m = run("paper_initial_error", "paper-desired").metrics
    assert m["max_pull_demand"] > 1.0
    assert m["separation_time"] > 0.0 and m["max_gap"] > 1e-4
    assert m["min_F1"] >= 0.0 and m["max_F2"] <= 0.0  # the plant never pulls


def test_initial_error_actual_planner_demands_no_pull_and_converges(run) -> None:
    m = run("paper_initial_error", "paper-actual").metrics
    assert m["max_pull_demand"] == pytest.approx(0.0, abs=1e-9)
    assert m["separation_time"] == 0.0
    assert m["position_settling_time"] < 0.6  # paper: about 0.5 s


# --- the MPC on the same configs ------------------------------------------------------


def test_mpc_nominal_holds_the_grip_and_tracks_like_the_paper_law(run) -> None:
    m = run("paper_nominal", "mpc").metrics
    ref = run("paper_nominal", "paper-desired").metrics
    assert m["separation_time"] == 0.0 and m["max_pull_demand"] == 0.0
    assert m["max_rel_interaction_force_error_steady"] <= 0.01
    assert m["max_abs_position_error"] <= 2.0 * ref["max_abs_position_error"]
    assert m["controller.fallback_total"] == 0.0


def test_mpc_initial_error_never_separates_and_converges_within_half_a_second(run) -> None:
    m = run("paper_initial_error", "mpc").metrics
    assert m["separation_time"] == 0.0 and m["max_gap"] == 0.0
    assert m["max_pull_demand"] == 0.0
    assert m["min_F1"] >= 0.0 and m["max_F2"] <= 0.0
    assert m["position_settling_time"] <= 0.5  # |e_x| < 1 % of the amplitude from then on
    assert run("paper_initial_error", "paper-desired").metrics["separation_time"] > 0.0
