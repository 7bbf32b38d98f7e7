"""The paper's math, checked numerically for random parameters and states; the same model as a plant."""

import math

import numpy as np
import pytest

from mpc_push.core import model
from mpc_push.core.model import Params
from mpc_push.errors import ParameterError, SimulationError
from mpc_push.plants.model_plant import ModelPlant
from mpc_push.plants.rigid import RigidPlant


def random_params(rng: np.random.Generator) -> Params:
    m = rng.uniform(0.2, 5.0, 3)
    bc = rng.uniform(0.0, 5.0, 4)
    return Params(m1=m[0], m2=m[1], mo=m[2], b1=bc[0], b2=bc[1], c1=bc[2], c2=bc[3])


CASES = [(random_params(np.random.default_rng(s)), np.random.default_rng(100 + s)) for s in range(25)]


@pytest.mark.parametrize(("p", "rng"), CASES)
def test_decoupling_law_gives_integrator_chains(p: Params, rng: np.random.Generator) -> None:
    x = rng.normal(size=4) * [1, 2, 10, 10]
    v = rng.normal(size=2) * [50, 100]
    u = model.decoupling_law(x, v, p)
    z = model.T_star(p) @ x
    zdot = model.T_star(p) @ (model.f(x, p) + model.g(p) @ u)  # d/dt (T* x), T* constant
    np.testing.assert_allclose(zdot, [z[1], z[2], v[0], v[1]], rtol=1e-11, atol=1e-10)
    # and the inverse map recovers v
    np.testing.assert_allclose(model.decoupled_input(x, u, p), v, rtol=1e-11, atol=1e-10)


