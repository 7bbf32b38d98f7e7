"""Tests of the rigid truth plant (unilateral contacts, separation, impacts)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mpc_push.core import model
from mpc_push.core.model import Params
from mpc_push.errors import ParameterError, SimulationError
from mpc_push.plants.base import GAP_TOLERANCE, Plant
from mpc_push.plants.rigid import RigidPlant

# Distinct values everywhere so that a swapped index or parameter shows.
P = Params(m1=1.0, m2=1.5, mo=0.8, b1=2.0, b2=3.0, c1=5.0, c2=4.0)
H = 1e-4  # plant substep [s]


def free_response(m: float, b: float, c: float, F: float, x0: float, v0: float, t):
    """Exact ``(x, v, a)`` of ``m x'' + b x' + c x = F`` (constant F, distinct roots)."""
    r1, r2 = np.roots([m, b, c]).astype(complex)
    xp = F / c
    # x = xp + C1 e^{r1 t} + C2 e^{r2 t}
    C2 = (v0 - r1 * (x0 - xp)) / (r2 - r1)
    C1 = (x0 - xp) - C2
    t = np.asarray(t, dtype=float)
    e1, e2 = np.exp(r1 * t), np.exp(r2 * t)
    x = xp + C1 * e1 + C2 * e2
    v = C1 * r1 * e1 + C2 * r2 * e2
    a = C1 * r1**2 * e1 + C2 * r2**2 * e2
    return x.real, v.real, a.real


def knots_schedule(t_knots, tau1_knots, tau2: float):
    """Piecewise-linear actuator forces [N] as a function of time [s]."""

    def tau(t: float) -> np.ndarray:
        return np.array([np.interp(t, t_knots, tau1_knots), tau2])

    return tau


def separation_schedule(peak: float = 20.0, low: float = -12.0):
    """Squeeze, palm 1 pulled away (separates), then driven back (re-impact)."""
    return knots_schedule([0.0, 0.05, 0.08, 0.14, 0.17, 1.0], [2.0, 2.0, low, low, peak, peak], -2.0)


def run_schedule(plant: RigidPlant, tau, T: float, dt: float):
    """Advance with per-period ramps through ``tau``; return states, reports."""
    plant.reset(0.0, 0.0, 0.0, tau(0.0))
    states, reports = [], []
    for i in range(round(T / dt)):
        a, b = tau(i * dt), tau((i + 1) * dt)
        reports.append(plant.advance(a, (b - a) / dt, dt))
        states.append(plant.state)
    return np.array(states), reports


def test_is_a_plant() -> None:
    plant = RigidPlant(P)
    assert isinstance(plant, Plant) and plant.type == "rigid"


# 1 -------------------------------------------------------------------------


def test_static_squeeze_is_exact_and_motionless() -> None:
    p = Params(m1=1.0, m2=1.5, mo=0.8, b1=0.0, b2=0.0, c1=0.0, c2=0.0)
    plant = RigidPlant(p, H)
    obs = plant.reset(0.0, 0.3, 0.0, [3.0, -3.0])
    assert obs.contact1 and obs.contact2
    for _ in range(100):
        rep = plant.advance([3.0, -3.0], [0.0, 0.0], 0.01)
        assert rep.separated_time == 0.0 and rep.max_gap == 0.0 and rep.impacts == 0
        assert rep.min_F1 == pytest.approx(3.0, abs=1e-12)
        assert rep.max_F2 == pytest.approx(-3.0, abs=1e-12)
    obs = plant.observe([3.0, -3.0])
    assert plant.t == pytest.approx(1.0, abs=1e-12)
    assert obs.F1 == pytest.approx(3.0, abs=1e-12)
    assert obs.F2 == pytest.approx(-3.0, abs=1e-12)
    assert obs.a_o == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(plant.state, [0.3, 0.0, 0.3, 0.0, 0.3, 0.0], rtol=0, atol=1e-12)
    assert obs.gap1 == 0.0 and obs.gap2 == 0.0


# 2 -------------------------------------------------------------------------


