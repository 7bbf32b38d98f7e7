"""MPC on OSQP with the push-only constraints hard (issue 3, DESIGN.md §3).

Prediction model
----------------
The decoupled coordinates ``z = T* x = [x_o, x_o', x_o'', F_1]`` with the
decoupled input ``v`` (``u = K x + Phi^-1 v``, eq. 15).  The loop is sampled
and holds ``u`` (not ``v``) over the period, so the prediction uses
:func:`mpc_push.core.model.discrete_z_model_sampled`: ``z[k+1] = Az z[k] + Bz v[k]``
is *exact* for the in-contact model, not an approximation of the continuous
chains.  Entries of ``Az``/``Bz`` below 1e-14 are dropped: they are the
round-off of exact zeros (``z3[k+1]`` does not depend on ``z1[k]``, ``z2[k]``
or ``z4[k]``, and ``z4[k+1]`` not on ``z1[k]``, ``z2[k]``: the drift terms
``L_f^3 h1``, ``L_f h2`` depend on ``z2``, ``z3`` only and their sample-time
values cancel in the held ``u``).

Every constrained quantity is linear in ``(z, v)``:

* hard, at every predicted step ``k = 1..N``: ``F1 = z4 >= F_min`` and
  ``-F2 = z4 - m_o z3 >= F_min`` (``+ back_off`` at ``k = 1``);
* soft grip ``F_I = min(F1, -F2) >= F_I_d``: one slack per step,
  ``z4 + s >= G``, ``z4 - m_o z3 + s >= G``, ``0 <= s <= G - P`` with
  ``G = max(F_I_d, P)`` and ``P`` the push-only bound above, so ``s`` is
  exactly the grip deficit ``(F_I_d - F_I)+`` and its upper bound *is* the
  hard push-only constraint (two rows per step fewer than writing it apart);
  penalised by ``grip_l1 * s + grip_quadratic * s^2`` per step;
* optional robustness to the object mass (``constraints.mass_uncertainty = D``):
  with a true mass ``m_o + d``, the true forces of the model state are
  ``F1 = z4 + m1 z3 d/(m + d)`` and ``-F2 = z4 + z3 (m1 d - (m_o + d) m)/(m + d)``,
  linear in ``z`` for each ``d``; the push-only and grip rows are written for
  ``d = +D`` and ``d = -D`` (two rows each per step, the same slack).  The
  first-move projection stays on the model's own forces.  Measured: on
  ``model_mismatch`` and the mass sweep it removes the MPC's separations up to
  ``|d| <= D`` at the price of a larger squeeze (``F_I`` above ``F_I_d``);
* optional actuator limits: ``tau = rows 3-4 of T*^-1 z`` (``k = 1..N``) and
  ``u = K T*^-1 z + Phi^-1 v`` (``k = 0..N-1``), both ``|.| <= limit``.

Cost and force objective
------------------------
``J = sum_{k=1}^{N-1} |e_k|_Q^2 + |e_N|_{P_f}^2 + sum_{k=0}^{N-1} |w_k|_R^2 + grip penalty``
with ``e = z - z_ref`` and ``w = v - v_ref`` (error coordinates),
``Q = diag(position, velocity, acceleration, force)``, ``R = diag(input)`` and
``P_f`` the solution of the discrete Riccati equation of ``(Az, Bz, Q, R)``.
With ``P_f`` the MPC *is* the infinite-horizon LQR whenever no constraint is
active, whatever ``N``: the horizon only has to see the constraints coming,
not to stabilise.  The default weights weight each derivative of the motion
error equally at ``w0 = sqrt(1000) = 31.6 rad/s`` (LQR poles ``-31.6``,
``-22.4 +- 22.4j``) and put the force loop at ``-50 rad/s`` (the paper's
force pole).

Force objective: **track the planner's F1_d** (eq. 21 with the *reference*
acceleration), with a deliberately weak weight, and let the soft grip pair in
the *predicted* acceleration do the accurate work.  Why this and not "minimise
squeeze under the grip constraints":

1. The tracking term is quadratic in ``z4`` with a fixed reference, so ``P``
   is constant, ``q`` is constant (error coordinates) and the QP is strictly
   convex in every variable: only ``l``/``u`` change per step and the ADMM
   iterates converge fast.  Minimising squeeze is *linear* in ``z4``
   (``min z4`` at given ``z3``): an LP-like face on which ADMM needs many more
   iterations and the optimum is not unique where the push-only row binds.
2. On the nominal path ``z3 = a_d`` and the desired planner is exact
   (``F_I = F_I_d``), so tracking it costs nothing there.
3. Off nominal, the grip pair is ``z4 >= F_I_d + m_o max(z3, 0)``: eq. 21 with
   the *predicted* acceleration (the 'actual' planner), enforced exactly by the
   L1 penalty; ``F1 >= 0``, ``F2 <= 0`` are hard.  So the MPC has the accuracy
   of the 'desired' planner where the motion tracks and the safety of the
   'actual' planner where it does not.  The price: while the motion is being
   corrected against ``a_d`` (``z3 < a_d`` with ``a_d > 0``, or the mirror
   case), tracking ``F1_d`` squeezes by ``m_o |z3 - a_d|`` more than the grip
   needs; the weight is kept weak (``force * m_o^2`` comparable to
   ``acceleration``) so that this does not slow the motion correction.

L1 weight versus the constraint multiplier
------------------------------------------
The L1 penalty is exact (the soft QP has the hard QP's solution, zero slack)
whenever ``grip_l1`` exceeds the multipliers ``lambda_k`` of the hard grip
rows (their sum at a step; normally only the weaker palm's row is active).
``lambda_k`` is the sensitivity of the optimal cost to raising ``F_I_d`` at
step ``k`` alone, so it is bounded by the marginal cost of one feasible
correction.  Raise ``z4`` at step ``k`` only, by ``delta``, through
``v2[k-1] += delta/dt``, ``v2[k] -= delta/dt``: ``v2`` moves nothing but
``z4``, ``z4`` feeds nothing back, and a larger ``z4`` only relaxes the push
and grip rows, so (without actuator limits)

    lambda_k <= 2 force |e4_k| + (2 input_v2 / dt) |w2_{k-1} - w2_k|

(at ``k = N`` the terminal cost's ``2 (P_f e_N)_4`` replaces the first term).
The first term dominates: the multiplier grows with the deviation of ``F1``
from the planner's ``F1_d`` that the motion needs.  Measured (``grip_dual_*``
in :meth:`MpcController.metrics`, clipped at ``grip_l1``): nominal run
p99 2e-4 /N; initial-error run (0.1 m, 0.5 m/s) peak 69 /N while
``|e4|`` reaches ~35 N, as the bound says.  The default ``grip_l1 = 500 /N``
is 7x that and covers ``|e4|`` up to ~250 N; at 20 /N the same run let
``F_I`` drop to 0.01 N during the transient.  The one place where the
penalty is meant *not* to be exact is a start from zero force: there the
cheapest correction is a 5 N step inside one period, costing
``2 input_v2 F_I_d / dt^2 ~ 4e3 /N`` (measured 3.99e3 with a 1e4 penalty);
``grip_l1`` below that makes the start a ramp of a few milliseconds (F_I at
99 % after ~3 ms, |u| <= 3.6 kN/s) instead of a jump — why the grip is soft.

Numerics (DESIGN.md §3)
-----------------------
The QP is written in error coordinates (deviations from the reference
preview) and every variable is scaled by ``S = 1/sqrt(weight)``: the scaled
stage cost is exactly the identity, ``P_f`` is O(10-100), the slacks are
scaled like ``F1`` so the grip rows read ``e4~ + s~ >= ...`` with unit
coefficients.  ``eps_abs`` is therefore in units of those scales (1e-3 of
1 mm, of 1 N, ...).  The reference residual ``d_k = Az zr_k + Bz vr_k -
zr_{k+1}`` enters the dynamics rows' right-hand side, so the error model is
exact too.  ``v_ref`` is the weighted least-squares input that best realises
the reference step (``d`` is then O(dt^4) on the motion chain).

Runtime path
------------
``P``, ``A`` and ``q`` are built once.  The right-hand sides depend on the
reference only, except the first dynamics rows and the first rate rows which
are affine in the measured ``x``: the reference parts are tabulated for a
block of control steps at once (recomputed when the block runs out or the
time leaves the grid) and each step does ``l = L[i] + M x`` on those rows,
``prob.update(l=..., u=...)``, ``prob.solve(raise_error=False)``, checks the
status and the values, maps ``w_0`` back to ``u`` and projects it.  The warm
start is OSQP's own (last ``x``, ``y``); a one-step-shifted warm start was
measured worse (more iterations on the initial-error run and first moves up
to 50 % further from the exact solution at eps 1e-3), and after a failure
the solver restarts from zero error (the reference).  ``check_termination``
is 5, not OSQP's 25: warm-started, most solves converge within 5 iterations
and the default makes every solve pay for 25.

Measured with ``benchmarks/bench_mpc.py`` (2-core VM, N = 20, 3000-step
initial-error loop): median step 62 µs, p99 172 µs; of the median, OSQP's
own ``run_time`` is 19 µs, the osqp-python wrapper's ``update``/``solve``
about 20 µs, this module 18 µs, the base class 8 µs.  The public wrapper is
what keeps the median above 50 µs (driving the extension object directly
measured 48 µs); a cvxpy re-solve of the same QP is 65x slower.

First move safety
-----------------
OSQP meets bounds only to its tolerance.  The first step's push rows carry a
``back_off`` and the applied ``u`` is then projected (Euclidean, closed form
in 2-D: two half-planes) so that the model-predicted next ``F1`` and ``-F2``
are ``>= F_min + 1e-9 N`` — computed from the ``x`` model, the same formula
the base class logs as ``pull_demand``.  Every applied command (QP, shifted
plan, paper fallback) goes through the projection.

Failure policy
--------------
Accepted: ``solved``; ``solved inaccurate`` if ``solver.accept_inaccurate``
(the projection makes its first move safe).  Anything else (max iterations,
time limit, primal/dual infeasible, non-convex, interrupted, unsolved, an
exception from the solver, non-finite values or OSQP's NaN placeholder
2.143e9 in the solution) falls back, in this order:

1. ``shifted_plan``: the last accepted plan's ``v``, advanced by the number
   of steps since it was computed, while that age is ``<= plan_fresh_steps``,
   mapped through the decoupling law at the current state (and projected);
2. ``paper``: the paper's decoupling law with the ``actual`` planner (a
   composed :class:`PaperController`), which keeps ``F2 <= -F_I_d`` when the
   forces track;
3. ``hold`` (only without any state estimate: a bad first measurement):
   ``u = 0``.

A non-finite measurement uses the same chain on the model-predicted state
(the controller knows its own ``tau`` and propagates ``x_o``, ``v_o``).
Every status and every fallback is counted in :meth:`MpcController.metrics`.
"""

