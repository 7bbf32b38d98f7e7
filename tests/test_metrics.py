"""Metrics from logs: slip under Coulomb friction, role swaps, settling, the error bound."""

import math

import numpy as np
import pytest

from mpc_push.metrics.compute import role_swaps, settling_time, slip_metrics


def test_no_slip_when_the_squeeze_carries_the_weight() -> None:
    F = np.full(1000, 10.0)  # mu (F1 - F2) = 0.5 * 20 = 10 N >= m_o g = 9.81 N
    m = slip_metrics(F, -F, 1e-3, mo=1.0, mu=0.5, gravity=9.81)
    assert m["slip_time"] == 0.0 and m["slip_distance"] == 0.0 and math.isnan(m["slip_onset"])
    assert m["min_grip_margin"] == pytest.approx(10.0 - 9.81)


def test_slip_distance_matches_constant_deceleration_free_fall() -> None:
    dt, T = 1e-4, 0.5
    F = np.full(int(T / dt), 4.0)  # capacity 4 N < 9.81 N: net downward 5.81 m/s^2
    m = slip_metrics(F, -F, dt, mo=1.0, mu=0.5, gravity=9.81)
    a = 9.81 - 4.0
    assert m["slip_time"] == pytest.approx(T)
    assert m["slip_distance"] == pytest.approx(0.5 * a * T * T, rel=2e-3)
    assert m["grip_deficit_time"] == pytest.approx(T)
    assert m["slip_onset"] == 0.0


def test_slip_stops_when_grip_returns() -> None:
    dt = 1e-3
    F = np.concatenate([np.full(100, 0.0), np.full(900, 30.0)])  # 0.1 s free fall, then strong grip
    m = slip_metrics(F, -F, dt, mo=1.0, mu=0.5, gravity=9.81)
    # falls 0.1 s (v = 0.981 m/s), then decelerates at 30 - 9.81 = 20.19 m/s^2: stops in ~0.049 s
    assert m["slip_time"] == pytest.approx(0.1 + 0.981 / 20.19, abs=2e-3)
    expected = 0.5 * 9.81 * 0.1**2 + 0.981**2 / (2 * 20.19)
    assert m["slip_distance"] == pytest.approx(expected, rel=0.03)


def test_role_swaps_and_settling() -> None:
    t = np.linspace(0, 4, 4001)
    a = -np.sin(np.pi * t)
    F1 = 5 + np.maximum(a, 0)
    F2 = -5 + np.minimum(a, 0)
    assert role_swaps(F1, F2) == 3
    err = np.exp(-2 * t)
    assert settling_time(t, err, 0.01) == pytest.approx(math.log(100) / 2, abs=2e-3)
    assert math.isnan(settling_time(t, np.ones_like(t), 0.01))
