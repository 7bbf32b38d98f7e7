"""The MPC's quadratic program written readably in cvxpy.

This is the check on the hand-assembled OSQP matrices of
:mod:`mpc_push.controllers.mpc.controller`: the same optimisation problem, written the
way DESIGN.md §3 states it — absolute decoupled coordinates ``z``, ``v`` in
natural units, no error coordinates, no scaling, the push-only and the grip
constraints as separate rows, the terminal cost from its own Riccati solve.
The tests compare its first move with the OSQP path on random states.

It also serves the benchmark as "a cvxpy re-solve of the same QP": the
problem is built once with parameters (DPP), so a re-solve costs cvxpy's
parameter mapping plus the solver.

Only the reference preview (``z_ref``, ``v_ref``, ``F_I_d`` on the horizon's
grid) is shared with the fast path: it defines the problem's data, not its
assembly.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.linalg

from mpc_push.controllers.base import Array
from mpc_push.controllers.mpc.controller import MpcSettings, Preview
from mpc_push.core import model
from mpc_push.core.model import Params


@dataclass(frozen=True)
class ReferenceSolution:
    """One solve: ``u0`` is the raw first move (no projection)."""

    status: str
    u0: Array  # (2,) [N/s]
    v: Array  # (N, 2) decoupled inputs
    z: Array  # (N+1, 4) predicted z, z[0] = T* x
    slack: Array  # (N,) grip deficit [N]
    objective: float


class ReferenceMpc:
    """The MPC's QP in cvxpy (natural units, absolute coordinates).

    Parameters
    ----------
    params, dt, settings
        As for :class:`~mpc_push.controllers.mpc.MpcController`.
    """

    def __init__(self, params: Params, dt: float, settings: MpcSettings | None = None) -> None:
        self.params, self.dt = params, float(dt)
        self.settings = s = settings or MpcSettings()
        N, w, c = s.horizon, s.weights, s.constraints
        self.N = N
        Az, Bz = model.discrete_z_model_sampled(params, dt)
        T, Ti = model.T_star(params), model.T_star_inv(params)
        K, beta = model.decoupling_gains(params)
        self.T, self.K, self.beta = T, K, beta
        Q = np.diag([w.position, w.velocity, w.acceleration, w.force])
        R = np.diag(w.input)
        Pf = scipy.linalg.solve_discrete_are(Az, Bz, Q, R)
        Lf = np.linalg.cholesky(0.5 * (Pf + Pf.T))  # |e|_Pf^2 = |Lf' e|^2, keeps the problem DPP
        mo = params.mo

        # data of one solve
        self.z0 = cp.Parameter(4, name="z0")
        self.z_ref = cp.Parameter((N + 1, 4), name="z_ref")
        self.v_ref = cp.Parameter((N, 2), name="v_ref")
        self.F_I_d = cp.Parameter(N, name="F_I_d")  # at predicted steps k = 1..N

        z = cp.Variable((N + 1, 4), name="z")
        v = cp.Variable((N, 2), name="v")
        slack = cp.Variable(N, nonneg=True, name="grip_deficit")
        self._z, self._v, self._s = z, v, slack

        push_min = np.full(N, c.F_min)
        push_min[0] += c.back_off
        cons = [z[0] == self.z0]
        for k in range(N):
            cons.append(z[k + 1] == Az @ z[k] + Bz @ v[k])
        # The true object mass is m_o + d for d in these cases (just the model's without
        # mass_uncertainty). Then a_true = z3 m/(m + d), F1 = tau1 - m1 a_true - b1 v - c1 x,
        # -F2 = F1 - (m_o + d) a_true, written here from those definitions.
        D, m, m1 = c.mass_uncertainty, params.m, params.m1
        for d in (0.0,) if D == 0.0 else (D, -D):
            a_true = z[1:, 2] * (m / (m + d))
            F1 = z[1:, 3] + m1 * (z[1:, 2] - a_true)
            minus_F2 = F1 - (mo + d) * a_true
            cons += [
                F1 >= push_min,  # palm 1 pushes
                minus_F2 >= push_min,  # palm 2 pushes
                F1 + slack >= self.F_I_d,  # grip, soft
                minus_F2 + slack >= self.F_I_d,
            ]
        if c.tau_max is not None:
            tau = z[1:] @ Ti[2:4].T
            cons.append(cp.abs(tau) <= c.tau_max)
        if c.rate_max is not None:
            u = z[:-1] @ (K @ Ti).T + v @ beta.T
            cons.append(cp.abs(u) <= c.rate_max)

        ez = z - self.z_ref
        ev = v - self.v_ref
        stage = cp.sum_squares(ez[1:N] @ np.sqrt(Q)) if N > 1 else 0.0
        cost = (
            stage
            + cp.sum_squares(Lf.T @ ez[N])
            + cp.sum_squares(ev @ np.sqrt(R))
            + w.grip_l1 * cp.sum(slack)
            + w.grip_quadratic * cp.sum_squares(slack)
        )
        self.problem = cp.Problem(cp.Minimize(cost), cons)

    def solve(
        self, x: Array, preview: Preview, solver: str = "CLARABEL", **solver_options: object
    ) -> ReferenceSolution:
        """Solve at the model state ``x = [x_o, x_o', tau1, tau2]``, ``preview`` from step 0."""
        N = self.N
        x = np.asarray(x, dtype=float)
        self.z0.value = self.T @ x
        self.z_ref.value = preview.z[: N + 1]
        self.v_ref.value = preview.v[:N]
        self.F_I_d.value = preview.F_I_d[1 : N + 1]
        self.problem.solve(solver=solver, **solver_options)
        if self._v.value is None:
            nan = np.full(2, np.nan)
            return ReferenceSolution(
                self.problem.status,
                nan,
                np.full((N, 2), np.nan),
                np.full((N + 1, 4), np.nan),
                np.full(N, np.nan),
                np.nan,
            )
        v = np.asarray(self._v.value)
        u0 = self.K @ x + self.beta @ v[0]
        return ReferenceSolution(
            self.problem.status,
            u0,
            v,
            np.asarray(self._z.value),
            np.asarray(self._s.value),
            float(self.problem.value),
        )
