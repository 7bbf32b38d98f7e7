"""The OSQP session of a run: set up once, then per step update the bounds, solve, classify.

``P``, ``A`` and ``q`` (:class:`~.problem.MpcProblem`) are set up once; a step
writes ``l = L[i] + Mx x`` (and ``u`` alike) on the ``x0`` rows of the
tabulated bounds (:class:`~.preview.ReferenceTable`), calls
``prob.update(l=..., u=...)`` and ``prob.solve(raise_error=False)``, and
classifies the result (:mod:`.status`).

Matrices in place (the adaptive MPC, :mod:`.adaptive`): :meth:`OsqpSession.update_matrices`
hands OSQP new values of ``P`` and ``A`` on the pattern of the setup
(``update(Px=..., Ax=...)``); OSQP then rescales the data and refactorises
its KKT matrix, once, in place: no new setup, the warm start is kept.  The
public ``OSQP.update`` of osqp-python 1.x drops the C call's exit code, so the
session calls the wrapped solver's ``update_data_mat`` itself and checks the
code; the values are checked first (length of the pattern, finite), because
OSQP accepts a wrong count with explicit indices.  What an update costs is
reported by the controller (``adaptive_update_us_*`` in its metrics).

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
from mpc_push.errors import ParameterError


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

    def bounds(self, block: BoundBlock, i: int, x: Array, force: float = 0.0) -> tuple[Array, Array]:
        """``(l, u)`` of step ``i`` of ``block`` at the model state ``x`` (reused buffers).

        ``force`` [N] is a constant force on the object the prediction holds
        (offset-free tracking, :mod:`.adaptive`): ``-F2 = z4 + c2 z3 + f``, so
        the ``-F2`` rows' lower bounds drop by ``f / S_F``.
        """
        lo, hi, r, shift = self._lo, self._hi, self._x0, self._shift
        np.copyto(lo, block.lower[i])
        np.copyto(hi, block.upper[i])
        np.dot(self.problem.Mx, x, out=shift)
        lo_r, hi_r = lo[r], hi[r]
        np.add(lo_r, shift, out=lo_r)
        np.add(hi_r, shift, out=hi_r)
        if force != 0.0:
            g2 = lo[self.problem.rows.grip2]
            np.subtract(g2, force / self.problem.scales.slack, out=g2)
        return lo, hi

    def update_matrices(self, Px: Array | None, Ax: Array) -> int:
        """New values of ``P`` (upper triangle; ``None``: unchanged) and ``A`` on the setup's pattern.

        Returns OSQP's exit code (0: done); a non-zero code leaves the session
        to be set up afresh (:meth:`setup`), which the caller does and counts.
        The values are checked before OSQP sees them: one per pattern entry,
        all finite (else ``ParameterError``: a programming error, not a solver state).
        """
        qp = self.problem
        for name, vals, M in (("Px", Px, qp.P), ("Ax", Ax, qp.A)):
            if vals is None:
                continue
            if vals.shape != (M.nnz,) or not np.all(np.isfinite(vals)):
                raise ParameterError(
                    f"update_matrices: {name} must hold {M.nnz} finite values, got shape {vals.shape}"
                )
        solver = getattr(self.prob, "_solver", None)
        update = getattr(solver, "update_data_mat", None)
        try:
            if update is None:  # another wrapper: its public update (which reports no code)
                if Px is None:
                    self.prob.update(Ax=Ax)
                else:
                    self.prob.update(Px=Px, Ax=Ax)
                return 0
            return int(update(P_x=Px, P_i=None, A_x=Ax, A_i=None))
        except (osqp.OSQPException, ValueError, RuntimeError):
            return -1

    def solve(
        self,
        block: BoundBlock,
        i: int,
        x: Array,
        stats: RunStats,
        force: float = 0.0,
        q: Array | None = None,
    ) -> tuple[int, Array | None, Array | None]:
        """Solve step ``i`` of ``block`` at the model state ``x``: bounds, update, solve, classify.

        Counts the solve in ``stats``.  ``force`` is as in :meth:`bounds`;
        ``q``, if given, is the linear cost of this solve (the adaptive
        force targets, :mod:`.adaptive`).

        Returns
        -------
        status : int
            The status code (:mod:`.status`).
        x, y : ndarray or None
            The scaled primal and dual solution; ``None`` unless accepted.
        """
        lo, hi = self.bounds(block, i, x, force)
        prob = self.prob
        try:
            if self._warm_start and not self.warm:
                # after a failure OSQP's iterate is not a start: the reference (zero error) is
                prob.warm_start(x=self._zero_x, y=self._zero_y)
            if q is None:
                prob.update(l=lo, u=hi)
            else:
                prob.update(q=q, l=lo, u=hi)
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

    def solve_raw(
        self, block: BoundBlock, i: int, x: Array, force: float = 0.0, q: Array | None = None
    ) -> Any:
        """Solve step ``i`` of ``block`` at ``x`` once; OSQP's result as it is (nothing counted)."""
        lo, hi = self.bounds(block, i, x, force)
        if q is None:
            self.prob.update(l=lo, u=hi)
        else:
            self.prob.update(q=q, l=lo, u=hi)
        return self.prob.solve(raise_error=False)