def test_common_acceleration_forces_match_in_contact_model() -> None:
    plant = RigidPlant(P, H)
    tau0, u = np.array([8.0, -3.0]), np.array([40.0, -15.0])
    obs = plant.reset(0.0, 0.1, 0.2, tau0)
    for k in range(21):
        tau = tau0 + u * (k * 1e-3)
        if k:
            rep = plant.advance(tau - u * 1e-3, u, 1e-3)
            assert rep.separated_time == 0.0 and rep.impacts == 0
            obs = plant.observe(tau)
        assert obs.contact1 and obs.contact2
        x, v = obs.x_o, obs.v_o
        a = (tau.sum() - P.b * v - P.c * x) / P.m
        assert obs.a_o == pytest.approx(a, rel=1e-12, abs=1e-12)
        assert obs.F1 == pytest.approx(tau[0] - P.b1 * v - P.c1 * x - P.m1 * a, rel=1e-12)
        assert obs.F2 == pytest.approx(tau[1] - P.b2 * v - P.c2 * x - P.m2 * a, rel=1e-12)
        F1, F2 = model.contact_forces([x, v, *tau], P)
        assert obs.F1 == pytest.approx(F1, rel=1e-12)
        assert obs.F2 == pytest.approx(F2, rel=1e-12)
        assert obs.a_o == pytest.approx(model.object_acceleration([x, v, *tau], P), rel=1e-12)
        # object: mo a = F1 + F2
        assert P.mo * obs.a_o == pytest.approx(obs.F1 + obs.F2, rel=1e-12, abs=1e-12)
    assert obs.v_o > 0.2  # it really accelerated


def test_report_extremes_are_the_substep_forces_and_gaps() -> None:
    """``min_F1``/``max_F2``/``max_gap`` of one call = extremes over its substep points."""
    tau = separation_schedule()
    whole, fine = RigidPlant(P, H), RigidPlant(P, H)
    whole.reset(0.0, 0.0, 0.0, tau(0.0))
    fine.reset(0.0, 0.0, 0.0, tau(0.0))
    dt, checked = 1e-3, 0
    for i in range(300):
        t0 = i * dt
        a, b = tau(t0), tau(t0 + dt)
        u = (b - a) / dt
        rep = whole.advance(a, u, dt)
        o = fine.observe(a)
        F1s, F2s, gaps, seps, hits = [o.F1], [o.F2], [], 0, 0
        for j in range(10):
            r = fine.advance(a + u * (j * H), u, H)
            o = fine.observe(a + u * ((j + 1) * H))
            F1s.append(o.F1)
            F2s.append(o.F2)
            gaps.append(max(o.gap1, o.gap2))
            seps += max(o.gap1, o.gap2) > GAP_TOLERANCE
            hits += r.impacts
        np.testing.assert_allclose(whole.state, fine.state, rtol=0, atol=1e-12)
        assert rep.impacts == hits
        assert rep.min_F1 == pytest.approx(min(F1s), abs=1e-9)
        assert rep.max_F2 == pytest.approx(max(F2s), abs=1e-9)
        assert rep.max_gap == pytest.approx(max(gaps), abs=1e-12)
        assert rep.separated_time == pytest.approx(seps * H, abs=1e-12)
        checked += rep.min_F1 > 0.0 and rep.max_F2 < 0.0
    assert checked > 50  # periods in full contact with non-trivial forces


# 3 -------------------------------------------------------------------------


def test_palm_driven_away_separates_and_moves_on_its_own() -> None:
    plant = RigidPlant(P, H)
    tau = [-20.0, -1.0]
    obs = plant.reset(0.0, 0.0, 0.0, tau)
    assert not obs.contact1 and obs.contact2
    assert obs.F1 == 0.0
    t = [0.0]
    gaps, sep = [obs.gap1], 0.0
    for k in range(1, 301):
        rep = plant.advance(tau, [0.0, 0.0], 1e-3)
        sep += rep.separated_time
        assert rep.min_F1 == 0.0 and rep.impacts == 0
        obs = plant.observe(tau)
        assert obs.F1 == 0.0 and not obs.contact1 and obs.contact2
        assert obs.gap2 == 0.0
        t.append(k * 1e-3)
        gaps.append(obs.gap1)
        # palm 1 on its own; object + palm 2 as one body of mass m2 + mo
        x1, v1, _ = free_response(P.m1, P.b1, P.c1, tau[0], 0.0, 0.0, t[-1])
        xo, vo, ao = free_response(P.m2 + P.mo, P.b2, P.c2, tau[1], 0.0, 0.0, t[-1])
        assert obs.x1 == pytest.approx(x1, abs=1e-9) and obs.v1 == pytest.approx(v1, abs=1e-9)
        assert obs.x_o == pytest.approx(xo, abs=1e-9) and obs.v_o == pytest.approx(vo, abs=1e-9)
        assert obs.gap1 == pytest.approx(xo - x1, abs=1e-9)
        assert obs.F2 == pytest.approx(P.mo * ao, abs=1e-9)
        assert obs.F2 < 0.0
    assert np.all(np.diff(gaps) > 0.0)
    assert gaps[-1] > 0.1
    assert sep > 0.29


