"""Per-step statistics of an MPC run and the run metrics they give.

Every status and every fallback is counted; solve times, iterations and the
grip multipliers are kept per step as packed doubles (8 B a step; a list of
floats costs 32 B: a 60 s run at 1 kHz keeps 2 MB instead of 8 MB).
:meth:`RunStats.metrics` is what the controller's ``metrics()`` returns and
the runner writes to ``metrics.json``; the timing keys (``*_us_*``) are
machine-dependent, their meaning and measured values are in
``benchmarks/bench_mpc.py``.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Sequence
from typing import Any

import numpy as np

from mpc_push.controllers.mpc.status import MAX_ITER_REACHED, STATUS_NAMES, Fallback

#: A first-step grip slack above this [N] counts in ``grip_slack_steps`` (the
#: solver's own tolerance leaves slacks of ~1e-3 N).
GRIP_SLACK_REPORT = 0.01
#: Names of the fallback kinds, by value (``fallback_<name>`` in the metrics).
FALLBACK_NAMES = tuple(kind.name.lower() for kind in Fallback)
_NONE = int(Fallback.NONE)
#: Accepted plans a :class:`PlanBuffer` holds before they are read in one block.
PLAN_BLOCK = 32


def _percentile(values: Sequence[float] | np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else math.nan


class RunStats:
    """What one run of an MPC controller collected, step by step.

    Parameters
    ----------
    grip_l1 : float
        The L1 price of the grip slack [1/N], reported with the multipliers.
    solve_time_key : str
        Metric name of the solver's own time per solve (``osqp_run_time_us``).
    max_iter : float
        The solver's iteration limit per solve (``solver.max_iter``); a solve
        that used this many iterations counts in ``iteration_cap_steps``.
        Infinite (the default; the cvxpy MPC): only a ``max_iter_reached``
        status counts, and the metrics have no ``iteration_limit``.

    Attributes
    ----------
    solve_us, step_us, iterations, grip_dual : array of float
        Per solve: the solver's own time [us] and its iterations; per
        accepted plan: the largest grip multiplier clipped at ``grip_l1``
        [1/N]; per step: the whole ``Controller.step`` [us].
    status_counts : dict
        Steps per status code (:data:`~.status.STATUS_NAMES`).
    iteration_cap : int
        Solves that stopped at the iteration limit: ``max_iter`` iterations
        used, or the status ``max_iter_reached``.  OSQP reports such a solve
        ``solved inaccurate`` (accepted) when its last iterate meets the looser
        tolerance, so the status counts alone miss most of them.
    fallbacks : list of int
        Steps per fallback kind (:data:`FALLBACK_NAMES`).
    projections, bad_measurements, grip_slack_steps : int
        Projected moves, non-finite measurements, steps with a first grip
        slack above :data:`GRIP_SLACK_REPORT`.
    violation_first, violation_plan, pull_max : float
        Largest raw push-row violation of the solver's first move and of its
        whole plan, largest logged pull demand [N].
    """

    __slots__ = (
        "bad_measurements",
        "fallbacks",
        "grip_dual",
        "grip_l1",
        "grip_slack_steps",
        "iteration_cap",
        "iterations",
        "max_iter",
        "projections",
        "pull_max",
        "solve_time_key",
        "solve_us",
        "status_counts",
        "step_us",
        "violation_first",
        "violation_plan",
    )

    def __init__(
        self, grip_l1: float, solve_time_key: str = "osqp_run_time_us", max_iter: float = math.inf
    ) -> None:
        self.grip_l1 = grip_l1
        self.solve_time_key = solve_time_key
        self.max_iter = max_iter
        self.clear()

    def clear(self) -> None:
        """Forget everything (a new run)."""
        self.solve_us = array("d")
        self.step_us = array("d")
        self.iterations = array("d")
        self.grip_dual = array("d")
        self.status_counts: dict[int, int] = {}
        self.iteration_cap = 0
        self.fallbacks = [0] * len(FALLBACK_NAMES)
        self.projections = 0
        self.bad_measurements = 0
        self.violation_first = 0.0
        self.violation_plan = 0.0
        self.pull_max = 0.0
        self.grip_slack_steps = 0

    def count_status(self, status: int) -> None:
        """A step's status without a solve to record (a solver error, a bad measurement)."""
        self.status_counts[status] = self.status_counts.get(status, 0) + 1

    def record_solve(self, run_time: float, iterations: int, status: int) -> None:
        """One solve: the solver's own time [s], its iterations and its status (counted)."""
        self.solve_us.append(run_time * 1e6)
        self.iterations.append(iterations)
        if iterations >= self.max_iter or status == MAX_ITER_REACHED:
            self.iteration_cap += 1
        self.status_counts[status] = self.status_counts.get(status, 0) + 1

    def record_plan(self, violation: float, grip_dual: float, slack_used: bool) -> None:
        """An accepted plan: raw push-row violation [N], grip multiplier [1/N], first slack in use."""
        if violation > self.violation_plan:
            self.violation_plan = violation
        self.grip_dual.append(grip_dual)
        if slack_used:
            self.grip_slack_steps += 1

    def record_plans(self, violations: np.ndarray, grip_duals: np.ndarray, slack_used: np.ndarray) -> None:
        """Accepted plans in a block: :meth:`record_plan` of each (arrays of equal length)."""
        if violations.size:
            v = float(violations.max())
            if v > self.violation_plan:
                self.violation_plan = v
            self.grip_dual.extend(grip_duals.tolist())
            self.grip_slack_steps += int(np.count_nonzero(slack_used))

    def record_move(self, fallback: int, projected: bool, shortfall: float) -> None:
        """An applied move: its :class:`~.status.Fallback` kind, the projection's verdict on it [N]."""
        if fallback == _NONE and shortfall > self.violation_first:  # the solver's own first move
            self.violation_first = shortfall
        if projected:
            self.projections += 1
        self.fallbacks[fallback] += 1

    def record_step(self, step_us: float, pull_demand: float) -> None:
        """A whole step: its time [us] and the pull demand the base class logged [N]."""
        self.step_us.append(step_us)
        if pull_demand > self.pull_max:  # NaN compares False: a bad step has its own count
            self.pull_max = pull_demand

    def metrics(self) -> dict[str, float]:
        """The run metrics, all floats (NaN where nothing was recorded)."""
        out: dict[str, float] = {}
        for name, vals in ((self.solve_time_key, self.solve_us), ("step_time_us", self.step_us)):
            out[f"{name}_p50"] = _percentile(vals, 50)
            out[f"{name}_p90"] = _percentile(vals, 90)
            out[f"{name}_p99"] = _percentile(vals, 99)
            out[f"{name}_max"] = float(max(vals)) if vals else math.nan
        out["iterations_p50"] = _percentile(self.iterations, 50)
        out["iterations_max"] = float(max(self.iterations)) if self.iterations else math.nan
        out["iteration_cap_steps"] = float(self.iteration_cap)
        if math.isfinite(self.max_iter):  # absent (n/a) where the solver has no limit we set
            out["iteration_limit"] = float(self.max_iter)
        for code, name in STATUS_NAMES.items():
            out[f"status_{name}"] = float(self.status_counts.get(code, 0))
        for k, name in enumerate(FALLBACK_NAMES):
            out[f"fallback_{name}"] = float(self.fallbacks[k])
        out["fallback_total"] = float(sum(self.fallbacks[1:]))
        out["projections"] = float(self.projections)
        out["bad_measurements"] = float(self.bad_measurements)
        out["raw_violation_first_max_N"] = self.violation_first
        out["raw_violation_plan_max_N"] = self.violation_plan
        out["pull_demand_max_N"] = self.pull_max
        gd = np.frombuffer(self.grip_dual, dtype=float)
        out["grip_dual_p50"] = _percentile(gd, 50)
        out["grip_dual_p99"] = _percentile(gd, 99)
        out["grip_dual_max"] = float(gd.max()) if gd.size else math.nan
        out["grip_l1"] = self.grip_l1
        out["grip_slack_steps"] = float(self.grip_slack_steps)
        return out


