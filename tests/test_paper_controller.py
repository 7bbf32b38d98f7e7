"""The paper's controller on the exact in-contact model (no plant needed)."""

import math

import numpy as np
import pytest

from mpc_push.controllers.base import Measurement
from mpc_push.controllers.paper import PaperController, PaperSettings, motion_gains
from mpc_push.core import model
from mpc_push.core.model import Params
from mpc_push.core.task import Task
from mpc_push.core.trajectories import SineTrajectory
from mpc_push.errors import SimulationError

P = Params()
TASK = Task(SineTrajectory(amplitude=1.0, frequency=0.5), 5.0)
DT = 1e-3


def closed_loop(ctrl, x0, tau0, steps, p=P):
    """Run ``ctrl`` on the exact sampled in-contact model ``x[k+1] = Ad x + Bd u``."""
    Ad, Bd = model.discrete_x_model(p, DT)
    x = np.array([x0[0], x0[1], *tau0])
    ctrl.reset(0.0, Measurement(x[0], x[1]), tau0)
    rows = []
    for k in range(steps):
        cmd = ctrl.step(k * DT, Measurement(x[0], x[1]))
        np.testing.assert_allclose(cmd.tau, x[2:], atol=1e-12)  # controller's own tau = actuator
        F1, F2 = model.contact_forces(x, p)
        rows.append((k * DT, x[0], x[1], F1, F2, cmd.info["F1_d"], cmd.info["pull_demand"]))
        x = Ad @ x + Bd @ cmd.u
    return np.array(rows)


def test_motion_gains_place_the_poles() -> None:
    k0, k1, k2 = motion_gains((-20.0, -20.0, -20.0))
    assert (k0, k1, k2) == pytest.approx((8000.0, 1200.0, 60.0))
    k0, k1, k2 = motion_gains((-1.0, -2.0, -3.0))
    np.testing.assert_allclose(np.sort(np.roots([1, k2, k1, k0]).real), [-3, -2, -1], atol=1e-9)


def test_nominal_tracking_and_first_order_force_convergence() -> None:
    ctrl = PaperController(P, TASK, DT, PaperSettings())
    x0 = (0.0, float(TASK.reference(0.0).v))
    r = closed_loop(ctrl, x0, model.rest_actuator_forces(*x0, P), 4000)
    t, xo, F1, F2, F1d = r[:, 0], r[:, 1], r[:, 3], r[:, 4], r[:, 5]
    ref = TASK.reference(t)
    assert np.max(np.abs(ref.x - xo)) < 1e-3  # exact model: tiny sampling error only
    # F1 approaches F1_d like a first-order system with pole -50: after 5 time constants e^-5
    e1 = F1d - F1
    k = int(round(5 * (1 / 50) / DT))
    assert abs(e1[k]) < 1.2 * math.exp(-5) * abs(e1[0])
    assert np.max(np.abs(e1[500:])) < 0.05
    FI = np.minimum(F1, -F2)
    assert np.max(np.abs(FI[500:] - 5.0)) / 5.0 < 0.04
    assert np.all(F1[10:] > 0) and np.all(F2[10:] < 0)


def test_desired_planner_demands_a_pull_with_large_initial_error() -> None:
    x0 = (-0.5, float(TASK.reference(0.0).v) - 1.0)
    tau0 = model.rest_actuator_forces(*x0, P)
    desired = closed_loop(PaperController(P, TASK, DT, PaperSettings(planner="desired")), x0, tau0, 1000)
    actual = closed_loop(PaperController(P, TASK, DT, PaperSettings(planner="actual")), x0, tau0, 1000)
    assert np.max(desired[:, 6]) > 1.0  # N of pull asked for
    assert np.max(actual[:, 6]) == pytest.approx(0.0, abs=1e-9)  # from the very first step