def test_both_palms_pulling_leave_the_object_free() -> None:
    plant = RigidPlant(P, H)
    obs = plant.reset(0.0, 0.0, 0.5, [-10.0 + P.b1 * 0.5, 10.0 + P.b2 * 0.5])
    assert not obs.contact1 and not obs.contact2 and obs.F1 == 0.0 and obs.F2 == 0.0
    plant.advance([-10.0 + P.b1 * 0.5, 10.0 + P.b2 * 0.5], [0.0, 0.0], 0.1)
    obs = plant.observe([0.0, 0.0])
    assert obs.v_o == pytest.approx(0.5, abs=1e-14) and obs.a_o == 0.0  # constant velocity
    assert obs.x_o == pytest.approx(0.05, abs=1e-13)
    assert obs.gap1 > 0.0 and obs.gap2 > 0.0


# 4 -------------------------------------------------------------------------


def test_momentum_balance_through_separation_and_reimpact() -> None:
    plant = RigidPlant(P, H)
    tau = separation_schedule()

    def net_force(s: np.ndarray, t: float) -> float:
        x1, v1, _, _, x2, v2 = s
        return float(tau(t).sum() - P.b1 * v1 - P.c1 * x1 - P.b2 * v2 - P.c2 * x2)

    def momentum(s: np.ndarray) -> float:
        return P.m1 * s[1] + P.mo * s[3] + P.m2 * s[5]

    plant.reset(0.0, 0.0, 0.0, tau(0.0))
    s = plant.state
    p0, impulse = momentum(s), 0.0
    impacts = separated = 0.0
    modes = set()
    for i in range(round(0.4 / H)):
        t0, t1 = i * H, (i + 1) * H
        a = tau(t0)
        rep = plant.advance(a, (tau(t1) - a) / H, H)
        s_new = plant.state
        if rep.impacts:
            # the state jumps at the end of this substep: the free motion
            # before the jump is represented by the start value only
            impulse += H * net_force(s, t0)
        else:
            impulse += 0.5 * H * (net_force(s, t0) + net_force(s_new, t1))
        impacts += rep.impacts
        separated += rep.separated_time
        modes.add(plant.mode)
        s = s_new
    assert impacts == 1 and separated > 0.1
    assert {"both", "only2"} <= modes
    assert momentum(s) - p0 == pytest.approx(impulse, abs=1e-6)
    assert abs(impulse) > 0.1  # the balance is not trivially 0 = 0


# 5 -------------------------------------------------------------------------