from __future__ import annotations

import math
import time
from array import array
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp

from mpc_push.controllers.base import Array, Command, Controller, Measurement
from mpc_push.controllers.mpc.settings import (
    MpcSettings,
    MpcWeights,
)
from mpc_push.controllers.paper import PaperController, PaperSettings
from mpc_push.core import model
from mpc_push.core.model import Params
from mpc_push.core.task import Task
from mpc_push.errors import ParameterError

#: OSQP's NaN placeholder in solutions of failed solves (``(c_float)0x7fc00000``);
#: ``np.isnan`` does not see it.
OSQP_NAN_PLACEHOLDER = 2143289344.0
#: Any scaled solution entry this large is rejected (placeholder or garbage):
#: it would be 1e9 "acceptable errors" of some quantity.
_MAX_SCALED_VALUE = 1e9
#: Margin of the first-move projection above ``F_min`` [N]: covers the
#: round-off between the projection's and the logger's arithmetic.
PROJECTION_MARGIN = 1e-9
#: A first-step grip slack above this [N] counts in ``grip_slack_steps`` (the
#: solver's own tolerance leaves slacks of ~1e-3 N).
GRIP_SLACK_REPORT = 0.01
#: Entries of the sampled z-model below this are round-off of exact zeros.
_ZERO_TOL = 1e-14


# ---------------------------------------------------------------------------
# Model, scaling, layout
# ---------------------------------------------------------------------------


def sampled_z_model(params: Params, dt: float) -> tuple[Array, Array]:
    """``(Az, Bz)`` of the sampled loop with round-off zeros removed."""
    Az, Bz = model.discrete_z_model_sampled(params, dt)
    Az = np.where(np.abs(Az) < _ZERO_TOL, 0.0, Az)
    Bz = np.where(np.abs(Bz) < _ZERO_TOL, 0.0, Bz)
    return Az, Bz


