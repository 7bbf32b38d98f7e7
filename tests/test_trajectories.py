"""Reference motions: closed-form derivatives against finite differences."""

import numpy as np
import pytest
from pydantic import ValidationError

from mpc_push.core.planner import plan_F1, planned_F2
from mpc_push.core.task import Task
from mpc_push.core.trajectories import MinJerkTrajectory, SineTrajectory

TRAJS = [
    SineTrajectory(amplitude=1.0, frequency=0.5),
    SineTrajectory(amplitude=0.3, frequency=2.0, phase=0.7, offset=-0.1),
    MinJerkTrajectory(start=-0.2, goal=0.5, duration=1.5, t_start=0.25),
]


@pytest.mark.parametrize("traj", TRAJS)
def test_derivatives_match_finite_differences(traj) -> None:
    t = np.linspace(0.3, 1.7, 41)
    h = 1e-5
    r, rp, rm = traj.sample(t), traj.sample(t + h), traj.sample(t - h)
    scale = max(1.0, float(np.max(np.abs(r.j))))
    np.testing.assert_allclose((rp.x - rm.x) / (2 * h), r.v, atol=1e-7 * scale)
    np.testing.assert_allclose((rp.v - rm.v) / (2 * h), r.a, atol=1e-7 * scale)
    np.testing.assert_allclose((rp.a - rm.a) / (2 * h), r.j, atol=1e-6 * scale)


def test_sine_frequency_is_in_hertz() -> None:
    tr = SineTrajectory(amplitude=2.0, frequency=0.5)
    assert float(tr.sample(0.5).x) == pytest.approx(2.0)  # quarter period of a 2 s period
    assert float(tr.sample(2.0).x) == pytest.approx(0.0, abs=1e-12)


def test_min_jerk_is_rest_to_rest() -> None:
    tr = MinJerkTrajectory(start=0.1, goal=0.6, duration=2.0, t_start=0.5)
    for t, x in [(0.0, 0.1), (0.5, 0.1), (2.5, 0.6), (9.0, 0.6)]:
        r = tr.sample(t)
        assert float(r.x) == pytest.approx(x)
        assert float(r.v) == pytest.approx(0.0, abs=1e-12)
        assert float(r.a) == pytest.approx(0.0, abs=1e-12)
    assert float(tr.sample(1.5).x) == pytest.approx(0.35)  # symmetric midpoint
    assert float(tr.sample(1.5).v) == pytest.approx(1.875 * 0.5 / 2.0)  # peak speed 15/8 d/T


def test_bad_trajectory_settings() -> None:
    with pytest.raises(ValidationError, match="greater than or equal to 0.000001"):
        MinJerkTrajectory(duration=0.0)
    with pytest.raises(ValidationError, match="Extra inputs"):
        SineTrajectory(amplitud=1.0)


def test_planner_eq21_and_its_derivative() -> None:
    mo, FI = 1.5, 5.0
    # accelerating in +x: palm 1 pushes m_o a extra, palm 2 keeps F_I
    p = plan_F1(2.0, 3.0, FI, 0.0, mo)
    assert p.F1_d == pytest.approx(FI + mo * 2.0) and p.dF1_d == pytest.approx(mo * 3.0)
    assert planned_F2(2.0, p.F1_d, mo) == pytest.approx(-FI)
    # decelerating: palm 1 keeps F_I, palm 2 pushes harder
    p = plan_F1(-2.0, 3.0, FI, 0.5, mo)
    assert p.F1_d == pytest.approx(FI) and p.dF1_d == pytest.approx(0.5)
    assert planned_F2(-2.0, p.F1_d, mo) == pytest.approx(-FI - mo * 2.0)
    # derivative against finite differences of the plan along a sine
    tr = SineTrajectory(amplitude=1.0, frequency=0.5)
    t = np.linspace(0.1, 3.9, 97)
    t = t[np.abs(np.sin(np.pi * t)) > 0.05]  # away from a = 0 kinks
    h = 1e-6
    for ti in t:
        r, rp, rm = tr.sample(ti), tr.sample(ti + h), tr.sample(ti - h)
        d = (plan_F1(float(rp.a), 0, FI, 0, mo).F1_d - plan_F1(float(rm.a), 0, FI, 0, mo).F1_d) / (2 * h)
        assert plan_F1(float(r.a), float(r.j), FI, 0, mo).dF1_d == pytest.approx(d, rel=1e-5, abs=1e-6)


def test_force_schedule_interpolates_with_slope() -> None:
    task = Task(SineTrajectory(), 5.0, schedule=((0.0, 5.0), (1.0, 7.0), (2.0, 7.0)))
    F, dF = task.force_reference(np.array([-1.0, 0.5, 1.5, 3.0]))
    np.testing.assert_allclose(F, [5.0, 6.0, 7.0, 7.0])
    np.testing.assert_allclose(dF, [0.0, 2.0, 0.0, 0.0])


def test_sampled_planner_derivative_is_the_secant_across_the_kink() -> None:
    mo, dt = 2.0, 1e-3
    # a rounding-level negative acceleration with a large jerk: the branch switches within the period
    p = plan_F1(-1e-17, 5000.0, 5.0, 0.0, mo, dt)
    assert p.dF1_d == pytest.approx(mo * 5000.0, rel=1e-9)
    # crossing mid-period: only the part above zero counts
    p = plan_F1(-2.0, 4000.0, 5.0, 0.0, mo, dt)  # a goes -2 -> +2
    assert p.dF1_d == pytest.approx(0.5 * mo * 4.0 / dt)
    # away from the kink it is the continuous derivative
    assert plan_F1(3.0, 7.0, 5.0, 1.0, mo, dt).dF1_d == pytest.approx(mo * 7.0 + 1.0)
    assert plan_F1(-3.0, 7.0, 5.0, 1.0, mo, dt).dF1_d == pytest.approx(1.0)


@pytest.mark.parametrize("traj", TRAJS)
def test_scalar_fast_path_equals_the_vectorised_sample(traj) -> None:
    for t in np.linspace(-0.5, 3.0, 57):
        np.testing.assert_allclose(
            traj.sample_at(float(t)), [float(v) for v in traj.sample(t)], rtol=1e-13, atol=1e-13
        )
    task = Task(traj, 5.0, schedule=((0.0, 5.0), (1.0, 7.0)))
    for t in (-1.0, 0.5, 2.0):
        F, dF = task.force_reference(t)
        assert task.force_reference_at(t) == pytest.approx((float(F), float(dF)))
