"""What a solve's outcome means: status codes, acceptance, solution validity.

Accepted: ``solved``; ``solved inaccurate`` if ``solver.accept_inaccurate``
(the first-move projection, :mod:`.projection`, makes its first move safe).
Anything else falls back (:mod:`.policy`): max iterations, time limit,
primal/dual infeasible, non-convex, interrupted, unsolved, an exception from
the solver (:data:`STATUS_SOLVER_ERROR`), and an accepted status whose values
are not a solution (:data:`STATUS_INVALID_SOLUTION`: non-finite values or
OSQP's NaN placeholder, see :func:`valid_solution`).  Every status has a
name in :data:`STATUS_NAMES`, which the run metrics count
(``status_<name>``).

What is applied instead of a rejected solution is a :class:`Fallback`.

The codes are OSQP's; the cvxpy controller maps cvxpy's statuses onto them
(:data:`CVXPY_STATUS`), so both controllers count alike.
"""

from __future__ import annotations

import math
from enum import IntEnum

import osqp

from mpc_push.controllers.base import Array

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
SOLVED = int(_S.OSQP_SOLVED)
SOLVED_INACCURATE = int(_S.OSQP_SOLVED_INACCURATE)
MAX_ITER_REACHED = int(_S.OSQP_MAX_ITER_REACHED)

#: Pseudo-statuses of our own, beyond OSQP's values: the solver raised (bad data, ...).
STATUS_SOLVER_ERROR = -1
#: An accepted status, but non-finite or placeholder values.
STATUS_INVALID_SOLUTION = -2
#: No solve this step (a bad measurement).
STATUS_NOT_SOLVED = 0
STATUS_NAMES[STATUS_SOLVER_ERROR] = "solver_error"
STATUS_NAMES[STATUS_INVALID_SOLUTION] = "invalid_solution"
STATUS_NAMES[STATUS_NOT_SOLVED] = "not_solved"

#: cvxpy's status strings on the codes above.
CVXPY_STATUS: dict[str, int] = {
    "optimal": SOLVED,
    "optimal_inaccurate": SOLVED_INACCURATE,
    "infeasible": int(_S.OSQP_PRIMAL_INFEASIBLE),
    "infeasible_inaccurate": int(_S.OSQP_PRIMAL_INFEASIBLE_INACCURATE),
    "unbounded": int(_S.OSQP_DUAL_INFEASIBLE),
    "unbounded_inaccurate": int(_S.OSQP_DUAL_INFEASIBLE_INACCURATE),
    "infeasible_or_unbounded": int(_S.OSQP_PRIMAL_INFEASIBLE),
    "user_limit": int(_S.OSQP_MAX_ITER_REACHED),
}

#: OSQP's NaN placeholder in solutions of failed solves (``(c_float)0x7fc00000``);
#: ``np.isnan`` does not see it.
OSQP_NAN_PLACEHOLDER = 2143289344.0
#: Any scaled solution entry this large is rejected (placeholder or garbage):
#: it would be 1e9 "acceptable errors" of some quantity.
MAX_SCALED_VALUE = 1e9
_MAX_SQ = MAX_SCALED_VALUE**2


def accepted_statuses(accept_inaccurate: bool) -> frozenset[int]:
    """The statuses whose solves are applied (if their values are valid, :func:`valid_solution`)."""
    return frozenset((SOLVED, SOLVED_INACCURATE) if accept_inaccurate else (SOLVED,))


def valid_solution(x: Array, y: Array) -> bool:
    """Finite and free of OSQP's placeholder (2.143e9, which ``np.isnan`` misses).

    One dot product each: NaN/inf propagate, and ``|x_i| >= 1e9`` for any ``i``
    makes ``x.x >= 1e18``.

    Parameters
    ----------
    x, y : ndarray
        The scaled primal and the dual solution.
    """
    # ndarray.dot, not @: for 1-D arrays it skips the matmul ufunc's dispatch
    return bool(x.dot(x) < _MAX_SQ) and math.isfinite(y.dot(y))


class Fallback(IntEnum):
    """What a step applied, in the order of the fallback chain (see :mod:`.policy`).

    The metrics count each as ``fallback_<name in lower case>``.
    """

    NONE = 0  # the QP's own first move
    SHIFTED_PLAN = 1  # the last accepted plan, advanced
    PAPER = 2  # the paper's law, 'actual' planner
    HOLD = 3  # u = 0, without any state estimate