@dataclass(frozen=True)
class Scales:
    """Natural units per scaled QP unit: ``e = state e~``, ``w = input w~``, ``s = slack s~``."""

    state: Array  # (4,) [m, m/s, m/s^2, N]
    input: Array  # (2,) [m/s^3, N/s]
    slack: float  # N

    @classmethod
    def from_weights(cls, w: MpcWeights) -> Scales:
        state = 1.0 / np.sqrt([w.position, w.velocity, w.acceleration, w.force])
        return cls(state=state, input=1.0 / np.sqrt(np.asarray(w.input)), slack=float(state[3]))


def terminal_cost(Az: Array, Bz: Array, scales: Scales) -> Array:
    """``P_f`` in scaled coordinates: the DARE of the scaled model with ``Q = R = I``."""
    As = (Az * scales.state[None, :]) / scales.state[:, None]
    Bs = (Bz * scales.input[None, :]) / scales.state[:, None]
    Pf = scipy.linalg.solve_discrete_are(As, Bs, np.eye(4), np.eye(2))
    return 0.5 * (Pf + Pf.T)


@dataclass(frozen=True)
class DecisionLayout:
    """The decision vector, defined once (every entry scaled, see :class:`Scales`)::

    [ e~_1 ... e~_N | w~_0 ... w~_{N-1} | s~_1 ... s~_N ]
      4 each          2 each              1 each: the grip deficit (F_I_d - F_I)+
    """

    N: int

    @property
    def e(self) -> slice:
        return slice(0, 4 * self.N)

    @property
    def w(self) -> slice:
        return slice(4 * self.N, 6 * self.N)

    @property
    def s(self) -> slice:
        return slice(6 * self.N, 7 * self.N)

    @property
    def n(self) -> int:
        return 7 * self.N

    def e_at(self, k: int) -> slice:
        """State error at predicted step ``k = 1..N``."""
        return slice(4 * (k - 1), 4 * k)

    def w_at(self, k: int) -> slice:
        """Input error applied over step ``k = 0..N-1``."""
        return slice(4 * self.N + 2 * k, 4 * self.N + 2 * k + 2)

    def s_at(self, k: int) -> int:
        """Index of the grip slack at predicted step ``k = 1..N``."""
        return 6 * self.N + k - 1

    def e_component(self, i: int) -> slice:
        """Component ``i`` (0..3) of ``e~_1..e~_N`` as a strided slice."""
        return slice(i, 4 * self.N, 4)


@dataclass(frozen=True)
class RowLayout:
    """The constraint rows, defined once.

    ``x0`` rows (the first dynamics step and the first rate limit) are the only
    ones whose bounds depend on the measured state; they come first.
    """

    N: int
    has_tau: bool
    has_rate: bool
    n_mass: int = 1  # mass cases the force rows are written for (1: the model's; 2: m_o +- dm)

    @property
    def _r(self) -> int:
        return 2 if self.has_rate else 0

    @property
    def dyn0(self) -> slice:  # e~_1 - B~ w~_0 = d~_0 + A~ e~_0
        return slice(0, 4)

    @property
    def rate0(self) -> slice:  # u_0 / rate_max
        return slice(4, 4 + self._r)

    @property
    def x0(self) -> slice:
        return slice(0, 4 + self._r)

    @property
    def dyn(self) -> slice:  # k = 1..N-1: e~_{k+1} - A~ e~_k - B~ w~_k = d~_k
        a = 4 + self._r
        return slice(a, a + 4 * (self.N - 1))

    @property
    def rate(self) -> slice:  # k = 1..N-1
        a = self.dyn.stop
        return slice(a, a + self._r * (self.N - 1))

    @property
    def grip1(self) -> slice:  # per mass case j, k = 1..N: e~4 + a1_j e~3 + s~ >= G1 (F1 rows)
        a = self.rate.stop
        return slice(a, a + self.n_mass * self.N)

    @property
    def grip2(self) -> slice:  # per mass case j, k = 1..N: e~4 - mu_j e~3 + s~ >= G2 (-F2 rows)
        return slice(self.grip1.stop, self.grip1.stop + self.n_mass * self.N)

    @property
    def grip(self) -> slice:
        return slice(self.grip1.start, self.grip2.stop)

    @property
    def slack(self) -> slice:  # 0 <= s~ <= G - P: the push-only bound P is hard through it
        return slice(self.grip2.stop, self.grip2.stop + self.N)

    @property
    def tau(self) -> slice:  # k = 1..N: tau_k / tau_max
        a = self.slack.stop
        return slice(a, a + (2 * self.N if self.has_tau else 0))

    @property
    def m(self) -> int:
        return self.tau.stop


# ---------------------------------------------------------------------------
# Reference preview
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Preview:
    """The reference on the grid ``t0 + k dt``, ``k = 0..n`` (natural units).

    ``z[k] = [x_d, x_d', x_d'', F1_d]`` with ``F1_d`` eq. 21 on the reference
    acceleration; ``v[k]`` (``k < n``) the decoupled input that best realises
    ``z[k] -> z[k+1]`` under the sampled model (weighted least squares in the
    state scales); ``d[k] = Az z[k] + Bz v[k] - z[k+1]`` what it leaves;
    ``F_I_d[k]`` the desired interaction force.
    """

    t0: float
    z: Array
    v: Array
    d: Array
    F_I_d: Array


def reference_preview(
    task: Task, params: Params, dt: float, t0: float, n: int, Az: Array, Bz: Array, scales: Scales
) -> Preview:
    """Sample the task on ``t0 + k dt`` for ``k = 0..n`` and derive ``v_ref``, ``d``."""
    t = t0 + dt * np.arange(n + 1)
    ref = task.reference(t)
    F_I_d, _ = task.force_reference(t)
    a = np.asarray(ref.a, dtype=float)
    F1_d = 0.5 * params.mo * (a + np.abs(a)) + F_I_d
    z = np.column_stack([ref.x, ref.v, a, F1_d]).astype(float)
    Bs = Bz / scales.state[:, None]  # rows in state scales
    G = np.linalg.pinv(Bs) / scales.state[None, :]  # v = G (z_next - Az z)
    step = z[1:] - z[:-1] @ Az.T
    v = step @ G.T
    d = z[:-1] @ Az.T + v @ Bz.T - z[1:]
    return Preview(t0=float(t0), z=z, v=v, d=d, F_I_d=np.asarray(F_I_d, dtype=float))


# ---------------------------------------------------------------------------
# The QP
# ---------------------------------------------------------------------------