@pytest.mark.parametrize(("p", "rng"), CASES)
def test_F1_agrees_with_newton_for_three_bodies(p: Params, rng: np.random.Generator) -> None:
    x = rng.normal(size=4) * [1, 2, 10, 10]
    xo, vo, tau1, tau2 = x
    F1, F2 = model.contact_forces(x, p)
    np.testing.assert_allclose(F1, model.output_matrix(p)[1] @ x, rtol=1e-13)
    a = model.object_acceleration(x, p)
    # palm 1, palm 2 and the object each obey Newton with the same acceleration
    np.testing.assert_allclose(p.m1 * a + p.b1 * vo + p.c1 * xo, tau1 - F1, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(p.m2 * a + p.b2 * vo + p.c2 * xo, tau2 - F2, rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(p.mo * a, F1 + F2, rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize(("p", "rng"), CASES[:10])
def test_Phi_inverse_and_determinants(p: Params, rng: np.random.Generator) -> None:
    np.testing.assert_allclose(model.Phi_inv(p) @ model.Phi(p), np.eye(2), atol=1e-13)
    np.testing.assert_allclose(np.linalg.det(model.Phi(p)), -1.0 / p.m, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.det(model.T_star(p)), -1.0 / p.m, rtol=1e-12)
    np.testing.assert_allclose(model.T_star_inv(p) @ model.T_star(p), np.eye(4), atol=1e-12)
    # Phi is the decoupling matrix: rows L_g L_f^2 h1 and L_g h2
    T = model.T_star(p)
    np.testing.assert_allclose(model.Phi(p), np.vstack([T[2] @ model.g(p), T[3] @ model.g(p)]), atol=1e-14)


@pytest.mark.parametrize(("p", "rng"), CASES[:10])
def test_lie_terms_are_derivatives_along_the_drift(p: Params, rng: np.random.Generator) -> None:
    x = rng.normal(size=4)
    T = model.T_star(p)
    fx = model.f(x, p)
    np.testing.assert_allclose(model.lie_terms(x, p), [T[2] @ fx, T[3] @ fx], rtol=1e-12, atol=1e-12)
    # erratum's explicit second row
    m, b, c = p.m, p.b, p.c
    br = (b / m) * x[1] + (c / m) * x[0] - (x[2] + x[3]) / m
    Lfh2 = (p.m1 * c - m * p.c1) / m * x[1] - (p.m1 * b - m * p.b1) / m * br
    Lf3h1 = -(c / m) * x[1] + (b / m) * br
    np.testing.assert_allclose(model.lie_terms(x, p), [Lf3h1, Lfh2], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("p", "rng"), CASES[:10])
def test_discrete_models_match_integration(p: Params, rng: np.random.Generator) -> None:
    from scipy.integrate import solve_ivp

    dt = 2e-3
    x = rng.normal(size=4)
    u = rng.normal(size=2) * 10
    Ad, Bd = model.discrete_x_model(p, dt)
    sol = solve_ivp(lambda t, y: model.f(y, p) + model.g(p) @ u, (0, dt), x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Ad @ x + Bd @ u, sol.y[:, -1], rtol=1e-9, atol=1e-11)
    # sampled z-model: v at the sample instant, u held -> exact z one period later
    v = model.decoupled_input(x, u, p)
    Az, Bz = model.discrete_z_model_sampled(p, dt)
    np.testing.assert_allclose(
        Az @ (model.T_star(p) @ x) + Bz @ v, model.T_star(p) @ sol.y[:, -1], rtol=1e-8, atol=1e-10
    )
    # with b = c = 0 the sampled model IS the ideal triple integrator + integrator
    p0 = p.replace(b1=0, b2=0, c1=0, c2=0)
    Az0, Bz0 = model.discrete_z_model_sampled(p0, dt)
    A, B = model.discrete_z_model(dt)
    np.testing.assert_allclose(Az0, A, atol=1e-12)
    np.testing.assert_allclose(Bz0, B, atol=1e-12)


def test_interaction_force_and_pull_demand() -> None:
    assert model.interaction_force(7.0, -5.0) == 5.0
    assert model.interaction_force(2.0, -5.0) == 2.0
    # eq. 4's closed form
    F1, F2 = 3.0, -8.0
    assert model.interaction_force(F1, F2) == pytest.approx((F1 - F2 - abs(F1 + F2)) / 2)
    assert model.pull_demand(3.0, 1.5) == 1.5
    assert model.pull_demand(-2.0, -1.0) == 2.0
    assert model.pull_demand(1.0, -1.0) == 0.0


def test_rest_start_has_zero_contact_force() -> None:
    p = Params(m1=1.3, m2=0.7, mo=2.0, b1=0.5, b2=1.5, c1=2.0, c2=3.0)
    tau = model.rest_actuator_forces(0.4, -0.2, p)
    F1, F2 = model.contact_forces([0.4, -0.2, *tau], p)
    assert F1 == pytest.approx(0.0, abs=1e-14) and F2 == pytest.approx(0.0, abs=1e-14)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"m1": 0.0}, "m1: mass must be >= 1e-06"),
        ({"mo": -1.0}, "mo: mass must be >= 1e-06"),
        ({"b2": -0.1}, "b2: must be >= 0"),
        ({"c1": float("nan")}, "c1: must be finite"),
        ({"m2": "1"}, "m2: expected a number"),
        ({"b1": True}, "b1: expected a number"),
    ],
)
def test_bad_params_are_rejected(kwargs: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        Params(**kwargs)


# -- the model as a plant (mpc_push.plants.model_plant) -----------------------------

P_DISTINCT = Params(m1=1.0, m2=1.5, mo=0.8, b1=2.0, b2=3.0, c1=5.0, c2=4.0)


def test_model_plant_steps_the_discrete_x_model_and_reports_its_contact_forces() -> None:
    p, dt = P_DISTINCT, 1e-3
    Ad, Bd = model.discrete_x_model(p, dt)
    rng = np.random.default_rng(3)
    plant = ModelPlant(p)
    x = np.array([0.2, -0.3, 1.5, -2.0])
    obs = plant.reset(0.0, x[0], x[1], x[2:])
    for k in range(50):
        F1, F2 = model.contact_forces(x, p)
        assert (obs.F1, obs.F2) == (F1, F2)
        assert obs.a_o == model.object_acceleration(x, p)
        assert obs.x1 == obs.x_o == obs.x2 == x[0] and obs.gap1 == obs.gap2 == 0.0
        assert obs.contact1 and obs.contact2 and obs.t == pytest.approx(k * dt, abs=1e-12)
        u = rng.normal(0.0, 200.0, 2)
        rep = plant.advance(x[2:], u, dt)
        assert rep.separated_time == rep.max_gap == 0.0 and rep.impacts == 0
        x = Ad @ x + Bd @ u
        np.testing.assert_array_equal(plant.state, x)  # bit for bit the controller's model
        obs = plant.observe(x[2:])


def test_model_plant_reports_pulls_and_the_substep_extremes() -> None:
    """Never separates: a palm driven away keeps touching with a negative F1, at every substep."""
    p, dt, h = P_DISTINCT, 1e-3, 1e-4
    whole, fine = ModelPlant(p, h), ModelPlant(p, h)
    for plant in (whole, fine):
        plant.reset(0.0, 0.0, 0.0, [2.0, -2.0])
    tau0, u = np.array([2.0, -2.0]), np.array([-8000.0, 500.0])  # palm 1 pulled hard
    rep = whole.advance(tau0, u, dt)
    F1s, F2s = [], []
    for j in range(10):
        o = fine.observe(tau0 + u * (j * h))
        F1s.append(o.F1)
        F2s.append(o.F2)
        fine.advance(tau0 + u * (j * h), u, h)
    o = fine.observe(tau0 + u * dt)
    F1s.append(o.F1)
    F2s.append(o.F2)
    np.testing.assert_allclose(whole.state, fine.state, rtol=0, atol=1e-12)
    assert rep.min_F1 == pytest.approx(min(F1s), abs=1e-12) and rep.min_F1 < -1.0  # a pull, reported
    assert rep.max_F2 == pytest.approx(max(F2s), abs=1e-12)
    end = whole.observe(tau0 + u * dt)
    assert end.contact1 and end.gap1 == 0.0 and end.F1 < -1.0


def test_model_plant_external_force_agrees_with_the_rigid_plant_in_contact() -> None:
    """While both palms stay on, the in-contact model with f_ext is the rigid plant's mode 'both'."""
    p, dt = P_DISTINCT, 1e-3
    exact, rigid = ModelPlant(p), RigidPlant(p)
    tau0, u, f = np.array([8.0, -6.0]), np.array([40.0, -30.0]), 1.5
    for plant in (exact, rigid):
        plant.reset(0.0, 0.1, 0.2, tau0)
    for k in range(30):
        tau = tau0 + u * (k * dt)
        a, b = exact.observe(tau, f_ext=f), rigid.observe(tau, f_ext=f)
        assert b.contact1 and b.contact2
        for name in ("x_o", "v_o", "a_o", "F1", "F2"):
            assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-9, abs=1e-9), (k, name)
        ra, rb = exact.advance(tau, u, dt, f_ext=f), rigid.advance(tau, u, dt, f_ext=f)
        assert ra.min_F1 == pytest.approx(rb.min_F1, rel=1e-9) and ra.max_F2 == pytest.approx(
            rb.max_F2, rel=1e-9
        )
    assert exact.observe(tau0, f_ext=f).a_o > exact.observe(tau0).a_o  # f_ext pushes along +x


def test_model_plant_bad_calls() -> None:
    plant = ModelPlant(P_DISTINCT)
    with pytest.raises(SimulationError, match="model plant: call reset"):
        plant.observe([0.0, 0.0])
    plant.reset(0.0, 0.0, 0.0, [0.0, 0.0])
    with pytest.raises(ParameterError, match="not a multiple of the plant timestep"):
        plant.advance([0.0, 0.0], [0.0, 0.0], 1.5e-4)
    with pytest.raises(SimulationError, match=r"model plant: non-finite tau0"):
        plant.advance([math.nan, 0.0], [0.0, 0.0], 1e-3)
    with pytest.raises(SimulationError, match="non-finite f_ext"):
        plant.observe([0.0, 0.0], f_ext=math.inf)
    with pytest.raises(ParameterError, match="params: expected Params"):
        ModelPlant({"m1": 1.0})  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="timestep: must be finite and > 0"):
        ModelPlant(P_DISTINCT, 0.0)