def test_non_finite_measurement_ends_the_run_naming_step_and_time() -> None:
    ctrl = PaperController(P, TASK, DT)
    ctrl.reset(0.0, Measurement(0.0, 0.0), [0.0, 0.0])
    ctrl.step(0.0, Measurement(0.0, 0.0))
    with pytest.raises(SimulationError, match=r"non-finite measurement .* step 1, t = 0.001 s"):
        ctrl.step(0.001, Measurement(float("nan"), 0.0))


def test_delay_compensation_recovers_the_undelayed_commands_on_the_model() -> None:
    """With an exact model, predicting a d-step-old measurement through the controller's own
    last d commands gives the present state: the command sequence equals the undelayed one."""
    d = 25
    Ad, Bd = model.discrete_x_model(P, DT)
    x0 = (-0.05, float(TASK.reference(0.0).v) - 0.2)
    tau0 = model.rest_actuator_forces(*x0, P)
    runs = {}
    for delay, comp in ((0, 0), (d, d)):
        ctrl = PaperController(P, TASK, DT, PaperSettings(planner="actual", delay_compensation=comp))
        x = np.array([*x0, *tau0])
        seen = [Measurement(x[0], x[1])]
        ctrl.reset(0.0, seen[0], tau0)
        us = []
        for k in range(600):
            seen.append(Measurement(x[0], x[1]))
            meas = seen[max(0, len(seen) - 1 - delay)] if k else seen[0]
            cmd = ctrl.step(k * DT, meas)
            us.append(cmd.u)
            x = Ad @ x + Bd @ cmd.u
        runs[delay] = np.array(us)
    np.testing.assert_allclose(runs[d], runs[0], rtol=1e-7, atol=1e-6)


def test_delay_compensation_is_validated() -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="greater than or equal to 0"):
        PaperSettings(delay_compensation=-1)


def test_law_is_the_step_without_state() -> None:
    ctrl = PaperController(P, TASK, DT, PaperSettings(planner="actual"))
    x0 = (0.01, float(TASK.reference(0.0).v))
    tau0 = model.rest_actuator_forces(*x0, P)
    x = np.array([*x0, *tau0])
    ctrl.reset(0.0, Measurement(*x0), tau0)
    u_law, info_law = ctrl.law(0.0, x, Measurement(*x0))
    u_again, _ = ctrl.law(0.0, x, Measurement(*x0))
    assert np.array_equal(u_law, u_again)  # nothing changed
    cmd = ctrl.step(0.0, Measurement(*x0))
    assert np.array_equal(cmd.u, u_law)
    assert {k: cmd.info[k] for k in info_law} == info_law
    # any state, e.g. one the caller predicted: tau comes from x, not from the controller
    y = x + np.array([0.0, 0.0, 1.0, -1.0])
    assert not np.array_equal(ctrl.law(0.0, y, Measurement(*x0))[0], u_law)


def _next_forces_ode(x: np.ndarray, u: np.ndarray, f: float, p: Params = P) -> tuple[float, float]:
    """``(F1, F2)`` one period ahead with the constant force ``f`` on the object, from the bodies.

    In contact the three bodies move as one: ``m a = tau1 + tau2 + f - b v - c x``, ``tau' = u``
    (so ``x_f = [x, v, tau1, tau2 + f]`` follows the x-model); palm 1's balance gives
    ``F1 = tau1 - m1 a - b1 v - c1 x`` and the object's ``F2 = m_o a - F1 - f``.
    """
    Ad, Bd = model.discrete_x_model(p, DT)
    xn = Ad @ (x + np.array([0.0, 0.0, 0.0, f])) + Bd @ u
    xo, vo, tau1 = xn[0], xn[1], xn[2]
    a = (xn[2] + xn[3] - p.b * vo - p.c * xo) / p.m
    F1 = tau1 - p.m1 * a - p.b1 * vo - p.c1 * xo
    return float(F1), float(p.mo * a - F1 - f)