class MpcProblem:
    """The scaled error-coordinate QP: matrices once, right-hand sides per block.

    Parameters are those of the controller; see the module notes for the
    formulation.  ``P``, ``q``, ``A`` are fixed; :meth:`bound_table` gives the
    reference part of ``l``, ``u`` for a block of steps and :attr:`Mx` the
    measured-state part of the ``x0`` rows (``l[x0] += Mx @ x``).
    """

    def __init__(self, params: Params, dt: float, settings: MpcSettings) -> None:
        self.params, self.dt, self.settings = params, float(dt), settings
        N = settings.horizon
        c = settings.constraints
        self.N = N
        self.layout = DecisionLayout(N)
        dm = c.mass_uncertainty
        if dm >= params.mo:
            raise ParameterError(
                f"constraints.mass_uncertainty: must be < the model's object mass "
                f"{params.mo!r} kg, got {dm!r}"
            )
        # True contact forces when the true object mass is m_o + D (model state z):
        # a_true = z3 m / (m + D); F1 = z4 + m1 z3 D / (m + D);
        # -F2 = F1 - (m_o + D) a_true = z4 + z3 (m1 D - (m_o + D) m) / (m + D).
        # Linear in (z3, z4) for each D; D = 0 gives F1 = z4, -F2 = z4 - m_o z3.
        cases = (0.0,) if dm == 0.0 else (dm, -dm)
        m = params.m
        #: (coefficient of z3 in F1, coefficient of z3 in -F2) per mass case, natural units
        self.mass_cases = tuple(
            (0.0, -params.mo)  # the model's own case, exactly
            if D == 0.0
            else (params.m1 * D / (m + D), (params.m1 * D - (params.mo + D) * m) / (m + D))
            for D in cases
        )
        self.rows = RowLayout(N, c.tau_max is not None, c.rate_max is not None, len(cases))
        self.scales = sc = Scales.from_weights(settings.weights)
        self.Az, self.Bz = sampled_z_model(params, dt)
        Se, Sw = sc.state, sc.input
        self.As = (self.Az * Se[None, :]) / Se[:, None]
        self.Bs = (self.Bz * Sw[None, :]) / Se[:, None]
        self.Pf = terminal_cost(self.Az, self.Bz, sc)
        self.T = model.T_star(params)
        self.Ti = model.T_star_inv(params)
        self.K, self.beta = model.decoupling_gains(params)
        #: coefficient of e~3 in the -F2 rows (scaled): mo S_a / S_F
        self.mu = params.mo * Se[2] / sc.slack
        self.P, self.q = self._cost()
        self.A = self._constraints()
        # measured-state part of the x0 rows:  e~_0 = Te x - zr_0/Se
        Te = self.T / Se[:, None]
        Mx = [self.As @ Te]
        if self.rows.has_rate:
            Mx.append(-self.K / c.rate_max)
        self.Mx = np.vstack(Mx)

    # -- matrices -----------------------------------------------------------
    def _cost(self) -> tuple[sp.csc_matrix, Array]:
        N, L, w = self.N, self.layout, self.settings.weights
        blocks = [
            sp.identity(4 * (N - 1)),
            sp.csc_matrix(self.Pf),
            sp.identity(2 * N),
            sp.identity(N) * (w.grip_quadratic * self.scales.slack**2),
        ]
        H = sp.block_diag(blocks, format="csc")
        q = np.zeros(L.n)
        q[L.s] = w.grip_l1 * self.scales.slack
        # OSQP minimises 1/2 x'Px + q'x; with P = 2H its objective is J itself.
        return sp.triu(2.0 * H, format="csc"), q

    def _constraints(self) -> sp.csc_matrix:
        N, L, R = self.N, self.layout, self.rows
        c = self.settings.constraints
        Se, Sw = self.scales.state, self.scales.input
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []

        def put(r0: int, c0: int, M: Array) -> None:
            M = np.atleast_2d(M)
            ii, jj = np.nonzero(M)
            rows.extend((r0 + ii).tolist())
            cols.extend((c0 + jj).tolist())
            vals.extend(M[ii, jj].tolist())

        eye4 = np.eye(4)
        # dynamics
        for k in range(N):
            r0 = R.dyn0.start if k == 0 else R.dyn.start + 4 * (k - 1)
            put(r0, L.e_at(k + 1).start, eye4)
            put(r0, L.w_at(k).start, -self.Bs)
            if k > 0:
                put(r0, L.e_at(k).start, -self.As)
        # rate limits u_k = K Ti z_k + beta v_k, rows scaled by 1/rate_max
        if R.has_rate:
            KTiS = (self.K @ self.Ti) * Se[None, :] / c.rate_max
            bSw = self.beta * Sw[None, :] / c.rate_max
            for k in range(N):
                r0 = R.rate0.start if k == 0 else R.rate.start + 2 * (k - 1)
                put(r0, L.w_at(k).start, bSw)
                if k > 0:
                    put(r0, L.e_at(k).start, KTiS)
        S3, SF = self.scales.state[2], self.scales.slack  # z3 -> scaled force units: c S3 / SF
        for k in range(1, N + 1):
            e0 = L.e_at(k).start
            s0 = L.s_at(k)  # one slack for all rows of a step: F_I = min(F1, -F2)
            for j, (c1, c2) in enumerate(self.mass_cases):
                r1 = R.grip1.start + j * N + k - 1
                r2 = R.grip2.start + j * N + k - 1
                put(r1, e0, np.array([[0.0, 0.0, c1 * S3 / SF, 1.0]]))
                put(r2, e0, np.array([[0.0, 0.0, c2 * S3 / SF, 1.0]]))
                put(r1, s0, np.array([[1.0]]))
                put(r2, s0, np.array([[1.0]]))
            put(R.slack.start + k - 1, s0, np.array([[1.0]]))
            if R.has_tau:
                put(R.tau.start + 2 * (k - 1), e0, self.Ti[2:4] * Se[None, :] / c.tau_max)
        return sp.csc_matrix((vals, (rows, cols)), shape=(R.m, L.n))

    # -- right-hand sides ---------------------------------------------------
    def bound_table(self, pv: Preview, steps: int) -> tuple[Array, Array, Array]:
        """Reference part of ``(l, u)`` for control steps ``i = 0..steps-1`` of ``pv``.

        Returns ``(L, U, C)``: ``L``, ``U`` of shape ``(steps, m)``; ``C`` of
        shape ``(steps, 2)``: ``beta v_ref_0`` of each step (for mapping back).
        ``pv`` must hold at least ``steps + N`` steps.
        """
        N, R = self.N, self.rows
        c = self.settings.constraints
        Se, SF = self.scales.state, self.scales.slack
        B, m = steps, R.m
        Lt = np.empty((B, m))
        Ut = np.empty((B, m))
        idx = np.arange(B)[:, None] + np.arange(N)[None, :]  # (B, N): i + k, k = 0..N-1
        zr, vr, FI = pv.z, pv.v, pv.F_I_d
        ds = pv.d / Se[None, :]  # scaled residuals
        # dynamics: k = 0 gets d~_0 - A~ zr_0/Se (+ A~ Te x per step), k >= 1 gets d~_k
        c0 = ds[:B] - (zr[:B] / Se[None, :]) @ self.As.T
        Lt[:, R.dyn0] = c0
        Ut[:, R.dyn0] = c0
        dk = ds[idx[:, 1:]].reshape(B, -1)
        Lt[:, R.dyn] = dk
        Ut[:, R.dyn] = dk
        if R.has_rate:
            rm = c.rate_max
            # u_k reference part: K Ti zr_k + beta vr_k; at k = 0 the K x term is per step,
            # and K Ti (Se e~_0) = K x - K Ti zr_0 puts the zr_0 part back here:
            ref_k = (zr[:-1] @ (self.K @ self.Ti).T + vr @ self.beta.T) / rm  # (n, 2)
            r0 = (vr[:B] @ self.beta.T) / rm
            Lt[:, R.rate0] = -1.0 - r0
            Ut[:, R.rate0] = 1.0 - r0
            rk = ref_k[idx[:, 1:]].reshape(B, -1)
            Lt[:, R.rate] = -1.0 - rk
            Ut[:, R.rate] = 1.0 - rk
        kk = idx + 1  # predicted steps k = 1..N
        z3, z4 = zr[kk, 2], zr[kk, 3]
        # push-only P and grip G on F1 and -F2 of each mass case, natural units (B, N):
        push = np.full((B, N), c.F_min)
        push[:, 0] += c.back_off
        grip = np.maximum(FI[kk], push)
        # (written as grip - (z4 + c z3): with the model's mass case this is bit for bit the
        # nominal row, so mass_uncertainty = 0 reproduces the nominal QP exactly)
        Lt[:, R.grip1] = np.hstack([(grip - (z4 + c1 * z3)) / SF for c1, _ in self.mass_cases])
        Lt[:, R.grip2] = np.hstack([(grip - (z4 + c2 * z3)) / SF for _, c2 in self.mass_cases])
        Ut[:, R.grip] = np.inf
        Lt[:, R.slack] = 0.0
        Ut[:, R.slack] = (grip - push) / SF
        if R.has_tau:
            tm = c.tau_max
            tr = (zr[kk] @ self.Ti[2:4].T).reshape(B, -1) / tm
            Lt[:, R.tau] = -1.0 - tr
            Ut[:, R.tau] = 1.0 - tr
        C = vr[:B] @ self.beta.T
        return Lt, Ut, C

    def push_rows_matrix(self) -> Array:
        """Dense ``D`` with ``D e~ = [F1_k, -F2_k]`` deviations (scaled by S_F), ``k = 1..N``."""
        N = self.N
        D = np.zeros((2 * N, 4 * N))
        for k in range(N):
            D[k, 4 * k + 3] = 1.0
            D[N + k, 4 * k + 3] = 1.0
            D[N + k, 4 * k + 2] = -self.mu
        return D

    def push_bounds(self, pv: Preview, steps: int) -> Array:
        """``(steps, 2N)``: the push-only bound ``F_min`` on ``D e~`` (no back-off), scaled."""
        N, p, F_min = self.N, self.params, self.settings.constraints.F_min
        kk = np.arange(steps)[:, None] + np.arange(1, N + 1)[None, :]
        z4 = pv.z[kk, 3]
        nF2 = z4 - p.mo * pv.z[kk, 2]
        return np.hstack([F_min - z4, F_min - nF2]) / self.scales.slack

    def osqp_settings(self) -> dict[str, object]:
        s = self.settings.solver
        out: dict[str, object] = dict(
            verbose=False,
            eps_abs=s.eps_abs,
            eps_rel=s.eps_rel,
            max_iter=s.max_iter,
            polishing=s.polish,
            warm_starting=s.warm_start,
            adaptive_rho=s.adaptive_rho,
            check_termination=s.check_termination,
            # OSQP 1.x rejects time_limit = 0; its own "no limit" is 1e10 s.
            time_limit=s.time_limit if s.time_limit > 0.0 else 1e10,
        )
        if s.rho is not None:
            out["rho"] = s.rho
        return out


