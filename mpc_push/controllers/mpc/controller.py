"""MPC on OSQP with the push-only constraints hard (YAML ``type: mpc``; docs/design.md §3).

The controller composes one object per concept:

* :mod:`.problem`: the sampled z-model, the cost, the rows: ``P``, ``A``, ``q``
  built once (the derivations: force objective, L1 weight bound, robust mass
  rows); :mod:`.layout`: the scales and where each variable and row sits;
* :mod:`.preview`: the reference preview and the bound table of a block of steps;
* :mod:`.solver`: the OSQP session (update, solve, warm start, classification
  by :mod:`.status`);
* :mod:`.policy`: the step around the QP, shared with the cvxpy controller:
  the failure policy and its fallback chain, the first-move projection
  (:mod:`.projection`), the statistics (:mod:`.stats`).

Runtime path
------------
``P``, ``A`` and ``q`` are set up once.  Each step looks its grid time up in
the bound table, writes ``l = L[i] + Mx x`` (and ``u``) on the ``x0`` rows,
updates and solves, checks the status and the values, maps ``w~_0`` back to
``u`` and projects it.  Where the time of a step goes (OSQP, the osqp-python
wrapper, this package, the base class) is measured by
``benchmarks/bench_mpc.py``.
"""

from __future__ import annotations

import numpy as np

from mpc_push.controllers.base import Array, Measurement
from mpc_push.controllers.mpc.policy import MpcBase
from mpc_push.controllers.mpc.preview import Preview, ReferenceTable
from mpc_push.controllers.mpc.problem import MpcProblem, QpSolution, SolutionReader
from mpc_push.controllers.mpc.settings import MpcSettings
from mpc_push.controllers.mpc.solver import OsqpSession
from mpc_push.controllers.mpc.stats import GRIP_SLACK_REPORT
from mpc_push.controllers.mpc.status import STATUS_NAMES
from mpc_push.core.model import Params
from mpc_push.core.task import Task


class MpcController(MpcBase[tuple[Array, Array]]):
    """OSQP MPC in the decoupled coordinates with push-only constraints hard.

    Parameters
    ----------
    params : Params
        The model the controller believes.
    task : Task
        The reference motion and interaction force.
    dt : float
        Control period [s].
    settings : MpcSettings, optional
        Defaults to ``MpcSettings()``.

    Attributes
    ----------
    problem : MpcProblem
        The QP.
    reference : ReferenceTable
        The bound table of the current block of control steps.
    solver : OsqpSession
        The OSQP problem and its warm-start state.
    reader : SolutionReader
        Maps a scaled solution to natural units.
    """

    type = "mpc"

    def __init__(self, params: Params, task: Task, dt: float, settings: MpcSettings | None = None) -> None:
        s = settings or MpcSettings()
        super().__init__(params, task, dt, s, solve_time_key="osqp_run_time_us")
        self.problem = MpcProblem(params, dt, s)
        self.reference = ReferenceTable(self.problem, task, steps=max(1000, 10 * s.horizon))
        self.solver = OsqpSession(self.problem)
        self.reader = SolutionReader.of(self.problem, GRIP_SLACK_REPORT)

    def _reset(self, t0: float, measurement: Measurement) -> None:
        super()._reset(t0, measurement)
        self.reference.clear()
        self.solver.setup()

    def _solve(self, t: float, x: Array) -> tuple[int, Array | None, float, float]:
        block, i = self.reference.at(t)
        F_I_d = float(block.preview.F_I_d[i])
        status, sol, y = self.solver.solve(block, i, x, self.stats)
        if sol is None or y is None:
            return status, None, 0.0, F_I_d
        rd = self.reader
        self.memory.accept((sol, block.preview.v[i : i + self.problem.N]))  # a view: survives a rebuild
        self.stats.record_plan(*rd.quality(sol, y, block.push_min[i]))
        u, F1_plan = rd.first_move(x, sol, block.move_offset[i], block.preview.z[i + 1, 3])
        return status, u, F1_plan, F_I_d

    def _planned_v(self, plan: tuple[Array, Array], k: int) -> Array:
        return self.reader.planned_v(*plan, k)

    def _skip(self, t: float) -> float:
        block, i = self.reference.at(t)  # keeps the table on the grid
        self.solver.warm = False
        return float(block.preview.F_I_d[i])

    # -- diagnostics ----------------------------------------------------------
    def solve_qp(self, t: float, x: Array) -> QpSolution:
        """Solve the QP once at time ``t`` and model state ``x``; raw, nothing applied.

        For tests and benchmarks: no projection, no fallback, no run metrics
        (OSQP's warm-start state does change).  ``t`` must lie on the control
        grid of the current block or starts a new one.
        """
        block, i = self.reference.at(t)
        x = np.asarray(x, dtype=float)
        res = self.solver.solve_raw(block, i, x)
        u0, v, z, slack = self.reader.decode(x, res.x, self.reference.preview_at(t))
        return QpSolution(
            status=STATUS_NAMES.get(int(res.info.status_val), str(res.info.status_val)),
            u0=u0,
            v=v,
            z=z,
            slack=slack,
            iterations=int(res.info.iter),
            run_time=float(res.info.run_time),
        )

    def preview_at(self, t: float) -> Preview:
        """The reference preview the QP at grid time ``t`` uses (``N`` steps)."""
        return self.reference.preview_at(t)