def test_logged_pull_demand_holds_the_identified_external_force() -> None:
    """With an estimator, ``pull_demand`` is predicted with the identified force ``f_ext``."""
    # a force of -8 N holds the object back: the paper law, which does not know of it, leaves
    # -F2 = F1 + f - m_o a below zero, a pull only a prediction that holds f shows
    f_true = -8.0
    noise = {"position": 1e-4, "velocity": 1e-3, "force": None}
    ctrl = PaperController(P, TASK, DT, PaperSettings(planner="actual", estimator={"noise": noise}))
    Ad, Bd = model.discrete_x_model(P, DT)
    x0 = (0.0, float(TASK.reference(0.0).v))
    tau0 = model.rest_actuator_forces(*x0, P)
    x = np.array([*x0, *tau0])
    ctrl.reset(0.0, Measurement(x[0], x[1]), tau0)
    shift = np.array([0.0, 0.0, 0.0, f_true])
    moved = 0
    for k in range(1500):
        cmd = ctrl.step(k * DT, Measurement(x[0], x[1]))
        e = ctrl.estimate
        fe = e.f_ext if math.isfinite(e.f_ext) else 0.0
        xe = np.array([e.x_o, e.v_o, *cmd.tau])
        F1, F2 = _next_forces_ode(xe, cmd.u, fe)
        assert cmd.info["pull_demand"] == pytest.approx(max(F2, -F1, 0.0), abs=1e-9)
        G1, G2 = _next_forces_ode(xe, cmd.u, 0.0)  # what the log held before: the force left out
        moved += abs(max(G2, -G1, 0.0) - max(F2, -F1, 0.0)) > 1e-3
        x = Ad @ (x + shift) + Bd @ cmd.u - shift
    assert abs(fe - f_true) < 0.3  # identified, so the check above had a force to hold
    assert moved > 0  # steps whose pull without f would differ: the force matters to the log


def test_pull_demand_without_an_estimator_is_the_model_prediction() -> None:
    """No estimator: exactly the x-model's next forces, no force term (bit for bit as before)."""
    ctrl = PaperController(P, TASK, DT, PaperSettings(planner="desired"))
    x0 = (-0.5, float(TASK.reference(0.0).v) - 1.0)
    tau0 = model.rest_actuator_forces(*x0, P)
    nf = ctrl.next_forces
    r = closed_loop(ctrl, x0, tau0, 200)
    assert np.max(r[:, 6]) > 1.0
    ctrl.reset(0.0, Measurement(*x0), tau0)
    cmd = ctrl.step(0.0, Measurement(*x0))
    x = np.array([*x0, *tau0])
    F = nf.Fx @ x + nf.Fu @ cmd.u
    assert cmd.info["pull_demand"] == pytest.approx(max(F[1], -F[0], 0.0), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("mo", [None, 2.5], ids=["believed", "adopted"])
def test_scalar_law_is_the_matrix_law_on_random_states(mo) -> None:
    """The law in floats equals ``u = K x + beta v`` with ``v`` from ``z = T* x`` (eq. 15-21)
    in numpy, to rounding, on random states; after ``adopt_mass`` on the adopted model."""
    ctrl = PaperController(P, TASK, DT, PaperSettings(planner="actual"))
    ctrl.reset(0.0, Measurement(0.0, 0.0), [0.0, 0.0])
    if mo is not None:
        ctrl.adopt_mass(0.0, mo)
    p = ctrl.model_in_use
    T, (K, beta) = model.T_star(p), model.decoupling_gains(p)
    k0, k1, k2 = motion_gains(ctrl.settings.motion_poles)
    rng = np.random.default_rng(3)
    for _ in range(200):
        t = float(rng.uniform(0.0, 4.0))
        x = rng.normal(0.0, [0.5, 1.0, 20.0, 20.0])
        u, info = ctrl.law(t, x, Measurement(x[0], x[1]))
        z = T @ x
        xd, vd, ad, jd = TASK.reference_at(t)
        v1 = jd + k2 * (ad - z[2]) + k1 * (vd - z[1]) + k0 * (xd - z[0])
        assert info["v1"] == pytest.approx(v1, rel=1e-12, abs=1e-9)
        want = K @ x + beta @ np.array([info["v1"], info["v2"]])
        np.testing.assert_allclose(u, want, rtol=1e-12, atol=1e-9)
