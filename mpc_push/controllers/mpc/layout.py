"""Where everything sits in the MPC's QP: the variable scales, the decision vector, the rows.

Scaling (docs/design.md §3)
---------------------------
The QP is written in error coordinates (deviations from the reference
preview, :mod:`.preview`) and every variable is scaled by
``S = 1/sqrt(weight)``: a deviation of ``S`` costs 1, so the scaled stage cost
is exactly the identity and the terminal block ``P_f`` is O(10-100).  The grip
slacks are scaled like ``F1`` (``S_s = S_F``), so the grip rows read
``e~4 + s~ >= ...`` with unit coefficients.  OSQP's ``eps_abs`` is therefore
in units of those scales (1e-3 of 1 mm, of 1 N, ...).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpc_push.controllers.base import Array
from mpc_push.controllers.mpc.settings import MpcWeights


@dataclass(frozen=True)
class Scales:
    """Natural units per scaled QP unit: ``e = state e~``, ``w = input w~``, ``s = slack s~``.

    Attributes
    ----------
    state : ndarray, shape (4,)
        ``S_e = 1/sqrt([position, velocity, acceleration, force])`` [m, m/s, m/s^2, N].
    input : ndarray, shape (2,)
        ``S_w = 1/sqrt(input)`` [m/s^3, N/s].
    slack : float
        ``S_s = S_F``, the force scale [N].
    """

    state: Array
    input: Array
    slack: float

    @classmethod
    def from_weights(cls, w: MpcWeights) -> Scales:
        state = 1.0 / np.sqrt([w.position, w.velocity, w.acceleration, w.force])
        return cls(state=state, input=1.0 / np.sqrt(np.asarray(w.input)), slack=float(state[3]))


@dataclass(frozen=True)
class DecisionLayout:
    """The decision vector, defined once (every entry scaled, see :class:`Scales`)::

        [ e~_1 ... e~_N | w~_0 ... w~_{N-1} | s~_1 ... s~_N ]
          4 each          2 each              1 each: the grip deficit (F_I_d - F_I)+

    ``e = z - z_ref`` is the state error at predicted steps ``k = 1..N`` and
    ``w = v - v_ref`` the input error over steps ``k = 0..N-1``.
    """

    N: int

    @property
    def e(self) -> slice:
        """All state errors ``e~_1..e~_N``."""
        return slice(0, 4 * self.N)

    @property
    def w(self) -> slice:
        """All input errors ``w~_0..w~_{N-1}``."""
        return slice(4 * self.N, 6 * self.N)

    @property
    def s(self) -> slice:
        """All grip slacks ``s~_1..s~_N``."""
        return slice(6 * self.N, 7 * self.N)

    @property
    def n(self) -> int:
        """Length of the decision vector."""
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


@dataclass(frozen=True)
class RowLayout:
    """The constraint rows, defined once.

    The ``x0`` rows (the first dynamics step and the first rate limit) are the
    only ones whose bounds depend on the measured state; they come first.

    Parameters
    ----------
    N : int
        Horizon [steps].
    has_tau, has_rate : bool
        Whether the actuator force and rate limit rows exist.
    n_mass : int
        Mass cases the force rows are written for: 1 (the model's) or 2 (``m_o +- D``).
    has_terminal : bool
        Whether the terminal rows (``constraints.terminal: rest``) exist.
    """

    N: int
    has_tau: bool
    has_rate: bool
    n_mass: int = 1
    has_terminal: bool = False

    @property
    def _r(self) -> int:
        return 2 if self.has_rate else 0

    @property
    def dyn0(self) -> slice:
        """``e~_1 - B~ w~_0 = d~_0 + A~ e~_0``."""
        return slice(0, 4)

    @property
    def rate0(self) -> slice:
        """``u_0 / rate_max`` (empty without a rate limit)."""
        return slice(4, 4 + self._r)

    @property
    def x0(self) -> slice:
        """The rows whose bounds move with the measured state: ``dyn0`` and ``rate0``."""
        return slice(0, 4 + self._r)

    @property
    def dyn(self) -> slice:
        """``k = 1..N-1``: ``e~_{k+1} - A~ e~_k - B~ w~_k = d~_k``."""
        a = 4 + self._r
        return slice(a, a + 4 * (self.N - 1))

    @property
    def rate(self) -> slice:
        """``u_k / rate_max``, ``k = 1..N-1``."""
        a = self.dyn.stop
        return slice(a, a + self._r * (self.N - 1))

    @property
    def grip1(self) -> slice:
        """Per mass case ``j``, ``k = 1..N``: ``e~4 + c1_j e~3 + s~ >= G1`` (the ``F1`` rows).

        ``c1_j``, ``c2_j`` are the ``z3`` coefficients of :func:`~.problem.mass_cases`
        in scaled units (times ``S_a / S_F``).
        """
        a = self.rate.stop
        return slice(a, a + self.n_mass * self.N)

    @property
    def grip2(self) -> slice:
        """Per mass case ``j``, ``k = 1..N``: ``e~4 + c2_j e~3 + s~ >= G2`` (the ``-F2`` rows)."""
        return slice(self.grip1.stop, self.grip1.stop + self.n_mass * self.N)

    @property
    def grip(self) -> slice:
        """Both grip row blocks."""
        return slice(self.grip1.start, self.grip2.stop)

    @property
    def slack(self) -> slice:
        """``0 <= s~ <= G - P``: the push-only bound ``P`` is hard through it."""
        return slice(self.grip2.stop, self.grip2.stop + self.N)

    @property
    def tau(self) -> slice:
        """``tau_k / tau_max``, ``k = 1..N`` (empty without a force limit)."""
        a = self.slack.stop
        return slice(a, a + (2 * self.N if self.has_tau else 0))

    @property
    def terminal(self) -> slice:
        """``x_o' = 0``, ``x_o'' = 0`` at ``k = N``: ``e~2_N``, ``e~3_N`` (empty without a terminal set)."""
        a = self.tau.stop
        return slice(a, a + (2 if self.has_terminal else 0))

    @property
    def m(self) -> int:
        """Number of rows."""
        return self.terminal.stop