# ---------------------------------------------------------------------------
# Status policy
# ---------------------------------------------------------------------------

_S = osqp.SolverStatus
#: Every OSQP status, by value, with the name used in metrics.
STATUS_NAMES: dict[int, str] = {
    int(_S.OSQP_SOLVED): "solved",
    int(_S.OSQP_SOLVED_INACCURATE): "solved_inaccurate",
    int(_S.OSQP_PRIMAL_INFEASIBLE): "primal_infeasible",
    int(_S.OSQP_PRIMAL_INFEASIBLE_INACCURATE): "primal_infeasible_inaccurate",
    int(_S.OSQP_DUAL_INFEASIBLE): "dual_infeasible",
    int(_S.OSQP_DUAL_INFEASIBLE_INACCURATE): "dual_infeasible_inaccurate",
    int(_S.OSQP_MAX_ITER_REACHED): "max_iter_reached",
    int(_S.OSQP_TIME_LIMIT_REACHED): "time_limit_reached",
    int(_S.OSQP_NON_CVX): "non_convex",
    int(_S.OSQP_SIGINT): "interrupted",
    int(_S.OSQP_UNSOLVED): "unsolved",
}
#: Pseudo-statuses of our own, beyond OSQP's values.
STATUS_SOLVER_ERROR = -1  # the wrapper raised (bad data, ...)
STATUS_INVALID_SOLUTION = -2  # "solved" but non-finite / placeholder values
STATUS_NOT_SOLVED = 0  # no solve this step (bad measurement)
STATUS_NAMES[STATUS_SOLVER_ERROR] = "solver_error"
STATUS_NAMES[STATUS_INVALID_SOLUTION] = "invalid_solution"
STATUS_NAMES[STATUS_NOT_SOLVED] = "not_solved"

FALLBACKS = ("none", "shifted_plan", "paper", "hold")
_FB_NONE, _FB_SHIFT, _FB_PAPER, _FB_HOLD = range(4)


_SOLVED = int(_S.OSQP_SOLVED)
_SOLVED_INACCURATE = int(_S.OSQP_SOLVED_INACCURATE)


