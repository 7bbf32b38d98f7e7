"""What the MPC guarantees (docs/mpc_guarantees.md), checked numerically.

1. Without actuator limits the QP is feasible from every state, for every
   horizon, mass case and ``F_min``: the push-only rows are one-step
   reachable (rows 3-4 of ``Bz`` are invertible), so recursive feasibility is
   trivial and the nominal closed loop never needs the fallback.
2. With ``tau_max`` / ``rate_max`` and ``constraints.terminal: rest`` the QP is
   recursively feasible on the nominal model: from every sampled state where
   it is feasible, closing the loop keeps it feasible at every step.
3. The applied move meets the actuator force and rate limits exactly (the
   first-move projection, :mod:`mpc_push.controllers.mpc.projection`), and
   a move that already meets them and the push rows is returned untouched.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from mpc_push.controllers.base import Measurement, NextForces
from mpc_push.controllers.mpc.controller import MpcController
from mpc_push.controllers.mpc.cvxpy_reference import ReferenceMpc
from mpc_push.controllers.mpc.problem import sampled_z_model
from mpc_push.controllers.mpc.projection import PROJECTION_MARGIN, ActuatorLimits, PushProjection
from mpc_push.controllers.mpc.settings import MpcConstraints, MpcSettings
from mpc_push.core import model
from mpc_push.core.model import Params
from mpc_push.core.task import Task
from mpc_push.core.trajectories import SineTrajectory

P = Params()
DT = 1e-3
CONFIGS = Path(__file__).resolve().parents[1] / "configs"
TASK = Task(SineTrajectory(amplitude=1.0, frequency=0.5), 5.0)
TIGHT = dict(eps_abs=1e-9, eps_rel=1e-9, polish=True, max_iter=100_000)


def settings(**kw: object) -> MpcSettings:
    return MpcSettings.model_validate(kw)


def random_params(rng: np.random.Generator) -> Params:
    """Masses 0.2-5 kg, dampings 0-5 Ns/m, springs 0-5 N/m (log-uniform masses)."""
    m1, m2, mo = np.exp(rng.uniform(np.log(0.2), np.log(5.0), 3))
    b1, b2, c1, c2 = rng.uniform(0.0, 5.0, 4)
    return Params(m1=m1, m2=m2, mo=mo, b1=b1, b2=b2, c1=c1, c2=c2)


def far_state(rng: np.random.Generator) -> tuple[float, np.ndarray]:
    """A grid time and a state far from the reference: metres, metres per second, 100 N off."""
    t = DT * int(rng.integers(0, 2000))
    ref = TASK.reference(t)
    x_o = float(ref.x) + rng.normal(0.0, 1.0)
    v_o = float(ref.v) + rng.normal(0.0, 5.0)
    tau = rng.normal(0.0, 100.0, 2)
    return t, np.array([x_o, v_o, *tau])


def near_rest_state(rng: np.random.Generator, sx: float, sv: float) -> tuple[float, np.ndarray]:
    """A grid time and a state near rest with a squeeze of about 5 N (``tau`` off by 2 N)."""
    t = DT * int(rng.integers(0, 2000))
    x_o, v_o = rng.normal(0.0, sx), rng.normal(0.0, sv)
    tau = model.rest_actuator_forces(x_o, v_o, P) + np.array([5.0, -5.0]) + rng.normal(0.0, 2.0, 2)
    return t, np.array([x_o, v_o, *tau])


def nominal_loop(ctrl: MpcController, t0: float, x: np.ndarray, steps: int) -> list[dict[str, float]]:
    """Close the loop on the in-contact x-model (the MPC's own, exactly); the infos of the steps."""
    Ad, Bd = model.discrete_x_model(ctrl.params, DT)
    ctrl.reset(t0, Measurement(x[0], x[1]), x[2:])
    infos = []
    for k in range(steps):
        cmd = ctrl.step(t0 + k * DT, Measurement(x[0], x[1]))
        infos.append(cmd.info)
        x = Ad @ x + Bd @ cmd.u
    return infos


# ---------------------------------------------------------------------------
# 1. Without limits: feasible everywhere
# ---------------------------------------------------------------------------


def test_push_rows_are_one_step_reachable_for_every_model():
    """``z3[k+1]``, ``z4[k+1]`` move by an invertible 2x2 map of ``v[k]``: ``det ~ dt^2``."""
    rng = np.random.default_rng(0)
    for _ in range(40):
        p = random_params(rng)
        for dt in (1e-4, 1e-3, 1e-2):
            _, Bz = sampled_z_model(p, dt)
            det = float(np.linalg.det(Bz[2:4]))
            assert 0.5 * dt**2 < det < 1.5 * dt**2, (p, dt, det)


@pytest.mark.parametrize(
    ("horizon", "constraints"),
    [(1, {}), (5, {"F_min": 0.5, "back_off": 0.1}), (20, {}), (20, {"mass_uncertainty": 0.4})],
)
def test_without_limits_the_qp_is_feasible_from_every_state(horizon, constraints):
    ctrl = MpcController(P, TASK, DT, settings(horizon=horizon, constraints=constraints, solver=TIGHT))
    rng = np.random.default_rng(horizon)
    for _ in range(25):
        t, x = far_state(rng)
        sol = ctrl.solve_qp(t, x)
        assert sol.status == "solved", (x, sol.status)
        # the plan meets the hard rows at every step: F1 >= F_min, -F2 >= F_min (+ back-off at k = 1)
        F_min = constraints.get("F_min", 0.0)
        F1, mF2 = sol.z[1:, 3], sol.z[1:, 3] - P.mo * sol.z[1:, 2]
        assert min(F1.min(), mF2.min()) >= F_min - 1e-6


def test_without_limits_the_nominal_closed_loop_never_falls_back():
    """Default solver settings, states far off: every step solved, no fallback, no pull demand."""
    rng = np.random.default_rng(4)
    ctrl = MpcController(P, TASK, DT, settings())
    for _ in range(4):
        t, x = far_state(rng)
        infos = nominal_loop(ctrl, t, x, 300)
        assert all(i["fallback"] == 0.0 for i in infos)
        assert all(i["pull_demand"] == 0.0 for i in infos)
        m = ctrl.metrics()
        assert m["status_solved"] + m["status_solved_inaccurate"] == 300


# ---------------------------------------------------------------------------
# 2. With limits: the terminal set ``rest``
# ---------------------------------------------------------------------------


def test_terminal_setting_is_validated_and_documented():
    assert MpcConstraints().terminal == "none"
    assert MpcConstraints(terminal="rest").terminal == "rest"
    with pytest.raises(ValidationError, match=r"terminal\n.*'none' or 'rest'"):
        MpcConstraints.model_validate({"terminal": "stop"})


@pytest.mark.parametrize("limits", [{"tau_max": 19.0}, {"tau_max": 19.0, "rate_max": 2000.0}])
@pytest.mark.slow
def test_terminal_rest_is_recursively_feasible_on_the_nominal_model(limits):
    """From every sampled state where the QP is feasible, it stays feasible along the nominal loop."""
    s = settings(constraints={**limits, "terminal": "rest"}, solver=TIGHT)
    ctrl = MpcController(P, TASK, DT, s)
    rng = np.random.default_rng(1)
    started = 0
    for _ in range(8):
        t, x = near_rest_state(rng, 0.2, 0.05)
        if ctrl.solve_qp(t, x).status != "solved":
            continue  # not in the feasible set
        started += 1
        infos = nominal_loop(ctrl, t, x, 150)
        assert all(i["fallback"] == 0.0 and i["status"] == infos[0]["status"] for i in infos)
        m = ctrl.metrics()
        assert m["status_solved"] == 150 and m["fallback_total"] == 0
    assert started >= 6


def test_terminal_rest_plans_to_rest_and_matches_the_cvxpy_formulation():
    s = settings(
        horizon=10, constraints={"tau_max": 19.0, "rate_max": 2000.0, "terminal": "rest"}, solver=TIGHT
    )
    ctrl = MpcController(P, TASK, DT, s)
    ref = ReferenceMpc(P, DT, s)
    rng = np.random.default_rng(2)
    compared = 0
    for _ in range(8):
        t, x = near_rest_state(rng, 0.2, 0.02)
        fast = ctrl.solve_qp(t, x)
        slow = ref.solve(x, ctrl.preview_at(t))
        if slow.status == "infeasible":
            assert fast.status in ("primal_infeasible", "primal_infeasible_inaccurate")
            continue
        assert slow.status == "optimal" and fast.status == "solved"
        assert abs(fast.z[-1, 1]) <= 1e-7 and abs(fast.z[-1, 2]) <= 1e-5  # at rest at k = N
        # the same optimum: the OSQP plan is feasible in the cvxpy formulation at its optimal cost
        # (the first moves differ by up to 2e-5 relative: a flat optimum at a cost of O(1e7), since
        # the plan stops the object within 10 ms against a moving reference)
        best = float(ref.problem.objective.value)
        ref._z.value, ref._v.value, ref._s.value = fast.z, fast.v, np.maximum(fast.slack, 0.0)
        assert float(ref.problem.objective.value) <= best * (1.0 + 1e-8)
        assert max(float(np.max(c.violation())) for c in ref.problem.constraints) <= 1e-9
        compared += 1
    assert compared >= 5


def test_terminal_rest_puts_the_back_off_on_every_step():
    """The shifted plan must meet the first step's row: the back-off is on all N push rows."""
    c = {"tau_max": 19.0, "back_off": 0.3, "F_min": 0.1}
    with_rest = MpcController(P, TASK, DT, settings(horizon=6, constraints={**c, "terminal": "rest"}))
    without = MpcController(P, TASK, DT, settings(horizon=6, constraints=c))
    pv = with_rest.preview_at(0.0)
    push_rest, _ = with_rest.problem._push_grip(pv, 1)
    push_none, _ = without.problem._push_grip(pv, 1)
    assert np.all(push_rest == 0.4)
    assert push_none[0, 0] == 0.4 and np.all(push_none[0, 1:] == 0.1)
    assert with_rest.problem.rows.m == without.problem.rows.m + 2


# ---------------------------------------------------------------------------
# 3. The applied move meets the limits exactly
# ---------------------------------------------------------------------------


@pytest.mark.slow
def test_mpc_limits_never_exceeds_its_force_limit_on_the_shipped_config():
    from mpc_push.config.scenario import load_scenario
    from mpc_push.experiments.runner import run_controller

    sc = load_scenario(CONFIGS / "actuator_saturation.yaml")
    result = run_controller(sc, "mpc-limits")
    m = result.metrics
    assert m["max_abs_tau"] <= 19.0 * (1.0 + 1e-12)
    assert m["max_abs_tau"] >= 19.0 * (1.0 - 1e-9)  # the limit is reached: the test has teeth
    assert m["separation_time"] == 0.0 and m["max_pull_demand"] == 0.0


def _limits_projection(F_min: float, tau_max: float, rate_max: float) -> PushProjection:
    c = MpcConstraints(F_min=F_min, tau_max=tau_max, rate_max=rate_max)
    return PushProjection.for_constraints(NextForces.of(P, DT), c, DT)


def _feasible(
    proj: PushProjection, x: np.ndarray, u: np.ndarray, tau: np.ndarray, force: float = 0.0
) -> bool:
    """``u`` meets both limits (in the base class's arithmetic) and the push rows (margin 1e-12 N)."""
    lim = proj.limits
    assert lim is not None
    tau_next = tau + u * DT
    F = proj.Fx @ x + np.array([[proj.a11, proj.a12], [proj.a21, proj.a22]]) @ u
    return bool(
        np.all(np.abs(tau_next) <= lim.tau_max)
        and np.all(np.abs(u) <= lim.rate_max)
        and F.min() >= proj.lo - 1e-12
    )


@pytest.mark.slow
def test_projection_meets_the_limits_exactly_and_is_the_nearest_feasible_move():
    cvxpy = pytest.importorskip("cvxpy")
    proj = _limits_projection(0.2, 19.0, 3000.0)
    Fu = np.array([[proj.a11, proj.a12], [proj.a21, proj.a22]])
    rng = np.random.default_rng(5)
    moved = clipped = 0
    for _ in range(300):
        x_o, v_o = rng.normal(0.0, 0.5), rng.normal(0.0, 2.0)
        tau = model.rest_actuator_forces(x_o, v_o, P) + np.array([5.0, -5.0]) + rng.normal(0.0, 8.0, 2)
        tau = np.clip(tau, -19.0, 19.0)
        x = np.array([x_o, v_o, *tau])
        u = rng.normal(0.0, 4000.0, 2)
        up, projected, _ = proj(x, u)
        # the reference: the same 2-variable QP, solved by Clarabel
        w = cvxpy.Variable(2)
        cons = [
            proj.Fx @ x + Fu @ w >= proj.lo,
            cvxpy.abs(w) <= 3000.0,
            cvxpy.abs(tau + DT * w) <= 19.0,
        ]
        prob = cvxpy.Problem(cvxpy.Minimize(cvxpy.sum_squares(w - u)), cons)
        prob.solve(solver="CLARABEL")
        if prob.status != "optimal":  # no push-only move within the limits: push-only wins
            F = proj.Fx @ x + Fu @ up
            assert F.min() >= proj.lo - 1e-9
            continue
        assert np.all(np.abs(tau + up * DT) <= 19.0)  # exactly, in the base class's arithmetic
        assert np.all(np.abs(up) <= 3000.0)
        assert _feasible(proj, x, up, tau)
        if not projected:
            assert up is u
            continue
        moved += 1
        clipped += bool(np.any(np.abs(tau + up * DT) == 19.0) or np.any(np.abs(up) == 3000.0))
        d_ref = float(np.linalg.norm(np.asarray(w.value) - u))
        assert np.linalg.norm(up - u) <= d_ref * (1.0 + 1e-7) + 1e-6
        assert np.linalg.norm(up - np.asarray(w.value)) <= 1e-5 * max(1.0, d_ref)
    assert moved > 100 and clipped > 50


def test_a_feasible_move_is_returned_untouched():
    proj = _limits_projection(0.0, 19.0, 3000.0)
    x = np.array([0.1, 0.2, *(model.rest_actuator_forces(0.1, 0.2, P) + np.array([5.0, -5.0]))])
    u = np.array([10.0, -10.0])
    up, projected, shortfall = proj(x, u)
    assert up is u and not projected and shortfall < 0.0


def test_the_limit_holds_with_the_adaptive_force_on_the_state():
    """With a force ``f`` carried in ``x[3] = tau2 + f`` the box is on the actuator's own ``tau2``."""
    proj = _limits_projection(0.0, 19.0, 1.0e5)
    tau = np.array([18.99, -18.5])
    f = 3.0
    x = np.array([0.0, 0.0, tau[0], tau[1] + f])
    up, projected, _ = proj(x, np.array([5000.0, -5000.0]), f)
    assert projected
    assert np.all(np.abs(tau + up * DT) <= 19.0 * (1.0 + 1e-12))


def test_limits_of_constraints():
    assert ActuatorLimits.of(MpcConstraints(), DT) is None
    lim = ActuatorLimits.of(MpcConstraints(tau_max=19.0), DT)
    assert lim is not None and lim.tau_max == 19.0 and lim.rate_max == np.inf
    lo, hi = lim.box(18.0)
    assert 18.0 + hi * DT <= 19.0 and 18.0 + lo * DT >= -19.0
    # beyond the limit by more than the rate limit undoes in a period: full rate back
    assert ActuatorLimits(dt=DT, tau_max=1.0, rate_max=10.0).box(3.0) == (-10.0, -10.0)
    assert PROJECTION_MARGIN > 0.0