class PlanBuffer:
    """Accepted plans waiting to be read for the statistics, in blocks (:meth:`RunStats.record_plans`).

    Reading the plans one at a time would be a few small numpy calls each
    step; a block of :data:`PLAN_BLOCK` is one matrix product
    (:meth:`~.problem.SolutionReader.qualities`).  The rows are copies.
    Whoever owns the buffer flushes it before the statistics are read and
    before the reader changes (a new model), and clears it on a new run.

    Parameters
    ----------
    n, m, p : int
        Lengths of the primal and dual solution and of the push-bound row.
    """

    __slots__ = ("_k", "push_min", "sol", "y")

    def __init__(self, n: int, m: int, p: int) -> None:
        self.sol = np.empty((PLAN_BLOCK, n))
        self.y = np.empty((PLAN_BLOCK, m))
        self.push_min = np.empty((PLAN_BLOCK, p))
        self._k = 0

    def add(self, sol: np.ndarray, y: np.ndarray, push_min: np.ndarray) -> bool:
        """Keep one plan; True when the buffer is full (flush it)."""
        k = self._k
        self.sol[k] = sol
        self.y[k] = y
        self.push_min[k] = push_min
        self._k = k + 1
        return self._k == PLAN_BLOCK

    def flush(self, reader: Any, stats: RunStats) -> None:
        """Read the kept plans with ``reader`` into ``stats``; the buffer is empty after."""
        k = self._k
        if k:
            stats.record_plans(*reader.qualities(self.sol[:k], self.y[:k], self.push_min[:k]))
            self._k = 0

    def clear(self) -> None:
        """Drop the kept plans (a new run)."""
        self._k = 0