@dataclass(frozen=True)
class QpSolution:
    """One raw solve (see :meth:`MpcController.solve_qp`), natural units."""

    status: str
    u0: Array  # (2,) first move before any projection [N/s]
    v: Array  # (N, 2) planned decoupled inputs
    z: Array  # (N+1, 4) predicted z, z[0] = T* x
    slack: Array  # (N,) grip deficit [N]
    iterations: int
    run_time: float  # s, OSQP's own


def _valid(sol: Array, y: Array) -> bool:
    """Finite and free of OSQP's placeholder (2.143e9, which ``np.isnan`` misses).

    One dot product each: NaN/inf propagate, and ``|x_i| >= 1e9`` for any ``i``
    makes ``x.x >= 1e18``.
    """
    return float(sol @ sol) < _MAX_SCALED_VALUE**2 and math.isfinite(float(y @ y))


def _percentile(values: Sequence[float], q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


# ---------------------------------------------------------------------------
# The controller
# ---------------------------------------------------------------------------


class MpcController(Controller):
    """OSQP MPC in the decoupled coordinates with push-only constraints hard."""

    type = "mpc"

    def __init__(self, params: Params, task: Task, dt: float, settings: MpcSettings | None = None) -> None:
        super().__init__(params, task, dt)
        self.settings = s = settings or MpcSettings()
        self.set_delay_compensation(s.delay_compensation)
        self.qp = qp = MpcProblem(params, dt, s)
        self._L = qp.layout
        self._block = max(1000, 10 * s.horizon)
        self._paper = PaperController(params, task, dt, PaperSettings(planner="actual"))
        # first-move projection: F(u) = Fx x + Fu u >= F_min + margin, F = [F1, -F2] next step
        C2 = self._C[1]
        negF2 = C2 - params.mo * self._T[2]
        Fr = np.vstack([C2, negF2])
        self._Fx = Fr @ self._Ad
        Fu = Fr @ self._Bd
        self._a11, self._a12 = float(Fu[0, 0]), float(Fu[0, 1])
        self._a21, self._a22 = float(Fu[1, 0]), float(Fu[1, 1])
        self._F_lo = s.constraints.F_min + PROJECTION_MARGIN
        # hot-path constants
        self._Mx = qp.Mx
        self._shift = np.zeros(qp.Mx.shape[0])
        self._K_t = tuple(self._K.ravel().tolist())
        self._bSw_t = tuple((qp.beta * qp.scales.input[None, :]).ravel().tolist())
        self._Fx_t = tuple(self._Fx.ravel().tolist())
        self._SF = qp.scales.slack
        self._w0 = qp.layout.w_at(0)
        self._e1_F = qp.layout.e_at(1).start + 3  # F1 error at k = 1
        self._x0rows = qp.rows.x0
        self._grip_rows = qp.rows.grip
        self._e = qp.layout.e
        self._D = qp.push_rows_matrix()
        self._viol_buf = np.zeros(2 * qp.N)
        self._q_slack = s.weights.grip_l1 * qp.scales.slack
        self._s1 = qp.layout.s_at(1)
        self._slack_tol = GRIP_SLACK_REPORT / qp.scales.slack
        self._warm = s.solver.warm_start
        self._fresh = s.fresh_steps
        self._accept_inaccurate = s.solver.accept_inaccurate
        # warm start: OSQP's own (the previous x, y as they are); zeros after a failure
        self._zero_x = np.zeros(qp.layout.n)
        self._zero_y = np.zeros(qp.rows.m)
        self._l = np.zeros(qp.rows.m)
        self._u = np.zeros(qp.rows.m)
        self._prob = osqp.OSQP()
        self._setup_solver()
        self._clear_run()

    # -- construction helpers ----------------------------------------------
    def _setup_solver(self) -> None:
        qp = self.qp
        lo = np.full(qp.rows.m, -np.inf)
        hi = np.full(qp.rows.m, np.inf)
        lo[qp.rows.dyn0] = hi[qp.rows.dyn0] = 0.0
        lo[qp.rows.dyn] = hi[qp.rows.dyn] = 0.0
        self._prob.setup(qp.P, qp.q, qp.A, lo, hi, **qp.osqp_settings())

    def _clear_run(self) -> None:
        self._tb = math.nan  # start time of the tabulated block [s]
        self._ib = 0  # index of the current step in the block
        self._blockL = self._blockU = self._blockPmin = None
        self._blockC_list: list[list[float]] = []
        self._blockZ = self._blockV = self._blockFI = None
        self._plan_x: Array | None = None  # last accepted solution (scaled)
        self._plan_y: Array | None = None
        self._plan_vref: Array | None = None
        self._plan_age = 0  # steps since the last accepted plan
        self._x_pred: tuple[Array, Array] | None = None  # (x, u) of the last step
        self._have_ws = False
        self._last_F1_plan = 0.0
        # run metrics
        # Per-step statistics as packed doubles (8 B a step; a list of floats costs 32 B):
        # a 60 s run at 1 kHz keeps 2 MB instead of 8 MB.
        self._osqp_us = array("d")
        self._step_us = array("d")
        self._iters = array("d")
        self._grip_dual = array("d")
        self._status_counts: dict[int, int] = {}
        self._fb_counts = [0, 0, 0, 0]
        self._projections = 0
        self._bad_measurements = 0
        self._viol_first = 0.0
        self._viol_plan = 0.0
        self._pull_max = 0.0
        self._grip_slack_steps = 0

    # -- Controller hooks ---------------------------------------------------
    def _reset(self, t0: float, measurement: Measurement) -> None:
        self._clear_run()
        self._setup_solver()

    def step(self, t: float, measurement: Measurement) -> Command:
        t_start = time.perf_counter()
        cmd = super().step(t, measurement)
        self._step_us.append((time.perf_counter() - t_start) * 1e6)
        pd = cmd.info.get("pull_demand", math.nan)
        if pd > self._pull_max:  # NaN compares False: a bad step has its own count
            self._pull_max = pd
        return cmd

    def _compute(self, t: float, x: Array, measurement: Measurement) -> tuple[Array, dict[str, float]]:
        i = self._block_index(t)
        lo, hi, r, shift = self._l, self._u, self._x0rows, self._shift
        np.copyto(lo, self._blockL[i])
        np.copyto(hi, self._blockU[i])
        np.dot(self._Mx, x, out=shift)
        lo_r, hi_r = lo[r], hi[r]
        np.add(lo_r, shift, out=lo_r)
        np.add(hi_r, shift, out=hi_r)
        status, sol, y = self._solve(lo, hi)
        if sol is not None:
            self._record_plan(sol, y, i)
            # u = K x + beta (v_ref_0 + S_w w~_0), in scalars (2x4: numpy costs more than it saves)
            x1, x2, x3, x4 = x.tolist()
            w1, w2 = sol[self._w0].tolist()
            c1, c2 = self._blockC_list[i]
            k, b = self._K_t, self._bSw_t
            u_cmd = np.array(
                [
                    c1 + k[0] * x1 + k[1] * x2 + k[2] * x3 + k[3] * x4 + b[0] * w1 + b[1] * w2,
                    c2 + k[4] * x1 + k[5] * x2 + k[6] * x3 + k[7] * x4 + b[2] * w1 + b[3] * w2,
                ]
            )
            F1_plan = float(self._blockZ[i + 1, 3] + self._SF * sol[self._e1_F])
            fb = _FB_NONE
        else:
            u_cmd, F1_plan, fb = self._fallback(t, x, measurement)
        return self._finish(x, u_cmd, F1_plan, fb, status, i)

    def _on_bad_measurement(self, t: float, measurement: Measurement) -> tuple[Array, dict[str, float]]:
        self._bad_measurements += 1
        self._count_status(STATUS_NOT_SOLVED)
        i = self._block_index(t)
        self._have_ws = False
        if self._x_pred is None:  # no state estimate at all: hold the actuator forces
            self._plan_age += 1
            self._fb_counts[_FB_HOLD] += 1
            return np.zeros(2), self._info(self._last_F1_plan, _FB_HOLD, STATUS_NOT_SOLVED, i, False)
        # the model-predicted state; the controller's own actuator forces are known exactly
        x = self._Ad @ self._x_pred[0] + self._Bd @ self._x_pred[1]
        x[2:] = self._tau
        u_cmd, F1_plan, fb = self._fallback(t, x, measurement)
        return self._finish(x, u_cmd, F1_plan, fb, STATUS_NOT_SOLVED, i)

    # -- pieces -------------------------------------------------------------
    def _solve(self, lo: Array, hi: Array) -> tuple[int, Array | None, Array | None]:
        """Update, solve, classify.  Returns ``(status, x, y)``; ``x`` is None unless accepted."""
        prob = self._prob
        try:
            if self._warm and not self._have_ws:
                # after a failure OSQP's iterate is not a start: the reference (zero error) is
                prob.warm_start(x=self._zero_x, y=self._zero_y)
            prob.update(l=lo, u=hi)
            res = prob.solve(raise_error=False)
        except (osqp.OSQPException, ValueError):
            self._count_status(STATUS_SOLVER_ERROR)
            self._have_ws = False
            return STATUS_SOLVER_ERROR, None, None
        info = res.info
        status = int(info.status_val)
        self._osqp_us.append(info.run_time * 1e6)
        self._iters.append(int(info.iter))
        sol, y = res.x, res.y
        ok = status == _SOLVED or (status == _SOLVED_INACCURATE and self._accept_inaccurate)
        if ok and not _valid(sol, y):
            status, ok = STATUS_INVALID_SOLUTION, False
        self._count_status(status)
        self._have_ws = ok
        return (status, sol, y) if ok else (status, None, None)

    def _count_status(self, status: int) -> None:
        self._status_counts[status] = self._status_counts.get(status, 0) + 1

    def _finish(
        self, x: Array, u_cmd: Array, F1_plan: float, fb: int, status: int, i: int
    ) -> tuple[Array, dict[str, float]]:
        u_cmd, projected = self._project(x, u_cmd, fb == _FB_NONE)
        self._fb_counts[fb] += 1
        self._x_pred = (x, u_cmd)  # predicted lazily, only a bad measurement needs it
        self._last_F1_plan = F1_plan
        return u_cmd, self._info(F1_plan, fb, status, i, projected)

    def _info(self, F1_plan: float, fb: int, status: int, i: int, projected: bool) -> dict[str, float]:
        return {
            "F1_d": F1_plan,
            "F_I_d": float(self._blockFI[i]),
            "status": float(status),
            "fallback": float(fb != _FB_NONE),
            "fallback_kind": float(fb),
            "projected": float(projected),
            "plan_age": float(self._plan_age),
        }

    def _block_index(self, t: float) -> int:
        """Index of ``t`` in the tabulated block; rebuilds the block when ``t`` leaves it."""
        if self._blockL is not None:
            i = self._ib + 1
            if i < self._block and abs(t - (self._tb + i * self.dt)) <= 1e-6 * self.dt:
                self._ib = i
                return i
            k = round((t - self._tb) / self.dt)  # a repeated or skipped grid instant
            if 0 <= k < self._block and abs(t - (self._tb + k * self.dt)) <= 1e-6 * self.dt:
                self._ib = k
                return k
        self._build_block(t)
        return 0

    def _build_block(self, t: float) -> None:
        qp = self.qp
        pv = reference_preview(
            self.task, self.params, self.dt, t, self._block + qp.N, qp.Az, qp.Bz, qp.scales
        )
        self._blockL, self._blockU, C = qp.bound_table(pv, self._block)
        self._blockC_list = C.tolist()
        self._blockPmin = qp.push_bounds(pv, self._block)
        self._blockZ, self._blockV, self._blockFI = pv.z, pv.v, pv.F_I_d
        self._blockPreview = pv
        self._tb = float(t)
        self._ib = 0

    def _record_plan(self, sol: Array, y: Array, i: int) -> None:
        self._plan_x = sol
        self._plan_vref = self._blockV[i : i + self.qp.N]  # a view: survives a block rebuild
        self._plan_age = 0
        # raw solver violation of the hard push rows against F_min (no back-off), scaled:
        # rows [F1_1..F1_N, -F2_1..-F2_N] = D e~, bounds Pmin[i]
        r = self._viol_buf
        np.dot(self._D, sol[self._e], out=r)
        np.subtract(self._blockPmin[i], r, out=r)
        worst = float(r.max())
        if worst > self._viol_plan:
            self._viol_plan = worst
        # grip multiplier (OSQP: y < 0 on an active lower bound).  With the push-only bound
        # folded into the slack's upper bound, a binding push row adds its own multiplier
        # on top; clip at the L1 price, where the slack is in use anyway.
        g = -float(y[self._grip_rows].min())
        self._grip_dual.append(g if g < self._q_slack else self._q_slack)
        if sol[self._s1] > self._slack_tol:
            self._grip_slack_steps += 1

    def _fallback(self, t: float, x: Array, measurement: Measurement) -> tuple[Array, float, int]:
        """Shifted previous plan while fresh, else the paper's law with the 'actual' planner."""
        self._plan_age += 1
        age = self._plan_age
        if self._plan_x is not None and age <= self._fresh:
            w = self._plan_x[self._L.w_at(age)] * self.qp.scales.input
            v = self._plan_vref[age] + w
            u = self._K @ x + self._beta @ v
            F1_next = float(self._Fx[0] @ x + self._a11 * u[0] + self._a12 * u[1])
            return u, F1_next, _FB_SHIFT
        u, info = self._paper._compute(t, x, measurement)
        return np.asarray(u, dtype=float), float(info["F1_d"]), _FB_PAPER

    def _project(self, x: Array, u: Array, from_qp: bool = False) -> tuple[Array, bool]:
        """Closest ``u`` (Euclidean) whose model-predicted next ``F1``, ``-F2`` are ``>= F_min``.

        The target is ``F_min + PROJECTION_MARGIN``: the base class evaluates the
        same forces in another order, and round-off must not show as a pull.
        """
        x1, x2, x3, x4 = x.tolist()
        F = self._Fx_t
        f1 = F[0] * x1 + F[1] * x2 + F[2] * x3 + F[3] * x4
        f2 = F[4] * x1 + F[5] * x2 + F[6] * x3 + F[7] * x4
        u1, u2 = u.tolist()
        a11, a12, a21, a22, lo = self._a11, self._a12, self._a21, self._a22, self._F_lo
        g1 = f1 + a11 * u1 + a12 * u2 - lo
        g2 = f2 + a21 * u1 + a22 * u2 - lo
        if from_qp:  # the solver's own first move, against F_min [N]
            worst = PROJECTION_MARGIN - (g1 if g1 < g2 else g2)
            if worst > self._viol_first:
                self._viol_first = worst
        if g1 >= 0.0 and g2 >= 0.0:
            return u, False
        self._projections += 1
        # candidates in order: onto line 1 (if 2 then holds), onto line 2 (if 1 holds), the vertex
        if g1 < 0.0:
            s = -g1 / (a11 * a11 + a12 * a12)
            c1, c2 = u1 + s * a11, u2 + s * a12
            if f2 + a21 * c1 + a22 * c2 - lo >= 0.0:
                return np.array([c1, c2]), True
        if g2 < 0.0:
            s = -g2 / (a21 * a21 + a22 * a22)
            c1, c2 = u1 + s * a21, u2 + s * a22
            if f1 + a11 * c1 + a12 * c2 - lo >= 0.0:
                return np.array([c1, c2]), True
        det = a11 * a22 - a12 * a21
        r1, r2 = lo - f1, lo - f2
        return np.array([(r1 * a22 - a12 * r2) / det, (a11 * r2 - a21 * r1) / det]), True

    # -- diagnostics ----------------------------------------------------------
    def solve_qp(self, t: float, x: Array) -> QpSolution:
        """Solve the QP once at time ``t`` and model state ``x``; raw, nothing applied.

        For tests and benchmarks: no projection, no fallback, no run metrics
        (OSQP's warm-start state does change).  ``t`` must lie on the control
        grid of the current block or starts a new one.
        """
        qp = self.qp
        N = qp.N
        i = self._block_index(t)
        x = np.asarray(x, dtype=float)
        lo = self._blockL[i].copy()
        hi = self._blockU[i].copy()
        lo[self._x0rows] += qp.Mx @ x
        hi[self._x0rows] += qp.Mx @ x
        self._prob.update(l=lo, u=hi)
        res = self._prob.solve(raise_error=False)
        sol = res.x
        pv = self.preview_at(t)
        w = sol[qp.layout.w].reshape(N, 2) * qp.scales.input[None, :]
        e = sol[qp.layout.e].reshape(N, 4) * qp.scales.state[None, :]
        v = pv.v[:N] + w
        z = np.vstack([self._T @ x, pv.z[1 : N + 1] + e])
        return QpSolution(
            status=STATUS_NAMES.get(int(res.info.status_val), str(res.info.status_val)),
            u0=self._K @ x + self._beta @ v[0],
            v=v,
            z=z,
            slack=sol[qp.layout.s] * qp.scales.slack,
            iterations=int(res.info.iter),
            run_time=float(res.info.run_time),
        )

    def preview_at(self, t: float) -> Preview:
        """The reference preview the QP at grid time ``t`` uses (``N`` steps)."""
        i = self._block_index(t)
        N, pv = self.qp.N, self._blockPreview
        return Preview(
            t0=float(t),
            z=pv.z[i : i + N + 1],
            v=pv.v[i : i + N],
            d=pv.d[i : i + N],
            F_I_d=pv.F_I_d[i : i + N + 1],
        )

    # -- metrics ------------------------------------------------------------
    def metrics(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for name, vals in (("osqp_run_time_us", self._osqp_us), ("step_time_us", self._step_us)):
            out[f"{name}_p50"] = _percentile(vals, 50)
            out[f"{name}_p90"] = _percentile(vals, 90)
            out[f"{name}_p99"] = _percentile(vals, 99)
            out[f"{name}_max"] = float(max(vals)) if vals else math.nan
        out["iterations_p50"] = _percentile(self._iters, 50)
        out["iterations_max"] = float(max(self._iters)) if self._iters else math.nan
        for code, name in STATUS_NAMES.items():
            out[f"status_{name}"] = float(self._status_counts.get(code, 0))
        for k, name in enumerate(FALLBACKS):
            out[f"fallback_{name}"] = float(self._fb_counts[k])
        out["fallback_total"] = float(sum(self._fb_counts[1:]))
        out["projections"] = float(self._projections)
        out["bad_measurements"] = float(self._bad_measurements)
        out["raw_violation_first_max_N"] = self._viol_first
        out["raw_violation_plan_max_N"] = self._viol_plan * self._SF
        out["pull_demand_max_N"] = self._pull_max
        # duals are per scaled slack unit; grip_l1 is per N: divide by the slack scale
        gd = np.frombuffer(self._grip_dual, dtype=float) / self._SF
        out["grip_dual_p50"] = _percentile(gd, 50)
        out["grip_dual_p99"] = _percentile(gd, 99)
        out["grip_dual_max"] = float(gd.max()) if gd.size else math.nan
        out["grip_l1"] = self.settings.weights.grip_l1
        out["grip_slack_steps"] = float(self._grip_slack_steps)
        return out
