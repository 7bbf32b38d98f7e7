"""The OSQP session of a run: set up once, then per step update the bounds, solve, classify.

``P``, ``A`` and ``q`` (:class:`~.problem.MpcProblem`) are set up once; a step
writes ``l = L[i] + Mx x`` (and ``u`` alike) on the ``x0`` rows of the
tabulated bounds (:class:`~.preview.ReferenceTable`), calls
``prob.update(l=..., u=...)`` and ``prob.solve(raise_error=False)``, and
classifies the result (:mod:`.status`).

Warm start: OSQP's own (the last ``x``, ``y`` as they are).  A one-step-shifted
warm start was measured worse (more iterations on the initial-error run and
first moves up to 50 % further from the exact solution at eps 1e-3), and after
a failure OSQP's iterate is no start: the solver restarts from zero error (the
reference).  ``check_termination`` is 5, not OSQP's 25: warm-started, most
solves converge within 5 iterations and the default makes every solve pay for
25.  Timings of these choices: ``benchmarks/bench_mpc.py``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import osqp

from mpc_push.controllers.base import Array
from mpc_push.controllers.mpc.preview import BoundBlock
from mpc_push.controllers.mpc.problem import MpcProblem
from mpc_push.controllers.mpc.settings import MpcSolverSettings
from mpc_push.controllers.mpc.stats import RunStats
from mpc_push.controllers.mpc.status import (
    STATUS_INVALID_SOLUTION,
    STATUS_SOLVER_ERROR,
    accepted_statuses,
    valid_solution,
)


def osqp_settings(s: MpcSolverSettings) -> dict[str, object]:
    """OSQP's keyword settings for ``solver``."""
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


class OsqpSession:
    """One ``osqp.OSQP`` problem for the QP, and what a step does with it.

    Parameters
    ----------
    problem : MpcProblem
        The QP.

    Attributes
    ----------
    prob : osqp.OSQP
        The solver object (replaceable, e.g. by a test's instrumented one:
        it is looked up on every call).
    warm : bool
        Whether the last solve left a usable warm start.
    """

    __slots__ = (
        "_accepted",
        "_hi",
        "_lo",
        "_shift",
        "_warm_start",
        "_x0",
        "_zero_x",
        "_zero_y",
        "prob",
        "problem",
        "warm",
    )

    def __init__(self, problem: MpcProblem) -> None:
        self.problem = problem
        s = problem.settings.solver
        self._warm_start = s.warm_start
        self._accepted = accepted_statuses(s.accept_inaccurate)
        rows = problem.rows
        self._x0 = rows.x0
        self._zero_x = np.zeros(problem.layout.n)
        self._zero_y = np.zeros(rows.m)
        self._lo = np.zeros(rows.m)
        self._hi = np.zeros(rows.m)
        self._shift = np.zeros(problem.Mx.shape[0])
        self.prob = osqp.OSQP()
        self.setup()

    def setup(self) -> None:
        """Set the problem up afresh (a new run): no warm start."""
        qp, rows = self.problem, self.problem.rows
        lo = np.full(rows.m, -np.inf)
        hi = np.full(rows.m, np.inf)
        lo[rows.dyn0] = hi[rows.dyn0] = 0.0
        lo[rows.dyn] = hi[rows.dyn] = 0.0
        self.prob.setup(qp.P, qp.q, qp.A, lo, hi, **osqp_settings(qp.settings.solver))
        self.warm = False

    def bounds(self, block: BoundBlock, i: int, x: Array) -> tuple[Array, Array]:
        """``(l, u)`` of step ``i`` of ``block`` at the model state ``x`` (reused buffers)."""
        lo, hi, r, shift = self._lo, self._hi, self._x0, self._shift
        np.copyto(lo, block.lower[i])
        np.copyto(hi, block.upper[i])
        np.dot(self.problem.Mx, x, out=shift)
        lo_r, hi_r = lo[r], hi[r]
        np.add(lo_r, shift, out=lo_r)
        np.add(hi_r, shift, out=hi_r)
        return lo, hi

    def solve(
        self, block: BoundBlock, i: int, x: Array, stats: RunStats
    ) -> tuple[int, Array | None, Array | None]:
        """Solve step ``i`` of ``block`` at the model state ``x``: bounds, update, solve, classify.

        Counts the solve in ``stats``.

        Returns
        -------
        status : int
            The status code (:mod:`.status`).
        x, y : ndarray or None
            The scaled primal and dual solution; ``None`` unless accepted.
        """
        lo, hi = self.bounds(block, i, x)
        prob = self.prob
        try:
            if self._warm_start and not self.warm:
                # after a failure OSQP's iterate is not a start: the reference (zero error) is
                prob.warm_start(x=self._zero_x, y=self._zero_y)
            prob.update(l=lo, u=hi)
            res = prob.solve(raise_error=False)
        except (osqp.OSQPException, ValueError):
            stats.count_status(STATUS_SOLVER_ERROR)
            self.warm = False
            return STATUS_SOLVER_ERROR, None, None
        info = res.info
        status = int(info.status_val)
        sol, y = res.x, res.y
        ok = status in self._accepted
        if ok and not valid_solution(sol, y):
            status, ok = STATUS_INVALID_SOLUTION, False
        stats.record_solve(info.run_time, int(info.iter), status)
        self.warm = ok
        return (status, sol, y) if ok else (status, None, None)

    def solve_raw(self, block: BoundBlock, i: int, x: Array) -> Any:
        """Solve step ``i`` of ``block`` at ``x`` once; OSQP's result as it is (nothing counted)."""
        lo, hi = self.bounds(block, i, x)
        self.prob.update(l=lo, u=hi)
        return self.prob.solve(raise_error=False)
