"""The reference the MPC tracks: the preview on the control grid and its bound table.

Preview
-------
``z_ref[k] = [x_d, x_d', x_d'', F1_d]`` on the grid ``t0 + k dt``, with
``F1_d`` the force planner (eq. 21, :func:`mpc_push.core.planner.plan_F1`) on
the *reference* acceleration: the force objective of :mod:`.problem`.
``v_ref[k]`` is the weighted least-squares decoupled input that best realises
the reference step ``z_ref[k] -> z_ref[k+1]`` under the sampled model (the
weights are the state scales, :class:`~.layout.Scales`); the residual it
leaves, ``d_k = Az z_ref[k] + Bz v_ref[k] - z_ref[k+1]``, is O(dt^4) on the
motion chain and enters the dynamics rows' right-hand side, so the error
model is exact too.

Bound table
-----------
The QP's right-hand sides depend on the reference only, except the ``x0``
rows (:attr:`~.layout.RowLayout.x0`), which are affine in the measured state.
:class:`ReferenceTable` tabulates the reference parts for a block of control
steps at once and rebuilds the block when it runs out or the time leaves its
grid, so a step only adds ``Mx x`` on the ``x0`` rows.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mpc_push.controllers.base import Array
from mpc_push.controllers.mpc.layout import Scales
from mpc_push.core.model import Params
from mpc_push.core.task import Task

if TYPE_CHECKING:
    from mpc_push.controllers.mpc.problem import MpcProblem


@dataclass(frozen=True, slots=True)
class Preview:
    """The reference on the grid ``t0 + k dt``, ``k = 0..n`` (natural units).

    Attributes
    ----------
    t0 : float
        Time of ``k = 0`` [s].
    z : ndarray, shape (n+1, 4)
        ``[x_d, x_d', x_d'', F1_d]``, ``F1_d`` eq. 21 on the reference acceleration.
    v : ndarray, shape (n, 2)
        The decoupled input that best realises ``z[k] -> z[k+1]`` (see the module notes).
    d : ndarray, shape (n, 4)
        ``Az z[k] + Bz v[k] - z[k+1]``: what ``v`` leaves.
    F_I_d : ndarray, shape (n+1,)
        The desired interaction force [N].
    """

    t0: float
    z: Array
    v: Array
    d: Array
    F_I_d: Array


def reference_preview(
    task: Task, params: Params, dt: float, t0: float, n: int, Az: Array, Bz: Array, scales: Scales
) -> Preview:
    """Sample the task on ``t0 + k dt`` for ``k = 0..n`` and derive ``v_ref`` and ``d``.

    Parameters
    ----------
    task : Task
        The reference motion and interaction force.
    params : Params
        The model parameters (the planner's ``m_o``).
    dt : float
        Control period [s].
    t0 : float
        First grid time [s].
    n : int
        Number of steps.
    Az, Bz : ndarray
        The sampled z-model (:func:`~.problem.sampled_z_model`).
    scales : Scales
        The state scales weight the least-squares fit of ``v_ref``.
    """
    t = t0 + dt * np.arange(n + 1)
    ref = task.reference(t)
    F_I_d, _ = task.force_reference(t)
    a = np.asarray(ref.a, dtype=float)
    # eq. 21 on the reference acceleration, per grid point: plan_F1's F1_d, vectorised with the
    # same operations in the same order (bit for bit, tested)
    F1_d = 0.5 * params.mo * (a + np.abs(a)) + np.asarray(F_I_d, dtype=float)
    z = np.column_stack([ref.x, ref.v, a, F1_d]).astype(float)
    Bs = Bz / scales.state[:, None]  # rows in state scales
    G = np.linalg.pinv(Bs) / scales.state[None, :]  # v = G (z_next - Az z)
    step = z[1:] - z[:-1] @ Az.T
    v = step @ G.T
    d = z[:-1] @ Az.T + v @ Bz.T - z[1:]
    return Preview(t0=float(t0), z=z, v=v, d=d, F_I_d=np.asarray(F_I_d, dtype=float))


@dataclass(frozen=True, slots=True)
class BoundBlock:
    """The reference part of the QP bounds for control steps ``i = 0..steps-1`` from ``t0``.

    Attributes
    ----------
    t0 : float
        Time of step ``i = 0`` [s].
    preview : Preview
        The reference over ``steps + N`` steps from ``t0``.
    lower, upper : ndarray, shape (steps, m)
        Reference part of OSQP's ``l``, ``u`` (:meth:`~.problem.MpcProblem.bound_table`).
    move_offset : list of [float, float]
        ``beta v_ref_0`` of each step: the reference part of the first move [N/s].
    push_min : ndarray, shape (steps, 2N)
        The push-only bound ``F_min`` on the push rows (no back-off), scaled
        (:meth:`~.problem.MpcProblem.push_bounds`).
    """

    t0: float
    preview: Preview
    lower: Array
    upper: Array
    move_offset: list[list[float]]
    push_min: Array

    @property
    def steps(self) -> int:
        """Number of control steps the block tabulates."""
        return len(self.move_offset)


class ReferenceTable:
    """The bound table of the current block of control steps, rebuilt on demand.

    Parameters
    ----------
    problem : MpcProblem
        The QP whose bounds are tabulated.
    task : Task
        The reference.
    steps : int
        Block length [control steps]; a rebuild costs about one
        ``bound_table`` of that many steps.
    """

    __slots__ = ("_block", "_i", "problem", "steps", "task")

    def __init__(self, problem: MpcProblem, task: Task, steps: int) -> None:
        self.problem = problem
        self.task = task
        self.steps = steps
        self.clear()

    def clear(self) -> None:
        """Forget the block (a new run)."""
        self._block: BoundBlock | None = None
        self._i = 0  # index of the current step in the block

    def at(self, t: float) -> tuple[BoundBlock, int]:
        """The block holding grid time ``t`` and the index of ``t`` in it.

        Rebuilds the block at ``t`` when ``t`` is not on its grid (a new run,
        the block ran out, or a time off the grid).  A repeated or skipped
        grid instant stays in the block.
        """
        block, dt = self._block, self.problem.dt
        if block is not None:
            steps = block.steps
            i = self._i + 1
            if i < steps and abs(t - (block.t0 + i * dt)) <= 1e-6 * dt:
                self._i = i
                return block, i
            k = round((t - block.t0) / dt)  # a repeated or skipped grid instant
            if 0 <= k < steps and abs(t - (block.t0 + k * dt)) <= 1e-6 * dt:
                self._i = k
                return block, k
        block = self._build(t, self.steps)
        self._block, self._i = block, 0
        return block, 0

    def refresh_grip(self) -> None:
        """The current block's grip rows, from the current step on, after the mass cases changed alone."""
        block = self._block
        if block is not None:
            self.problem.refresh_grip(block.preview, block.lower, self._i)

    def rebuild(self, t: float, steps: int) -> None:
        """A block of ``steps`` control steps at grid time ``t``, now (the QP's model changed).

        Shorter than :attr:`steps` when the rebuild is paid inside a control
        step (the adaptive MPC's update): the next block is a full one again.
        """
        self._block, self._i = self._build(t, max(1, min(steps, self.steps))), 0

    def preview_at(self, t: float) -> Preview:
        """The reference preview the QP at grid time ``t`` uses (``N`` steps)."""
        block, i = self.at(t)
        N, pv = self.problem.N, block.preview
        return Preview(
            t0=float(t),
            z=pv.z[i : i + N + 1],
            v=pv.v[i : i + N],
            d=pv.d[i : i + N],
            F_I_d=pv.F_I_d[i : i + N + 1],
        )

    def _build(self, t: float, steps: int) -> BoundBlock:
        qp = self.problem
        pv = reference_preview(self.task, qp.params, qp.dt, t, steps + qp.N, qp.Az, qp.Bz, qp.scales)
        lower, upper, C = qp.bound_table(pv, steps)
        return BoundBlock(float(t), pv, lower, upper, C.tolist(), qp.push_bounds(pv, steps))
