"""Model-trust monitor: a chi-square test on the model's open-loop prediction residuals.

Why not the filter's one-step innovations
-----------------------------------------
The disturbance state ``d`` of the filter soaks up any slow model error: a
wrong object mass looks like ``d = (m_o,model - m_o) a``, which the filter
follows, and its one-step innovations stay almost white (measured: a 2x mass
error raises their mean NIS by 3 %).  What a wrong model cannot do is
*predict*: over a horizon of ``N`` periods with ``d`` held, its predictions
drift away deterministically (linearly in ``N``), while the random walk that
``d`` is allowed only adds a spread growing like ``sqrt(N)``.

Statistic
---------
Every ``N`` measurement periods (``N = horizon / dt``), the state posterior
``xi[j0|j0]`` is predicted open loop ``N`` periods with the commands issued
(``d`` held, exactly the filter's model) and compared with the measurement
then::

    e = y[j0 + N] - C xi[j0 + N | j0] - D tau,    S_N = C P_N C^T + R,
    P_N = A^N P[j0|j0] A^N^T + sum_{i < N} A^i Q A^i^T,     r = e^T S_N^-1 e.

On the right model ``e`` is a combination of the ``N`` innovations after
``j0`` (the innovations representation), so residuals of *disjoint* blocks
are independent and each ``r ~ chi^2(n_y)``; the sum over the last ``K``
blocks (``K = window / horizon``) is ``chi^2(sum n_y)``, and the alarm
threshold is its ``1 - false_alarm`` quantile.  On the right model each block
evaluation raises a false alarm with probability ``false_alarm`` (a filter
that assumes more process noise than there is, fewer); alarms per second are
at most ``false_alarm / horizon``.  A wrong mass, damping, stiffness, a
separated palm, or wrong noise levels make ``r`` grow.  What ``d`` may
legitimately do -- a constant or slow external force -- is not flagged.

Reported: the last block's ``r``, the windowed statistic, the threshold,
whether it is exceeded, the number of alarms (rising edges), the time in alarm.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from operator import mul

import numpy as np
from numpy.typing import NDArray
from scipy.special import chdtri

from mpc_push.errors import ParameterError

Array = NDArray[np.float64]


class ResidualMonitor:
    """Open-loop ``N``-step prediction residuals, windowed chi-square test.

    Parameters
    ----------
    horizon : int
        Prediction horizon ``N`` [samples], >= 1.
    blocks : int
        Window length ``K`` [blocks of ``N`` samples], >= 1.
    false_alarm : float
        Exceedance probability per block evaluation on the right model, in (0, 0.5).
    dt : float
        Sample period [s] (for the time in alarm).
    """

    def __init__(self, horizon: int, blocks: int, false_alarm: float, dt: float) -> None:
        for name, value in (("horizon", horizon), ("window", blocks)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ParameterError(f"monitor {name}: expected an integer >= 1, got {value!r}")
        if not (0.0 < false_alarm < 0.5):
            raise ParameterError(
                f"monitor false_alarm: expected a probability in (0, 0.5), got {false_alarm!r}"
            )
        self.horizon = int(horizon)
        self.blocks = int(blocks)
        self.false_alarm = float(false_alarm)
        self.dt = float(dt)
        self._thresholds: dict[int, float] = {}
        self._xi: list[float] | None = None  # open-loop prediction of the current block
        self._Phi: Array | None = None  # the block's transition before the last switch (None: no switch)
        self._Qb: Array | None = None  # and its accumulated process noise
        self._since = 0  # steps of the open block under the model in use (since start or a switch)
        self.set_model(np.eye(1), np.zeros((1, 1)))
        self.reset()

    def set_model(self, A: Array, Q: Array) -> None:
        """The filter's ``A`` and ``Q``: precomputes ``A^N`` and ``sum A^i Q A^i^T``.

        Called again when the filter adopts a new model (an identified mass or
        palm parameters), the open block is *kept*: its prediction so far is
        folded into a transition ``Phi`` and a noise ``Q_b`` of the elapsed
        steps under the old model, and it goes on with the new one, so the
        evidence a block gathered is never discarded by an adoption
        (:meth:`evaluate` predicts the covariance through every model the
        block ran under).
        """
        if self._xi is not None and self._since:  # fold the open block's steps under the old model
            Ak, Qk = self._powers(self._since)
            if self._Phi is None or self._Qb is None:  # the first switch of this block
                self._Phi, self._Qb = Ak, Qk
            else:
                self._Phi = Ak @ self._Phi
                self._Qb = Ak @ self._Qb @ Ak.T + Qk
            self._since = 0
            self.switches += 1
        n = A.shape[0]
        AN, QN = np.eye(n), np.zeros((n, n))
        for _ in range(self.horizon):
            AN, QN = A @ AN, A @ QN @ A.T + Q
        self._A, self._Q, self._AN, self._QN = A, Q, AN, 0.5 * (QN + QN.T)
        self._Af = tuple(tuple(float(v) for v in row) for row in A)  # the per-step prediction in floats

    def _powers(self, k: int) -> tuple[Array, Array]:
        """``A^k`` and ``sum_{i < k} A^i Q A^i^T`` of the model in use (``k`` <= horizon)."""
        if k == self.horizon:
            return self._AN, self._QN
        A, Q = self._A, self._Q
        n = A.shape[0]
        Ak, Qk = np.eye(n), np.zeros((n, n))
        for _ in range(k):
            Ak, Qk = A @ Ak, A @ Qk @ A.T + Q
        return Ak, 0.5 * (Qk + Qk.T)

    def reset(self) -> None:
        self._r = np.zeros(self.blocks)
        self._dof = np.zeros(self.blocks, dtype=np.int64)
        self._i = 0
        self._xi = None
        self._P0: Array | None = None
        self._age = 0
        self._since = 0
        self._Phi = self._Qb = None
        self.switches = 0  # model switches inside open blocks
        self.residual = math.nan
        self.statistic = 0.0
        self.threshold = math.inf
        self.alarm = False
        self.alarms = 0
        self.alarm_steps = 0
        self.evaluations = 0
        self.max_ratio = 0.0
        self._r_total = 0.0
        self._dof_total = 0

    def threshold_for(self, dof: int) -> float:
        """``1 - false_alarm`` quantile of chi-square with ``dof`` degrees of freedom."""
        th = self._thresholds.get(dof)
        if th is None:
            th = self._thresholds[dof] = float(chdtri(dof, self.false_alarm))
        return th

    def start(self, xi: Array, P: Array) -> None:
        """Start a block from the posterior ``xi`` with covariance ``P`` (just fused)."""
        self._xi = np.asarray(xi, dtype=float).tolist()
        self._P0 = np.array(P, dtype=float)
        self._age = 0
        self._since = 0
        self._Phi = self._Qb = None

    def step(self, b: Sequence[float]) -> bool:
        """Advance the open-loop prediction one period with the input term ``b = G tau + H u``.

        ``b`` has at least as many entries as the state (extra ones are ignored).  Returns
        :attr:`due`: whether the block is now to be closed (:meth:`evaluate`).
        """
        xi = self._xi
        if xi is None:
            return False
        # A xi + b row by row, each sum from 0.0 in sum()'s order (the filter's 2 or 3 states written out)
        if len(xi) == 3:
            x0, x1, x2 = xi
            (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = self._Af
            self._xi = [
                0.0 + a00 * x0 + a01 * x1 + a02 * x2 + b[0],
                0.0 + a10 * x0 + a11 * x1 + a12 * x2 + b[1],
                0.0 + a20 * x0 + a21 * x1 + a22 * x2 + b[2],
            ]
        elif len(xi) == 2:
            x0, x1 = xi
            (a00, a01), (a10, a11) = self._Af
            self._xi = [0.0 + a00 * x0 + a01 * x1 + b[0], 0.0 + a10 * x0 + a11 * x1 + b[1]]
        else:
            self._xi = [sum(map(mul, row, xi)) + bi for row, bi in zip(self._Af, b[: len(xi)], strict=True)]
        self._age += 1
        self._since += 1
        return self._age >= self.horizon

    @property
    def due(self) -> bool:
        """Whether the current block's prediction has reached the horizon."""
        return self._xi is not None and self._age >= self.horizon

    def evaluate(self, y: Sequence[float] | None, C: Array, D: Array, R: Array, tau: Array) -> None:
        """Close the block with the measurement ``y`` (``None``: missing, the block is dropped)."""
        if self._xi is None or self._P0 is None:
            return
        if y is not None:
            if self._Phi is None:  # one model over the whole block
                AN = self._AN
                PN = AN @ self._P0 @ AN.T + self._QN
            else:  # the steps after the last switch, on the transition and noise folded before it
                assert self._Qb is not None
                Ak, Qk = self._powers(self._since)
                Phi = Ak @ self._Phi
                PN = Phi @ self._P0 @ Phi.T + Ak @ self._Qb @ Ak.T + Qk
            e = np.asarray(y, dtype=float) - C @ np.array(self._xi) - D @ tau
            S = C @ PN @ C.T + R
            r = float(e @ np.linalg.solve(S, e))
            self._add(r, len(y))
        self._xi = None

    def _add(self, r: float, n_y: int) -> None:
        i = self._i
        self._r[i], self._dof[i] = r, n_y
        self._i = (i + 1) % self.blocks
        self.residual = r
        self.evaluations += 1
        self._r_total += r
        self._dof_total += n_y
        dof = int(self._dof.sum())
        self.statistic = float(self._r.sum())
        self.threshold = self.threshold_for(dof)
        ratio = self.statistic / self.threshold
        self.max_ratio = max(self.max_ratio, ratio)
        alarm = ratio > 1.0
        if alarm and not self.alarm:
            self.alarms += 1
        self.alarm = alarm

    def tick(self) -> None:
        """Count one sample period (for the time in alarm)."""
        self.alarm_steps += self.alarm

    @property
    def ratio(self) -> float:
        """``statistic / threshold``: above 1 is an alarm."""
        return self.statistic / self.threshold if math.isfinite(self.threshold) else 0.0

    @property
    def mean_residual_per_dof(self) -> float:
        """Mean block residual per degree of freedom over the run: about 1 on the right model."""
        return self._r_total / self._dof_total if self._dof_total else math.nan