def test_agrees_with_in_contact_ode_while_contact_persists() -> None:
    plant = RigidPlant(P, H)
    tau0, u = np.array([6.0, -4.0]), np.array([30.0, -10.0])
    x0, v0 = 0.05, -0.1
    plant.reset(0.0, x0, v0, tau0)
    T, dt = 0.2, 1e-3
    times, xs = [], []
    for k in range(round(T / dt)):
        rep = plant.advance(tau0 + u * (k * dt), u, dt)
        assert rep.separated_time == 0.0 and rep.impacts == 0 and rep.min_F1 > 0.0 and rep.max_F2 < 0.0
        times.append((k + 1) * dt)
        xs.append(plant.state)
    xs = np.array(xs)
    assert plant.contact == (True, True)

    def rhs(t, y):  # eq. 5: m x'' + b x' + c x = tau1 + tau2
        return [y[1], ((tau0 + u * t).sum() - P.b * y[1] - P.c * y[0]) / P.m]

    sol = solve_ivp(rhs, (0.0, T), [x0, v0], t_eval=times, rtol=1e-10, atol=1e-13, method="DOP853")
    np.testing.assert_allclose(xs[:, 2], sol.y[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(xs[:, 3], sol.y[1], rtol=0, atol=1e-9)
    for col in (0, 4):  # glued bit for bit
        np.testing.assert_array_equal(xs[:, col], xs[:, 2])
        np.testing.assert_array_equal(xs[:, col + 1], xs[:, 3])
    assert abs(xs[-1, 2] - x0) > 1e-3


def test_long_call_equals_many_short_calls() -> None:
    """Segmenting (MAX_SEGMENT substeps) and restarts at call boundaries change nothing."""
    # linear within each 0.05 s, so 1 ms calls and 0.05 s calls see the same input
    lin = knots_schedule([0.0, 0.05, 0.1, 0.15, 0.2, 0.3], [2.0, 2.0, -12.0, -12.0, 20.0, 20.0], -2.0)
    sb, rb = run_schedule(RigidPlant(P, H), lin, 0.3, 1e-3)
    sc, rc = run_schedule(RigidPlant(P, H), lin, 0.3, 0.05)
    np.testing.assert_allclose(sc, sb[49::50], rtol=0, atol=1e-12)
    assert sum(r.impacts for r in rc) == sum(r.impacts for r in rb) == 1
    assert sum(r.separated_time for r in rc) == pytest.approx(sum(r.separated_time for r in rb), abs=1e-12)
    assert min(r.min_F1 for r in rc) == 0.0


# 6 -------------------------------------------------------------------------


@pytest.mark.slow
def test_converges_about_first_order_through_separation_and_impact() -> None:
    variants = [separation_schedule(20.0 + 1.1 * k, -12.0 - 0.7 * k) for k in range(10)]
    T, dt = 0.4, 2e-3
    refs = [run_schedule(RigidPlant(P, 1e-6), v, T, dt)[0] for v in variants]
    hs = [4e-4, 2e-4, 1e-4, 5e-5]
    errors = []
    for h in hs:
        errs = []
        for v, ref in zip(variants, refs, strict=True):
            states, reports = run_schedule(RigidPlant(P, h), v, T, dt)
            assert sum(r.impacts for r in reports) == 1
            assert sum(r.separated_time for r in reports) > 0.1
            errs.append(np.abs(states - ref).max())
        errors.append(float(np.mean(errs)))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(ratios > 1.2), (errors, ratios)
    slope = np.polyfit(np.log(hs), np.log(errors), 1)[0]
    assert 0.7 < slope < 2.0, (errors, slope)
    assert errors[-1] < 2e-5


# 7 -------------------------------------------------------------------------


def _check_gaps(plant: RigidPlant, obs) -> None:
    s = plant.state
    assert obs.gap1 >= 0.0 and obs.gap2 >= 0.0
    assert s[2] - s[0] >= 0.0 and s[4] - s[2] >= 0.0


@pytest.mark.parametrize("side", [1, 2])
def test_palm_coming_back_hits_inelastically(side: int) -> None:
    p = Params(m1=1.0, m2=1.5, mo=0.8, b1=0.0, b2=0.0, c1=0.0, c2=0.0)
    plant = RigidPlant(p, H)
    sign = 1.0 if side == 1 else -1.0  # palm 1 pushes in +x, palm 2 in -x
    m_palm = p.m1 if side == 1 else p.m2
    iv = 1 if side == 1 else 5  # index of that palm's velocity

    def push(f: float) -> list[float]:
        return [sign * f, 0.0] if side == 1 else [0.0, sign * f]

    obs = plant.reset(0.0, 0.0, 0.0, push(-10.0 * m_palm))
    assert (obs.contact1, obs.contact2) == ((False, True) if side == 1 else (True, False))
    rep = plant.advance(push(-10.0 * m_palm), [0.0, 0.0], 0.1)  # palm 0.05 m away at 1 m/s
    assert rep.impacts == 0 and rep.max_gap == pytest.approx(0.05, rel=1e-9)
    rep = plant.advance(push(10.0 * m_palm), [0.0, 0.0], 0.19)  # back at 0.9 m/s, gap 0.0595 m
    assert rep.impacts == 0
    s = plant.state
    gap = (s[2] - s[0]) if side == 1 else (s[4] - s[2])
    assert s[iv] == pytest.approx(sign * 0.9, abs=1e-12) and gap == pytest.approx(0.0595, abs=1e-12)
    hits = 0
    com = lambda s: (p.m1 * s[0] + p.mo * s[2] + p.m2 * s[4]) / p.m  # noqa: E731
    mom = m_palm * s[iv]  # the rest is at rest: momentum stays (no forces)
    for _ in range(1000):
        before = plant.state
        rep = plant.advance([0.0, 0.0], [0.0, 0.0], H)
        after = plant.state
        _check_gaps(plant, plant.observe([0.0, 0.0]))
        assert rep.max_gap >= 0.0
        # centre of mass moves at P/m, impact or not
        assert com(after) - com(before) == pytest.approx(mom / p.m * H, abs=1e-15)
        if rep.impacts:
            hits += rep.impacts
            V = mom / p.m  # momentum-weighted: all three move on together
            np.testing.assert_allclose(after[[1, 3, 5]], [V, V, V], rtol=0, atol=1e-12)
            assert after[0] == after[2] == after[4]
            assert plant.contact == (True, True)
    assert hits == 1
    assert plant.state[3] == pytest.approx(sign * 0.9 * m_palm / p.m, abs=1e-12)


@pytest.mark.parametrize("side", [1, 2])
def test_palm_hits_free_object_and_carries_it(side: int) -> None:
    p = Params(m1=1.0, m2=1.5, mo=0.8, b1=0.0, b2=0.0, c1=0.0, c2=0.0)
    plant = RigidPlant(p, H)
    obs = plant.reset(0.0, 0.0, 0.0, [-10.0, 10.0])  # both palms pull away
    assert (obs.contact1, obs.contact2) == (False, False)
    plant.advance([-10.0, 10.0], [0.0, 0.0], 0.05)
    if side == 1:
        plant.advance([20.0, 0.0], [0.0, 0.0], 0.0451)  # palm 1 turns round
    else:
        plant.advance([0.0, -30.0], [0.0, 0.0], 0.0317)  # palm 2 turns round
    iv, ivo = (1, 5) if side == 1 else (5, 1)  # hitting palm, other palm
    m_hit = p.m1 if side == 1 else p.m2
    v_hit, v_other = plant.state[iv], plant.state[ivo]
    assert (v_hit > 0.0) if side == 1 else (v_hit < 0.0)
    hits = 0
    com = lambda s: (p.m1 * s[0] + p.mo * s[2] + p.m2 * s[4]) / p.m  # noqa: E731
    mom = p.m1 * plant.state[1] + p.m2 * plant.state[5]
    for _ in range(3000):
        before = plant.state
        rep = plant.advance([0.0, 0.0], [0.0, 0.0], H)
        assert com(plant.state) - com(before) == pytest.approx(mom / p.m * H, abs=1e-15)
        _check_gaps(plant, plant.observe([0.0, 0.0]))
        hits += rep.impacts
        if rep.impacts:
            s = plant.state
            V = m_hit * v_hit / (m_hit + p.mo)
            assert s[3] == pytest.approx(V, abs=1e-12) and s[iv] == s[3]
            assert s[iv - 1] == s[2]
            assert plant.contact == ((True, False) if side == 1 else (False, True))
            assert s[ivo] == v_other  # the other palm untouched, still away
            assert (s[2] - s[0] if side == 2 else s[4] - s[2]) > 0.01
            assert rep.separated_time == H  # its gap counts at the impact point too
    assert hits == 1


# 8 -------------------------------------------------------------------------


def test_bad_inputs() -> None:
    plant = RigidPlant(P, H)
    plant.reset(0.0, 0.0, 0.0, [1.0, -1.0])
    plant.advance([1.0, -1.0], [0.0, 0.0], 2e-3)
    with pytest.raises(SimulationError, match=r"t = 0\.002"):
        plant.advance([math.nan, -1.0], [0.0, 0.0], 1e-3)
    with pytest.raises(SimulationError, match="t = "):
        plant.advance([1.0, -1.0], [0.0, math.inf], 1e-3)
    with pytest.raises(SimulationError, match="t = "):
        plant.observe([1.0, math.nan])
    with pytest.raises(SimulationError):
        RigidPlant(P, H).reset(0.0, 0.0, 0.0, [math.nan, 0.0])
    for bad in (1.5e-4, 1e-3 + 1e-8, 0.0, -1e-3, math.nan):
        with pytest.raises(ParameterError):
            plant.advance([1.0, -1.0], [0.0, 0.0], bad)
    with pytest.raises(ParameterError):
        plant.advance([1.0, -1.0, 0.0], [0.0, 0.0], 1e-3)
    for bad in (0.0, -1e-4, math.inf):
        with pytest.raises(ParameterError):
            RigidPlant(P, bad)
    with pytest.raises(SimulationError):
        RigidPlant(P, H).advance([0.0, 0.0], [0.0, 0.0], 1e-3)  # no reset
    # a duration within 1e-9 relative of a multiple is accepted
    plant.advance([1.0, -1.0], [0.0, 0.0], 1e-3 * (1 + 1e-12))
    assert plant.t == pytest.approx(3e-3, abs=1e-15)


def test_palm_left_touching_recloses_when_pushed_again() -> None:
    """A palm released at a grid point (gap 0, at rest relative) re-closes without impact."""
    plant = RigidPlant(P, H)
    obs = plant.reset(0.0, 0.0, 0.0, [-10.0, -1.0])
    assert not obs.contact1 and obs.gap1 == 0.0
    assert plant.observe([5.0, -1.0]).contact1
    rep = plant.advance([5.0, -1.0], [0.0, 0.0], 1e-3)
    assert rep.impacts == 0 and rep.separated_time == 0.0
    assert plant.contact == (True, True) and rep.min_F1 > 0.0


def test_observe_does_not_change_the_plant() -> None:
    plant = RigidPlant(P, H)
    plant.reset(0.0, 0.0, 0.0, [2.0, -2.0])
    before = plant.state
    obs = plant.observe([-50.0, -2.0])  # palm 1 would leave now
    assert not obs.contact1 and obs.F1 == 0.0 and obs.contact2
    assert plant.contact == (True, True)
    np.testing.assert_array_equal(plant.state, before)
    assert GAP_TOLERANCE > 0.0


@pytest.mark.slow
def test_invariants_on_random_inputs() -> None:
    """Random parameters and force ramps: gaps never negative, forces never pull,
    glued bodies share their state exactly, the object obeys ``mo a = F1 + F2``."""
    rng = np.random.default_rng(7)
    impacts = 0
    for trial in range(30):
        p = Params(
            m1=rng.uniform(0.1, 3.0),
            m2=rng.uniform(0.1, 3.0),
            mo=rng.uniform(0.05, 3.0),
            b1=rng.choice([0.0, rng.uniform(0.0, 5.0)]),
            b2=rng.choice([0.0, rng.uniform(0.0, 5.0)]),
            c1=rng.choice([0.0, rng.uniform(0.0, 20.0)]),
            c2=rng.choice([0.0, rng.uniform(0.0, 20.0)]),
        )
        plant = RigidPlant(p, H)
        x0, v0 = rng.normal(0.0, 0.1), rng.normal(0.0, 0.2)
        tau = model.rest_actuator_forces(x0, v0, p) if trial % 3 == 0 else rng.normal(0.0, 5.0, 2)
        plant.reset(0.0, x0, v0, tau)
        for _ in range(200):
            u = rng.normal(0.0, 300.0, 2) if rng.random() < 0.3 else np.zeros(2)
            rep = plant.advance(tau, u, 1e-3)
            impacts += rep.impacts
            tau = tau + u * 1e-3
            if np.abs(tau).max() > 200.0:
                tau = 0.5 * tau  # a jump in tau between calls is allowed too
            obs = plant.observe(tau)
            s = plant.state
            assert obs.gap1 >= 0.0 and obs.gap2 >= 0.0
            assert rep.min_F1 >= 0.0 and rep.max_F2 <= 0.0 and rep.max_gap >= 0.0
            assert obs.F1 >= 0.0 and obs.F2 <= 0.0
            c1, c2 = plant.contact
            assert not c1 or (s[0] == s[2] and s[1] == s[3])
            assert not c2 or (s[4] == s[2] and s[5] == s[3])
            assert obs.contact1 or obs.F1 == 0.0
            assert obs.contact2 or obs.F2 == 0.0
            scale = 1.0 + abs(obs.F1) + abs(obs.F2)
            assert p.mo * obs.a_o == pytest.approx(obs.F1 + obs.F2, abs=1e-9 * scale)
    assert impacts > 10  # the runs did exercise separation and impact


# 9 ---------------------------------------------------------- external force


def test_free_object_accelerates_at_f_over_mo() -> None:
    p = Params(m1=1.0, m2=1.5, mo=0.8, b1=0.0, b2=0.0, c1=0.0, c2=0.0)
    plant = RigidPlant(p, H)
    tau, f, v0 = [-10.0, 10.0], 3.0, 0.2  # palms pull away faster than the object follows
    plant.reset(0.0, 0.1, v0, tau)
    obs = plant.observe(tau, f_ext=f)
    assert (obs.contact1, obs.contact2) == (False, False)
    assert obs.a_o == pytest.approx(f / p.mo, rel=1e-15) and obs.F1 == 0.0 and obs.F2 == 0.0
    assert plant.observe(tau).a_o == 0.0  # the keyword's default: no external force
    for k in range(1, 101):
        rep = plant.advance(tau, [0.0, 0.0], 1e-3, f_ext=f)
        assert rep.impacts == 0 and rep.min_F1 == 0.0 and rep.max_F2 == 0.0
        t = k * 1e-3
        s = plant.state
        assert s[2] == pytest.approx(0.1 + v0 * t + 0.5 * f / p.mo * t * t, abs=1e-14)
        assert s[3] == pytest.approx(v0 + f / p.mo * t, abs=1e-13)
        assert s[1] == pytest.approx(v0 - 10.0 / p.m1 * t, abs=1e-13)  # palms unaffected
        assert s[5] == pytest.approx(v0 + 10.0 / p.m2 * t, abs=1e-13)


def test_in_contact_external_force_enters_eq5_and_the_contact_forces() -> None:
    plant = RigidPlant(P, H)
    tau0, u, f = np.array([8.0, -3.0]), np.array([40.0, -15.0]), -2.5
    x0, v0 = 0.1, 0.2
    obs = plant.reset(0.0, x0, v0, tau0)
    times, xs = [], []
    for k in range(21):
        tau = tau0 + u * (k * 1e-3)
        if k:
            rep = plant.advance(tau - u * 1e-3, u, 1e-3, f_ext=f)
            assert rep.separated_time == 0.0 and rep.impacts == 0
            times.append(k * 1e-3)
            xs.append(plant.state[2:4])
        obs = plant.observe(tau, f_ext=f)
        assert obs.contact1 and obs.contact2
        x, v = obs.x_o, obs.v_o
        a = (tau.sum() + f - P.b * v - P.c * x) / P.m
        assert obs.a_o == pytest.approx(a, rel=1e-12, abs=1e-12)
        assert obs.F1 == pytest.approx(tau[0] - P.b1 * v - P.c1 * x - P.m1 * a, rel=1e-12)
        assert obs.F2 == pytest.approx(tau[1] - P.b2 * v - P.c2 * x - P.m2 * a, rel=1e-12)
        # object: mo a = F1 + F2 + f
        assert P.mo * obs.a_o == pytest.approx(obs.F1 + obs.F2 + f, rel=1e-12, abs=1e-12)

    def rhs(t, y):  # eq. 5 with the external force
        return [y[1], ((tau0 + u * t).sum() + f - P.b * y[1] - P.c * y[0]) / P.m]

    sol = solve_ivp(rhs, (0.0, times[-1]), [x0, v0], t_eval=times, rtol=1e-11, atol=1e-14, method="DOP853")
    np.testing.assert_allclose(np.array(xs).T, sol.y, rtol=0, atol=1e-11)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_large_push_on_the_object_separates_the_palm_behind_it(sign: float) -> None:
    """A +x push drives the object into palm 2 and away from palm 1: palm 1 separates
    (and a -x push, palm 2).  The threshold is where eq. 5's F_i crosses zero."""
    plant = RigidPlant(P, H)
    tau = [3.0, -3.0]
    plant.reset(0.0, 0.0, 0.0, tau)
    # at rest at x = 0: F1 = 3 - m1 a, F2 = -3 - m2 a, a = f / m
    f_star = sign * 3.0 * P.m / (P.m1 if sign > 0 else P.m2)
    below = plant.observe(tau, f_ext=0.999 * f_star)
    assert below.contact1 and below.contact2
    obs = plant.observe(tau, f_ext=1.001 * f_star)
    behind_off = (False, True) if sign > 0 else (True, False)
    assert (obs.contact1, obs.contact2) == behind_off
    if sign > 0:
        assert obs.F1 == 0.0 and obs.F2 < 0.0
        assert P.mo * obs.a_o == pytest.approx(obs.F2 + 1.001 * f_star, rel=1e-12)
    else:
        assert obs.F2 == 0.0 and obs.F1 > 0.0
        assert P.mo * obs.a_o == pytest.approx(obs.F1 + 1.001 * f_star, rel=1e-12)
    rep = plant.advance(tau, [0.0, 0.0], 0.05, f_ext=3.0 * f_star)
    assert plant.contact == behind_off
    assert rep.separated_time > 0.04 and rep.max_gap > 1e-4
    obs = plant.observe(tau, f_ext=3.0 * f_star)
    assert (obs.gap1 if sign > 0 else obs.gap2) > 1e-4
    assert (obs.gap2 if sign > 0 else obs.gap1) == 0.0


def test_momentum_balance_with_external_force() -> None:
    """Total momentum changes by the impulse of all external forces, f_ext included,
    through separation and re-impact."""
    plant = RigidPlant(P, H)
    tau = separation_schedule()

    def f_ext(t: float) -> float:  # piecewise constant per substep
        return 1.5 if t < 0.1 else -2.0

    def net_force(s: np.ndarray, t: float, f: float) -> float:
        x1, v1, _, _, x2, v2 = s
        return float(tau(t).sum() + f - P.b1 * v1 - P.c1 * x1 - P.b2 * v2 - P.c2 * x2)

    def momentum(s: np.ndarray) -> float:
        return P.m1 * s[1] + P.mo * s[3] + P.m2 * s[5]

    plant.reset(0.0, 0.0, 0.0, tau(0.0))
    s = plant.state
    p0, impulse, f_impulse, impacts, separated = momentum(s), 0.0, 0.0, 0, 0.0
    for i in range(round(0.4 / H)):
        t0, t1 = i * H, (i + 1) * H
        a, f = tau(t0), f_ext(t0)
        rep = plant.advance(a, (tau(t1) - a) / H, H, f_ext=f)
        s_new = plant.state
        if rep.impacts:
            impulse += H * net_force(s, t0, f)
        else:
            impulse += 0.5 * H * (net_force(s, t0, f) + net_force(s_new, t1, f))
        f_impulse += H * f
        impacts += rep.impacts
        separated += rep.separated_time
        s = s_new
    assert impacts >= 1 and separated > 0.05
    assert momentum(s) - p0 == pytest.approx(impulse, abs=1e-6)
    assert abs(f_impulse) > 0.3  # the external force's share is not negligible


def test_external_force_bad_values() -> None:
    plant = RigidPlant(P, H)
    plant.reset(0.0, 0.0, 0.0, [1.0, -1.0])
    plant.advance([1.0, -1.0], [0.0, 0.0], 1e-3)
    with pytest.raises(SimulationError, match=r"non-finite f_ext = nan at t = 0\.001"):
        plant.advance([1.0, -1.0], [0.0, 0.0], 1e-3, f_ext=math.nan)
    with pytest.raises(SimulationError, match=r"non-finite f_ext = inf"):
        plant.observe([1.0, -1.0], f_ext=math.inf)
    with pytest.raises(ParameterError, match="f_ext: expected a number, got 'x'"):
        plant.advance([1.0, -1.0], [0.0, 0.0], 1e-3, f_ext="x")  # type: ignore[arg-type]


def test_accepts_external_force() -> None:
    from mpc_push.plants.base import accepts_external_force

    assert accepts_external_force(RigidPlant(P, H))

    class OldPlant(RigidPlant):  # written against the three-argument interface
        def observe(self, tau):  # type: ignore[override]
            return super().observe(tau)

        def advance(self, tau0, u, duration):  # type: ignore[override]
            return super().advance(tau0, u, duration)

    assert not accepts_external_force(OldPlant(P, H))
