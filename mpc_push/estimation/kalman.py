"""Kalman filter of the object's motion on the sampled in-contact model.

State and model
---------------
The filter state is ``xi = [x_o, v_o, d]`` (m, m/s, N), or ``[x_o, v_o]``
without the disturbance state.  ``d`` is a force on the object along +x (an
external force, or what a model error looks like), a random walk.  The
actuator forces ``tau = [tau1, tau2]`` are *not* estimated: they are the
controller's own integrator states (eq. 7), known exactly, and enter as known
inputs.  In contact (eq. 5, plus ``d``)::

    x_o' = v_o
    v_o' = (tau1 + tau2 - b v_o - c x_o + d + w_f) / m,     m = m1 + m2 + m_o
    d'   = w_d
    tau' = u                                                 (held over the period)

with white noises ``w_f`` (an unmodelled force, intensity ``q_f`` [N sqrt(s)])
and ``w_d`` (``q_d`` [N/sqrt(s)]).  Exact sampling of the augmented system
``[xi, tau]`` with ``u`` held (the ramp of ``tau`` is exact, as in the plant)
gives, with ``A, G, H`` the ``xi`` rows of ``expm``::

    xi[k+1] = A xi[k] + G tau[k] + H u[k] + w[k],     w ~ N(0, Q)

``Q`` is the exact (Van Loan) integral of the continuous noise over one
period.  The measurements ``y = [x_o, v_o, F1, F2]`` (the force rows only with
force sensors) are linear in ``xi`` and ``tau``: with
``a = (tau1 + tau2 - b v - c x + d) / m`` and the palm equations
``m_i a + b_i v + c_i x = tau_i - F_i``::

    F_i = tau_i - b_i v - c_i x - m_i a,        y = C xi + D tau + n,  n ~ N(0, R)

``R = diag(sigma_x^2, sigma_v^2, sigma_F^2, sigma_F^2)``, each sigma floored
at :data:`NOISE_FLOOR` so that perfect sensors keep the Riccati equation
regular.

Gains
-----
``steady``: the prior covariance ``P`` solves the filter DARE
``P = A P A^T - A P C^T (C P C^T + R)^-1 C P A^T + Q`` (once, for both
measurement sets: with and without the force rows); ``K = P C^T S^-1`` with
``S = C P C^T + R``, fixed from the first step.  The *error* covariance of
this fixed-gain filter, ``P+ = (I - K C)(A P A^T + Q)(I - K C)^T + K R K^T``,
is still propagated from the reset covariance until it is within
:data:`STEADY_TOLERANCE` of the steady value (then it is held): the reported
standard deviations and the monitor's ``S = C P C^T + R`` are right during
the start-up transient too.  ``covariance``: the textbook recursion (optimal
gain every step), Joseph form.

Delay
-----
With a delay of ``d`` periods the measurement handed in at step ``k`` was
taken at ``j = k - d``.  The filter keeps its state at ``j`` (the *lagged*
estimate): it predicts it from ``j - 1`` to ``j`` with the commands of period
``j - 1``, corrects it with ``y[j]`` and predicts the result forward to ``k``
with the commands issued since, ``xi[k|j] = A^d xi[j|j] + sum_i A^(k-1-i)
(G tau[i] + H u[i])``.  For ``k <= d`` the handed measurement is the initial
one (what a delayed sensor first reports, and what the simulator hands): it
carries nothing new and is not fused again.  On the exact model without noise
the forward prediction is the undelayed estimate.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm, solve_discrete_are

from mpc_push.core.model import Params
from mpc_push.errors import ParameterError
from mpc_push.estimation.settings import EstimatorSettings, NoiseLevels

Array = NDArray[np.float64]

#: Smallest measurement noise std the filter assumes [m, m/s, N]: keeps R > 0.
NOISE_FLOOR = 1e-6
#: With the steady gain the error covariance is propagated from reset until it is within this
#: (relative, largest entry) of the steady value, then held there.
STEADY_TOLERANCE = 1e-6


def continuous_model(p: Params, disturbance: bool) -> tuple[Array, Array, Array]:
    """``(Ac, Bc_tau, Gw)`` of ``xi' = Ac xi + Bc_tau tau + Gw [w_f, w_d]`` (in contact)."""
    m = p.m
    n = 3 if disturbance else 2
    Ac = np.zeros((n, n))
    Ac[0, 1] = 1.0
    Ac[1, 0], Ac[1, 1] = -p.c / m, -p.b / m
    if disturbance:
        Ac[1, 2] = 1.0 / m
    Bt = np.zeros((n, 2))
    Bt[1] = 1.0 / m
    Gw = np.zeros((n, 2))
    Gw[1, 0] = 1.0 / m
    if disturbance:
        Gw[2, 1] = 1.0
    return Ac, Bt, Gw


def sampled_model(p: Params, dt: float, disturbance: bool) -> tuple[Array, Array, Array]:
    """``(A, G, H)`` of ``xi[k+1] = A xi[k] + G tau[k] + H u[k]``, exact for ``u`` held over ``dt``.

    The augmented state ``[xi, tau]`` with ``tau' = u`` is sampled with one
    matrix exponential; ``A, G, H`` are its ``xi`` rows.
    """
    Ac, Bt, _ = continuous_model(p, disturbance)
    n = Ac.shape[0]
    M = np.zeros((n + 4, n + 4))  # [xi, tau, u]
    M[:n, :n] = Ac
    M[:n, n : n + 2] = Bt
    M[n : n + 2, n + 2 :] = np.eye(2)
    E = expm(M * dt)
    return E[:n, :n], E[:n, n : n + 2], E[:n, n + 2 :]


def process_noise(p: Params, dt: float, disturbance: bool, q_force: float, q_drift: float) -> Array:
    """Exact covariance ``Q`` of the sampled white noise (Van Loan).

    ``Q = int_0^dt e^(Ac s) Gw Qc Gw^T e^(Ac^T s) ds`` with ``Qc = diag(q_f^2, q_d^2)``:
    ``expm([[-Ac, Gw Qc Gw^T], [0, Ac^T]] dt) = [[., F12], [0, F22]]`` and ``Q = F22^T F12``.
    """
    Ac, _, Gw = continuous_model(p, disturbance)
    n = Ac.shape[0]
    Qc = Gw @ np.diag([q_force**2, q_drift**2]) @ Gw.T
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -Ac
    M[:n, n:] = Qc
    M[n:, n:] = Ac.T
    E = expm(M * dt)
    Q = E[n:, n:].T @ E[:n, n:]
    return 0.5 * (Q + Q.T)


def measurement_model(p: Params, disturbance: bool) -> tuple[Array, Array]:
    """``(C, D)`` of ``[x_o, v_o, F1, F2] = C xi + D tau`` (in contact, eq. 1-6 plus ``d``)."""
    m = p.m
    n = 3 if disturbance else 2
    # a = acc_xi @ xi + acc_tau @ tau
    acc_xi = np.array([-p.c / m, -p.b / m, 1.0 / m][:n])
    acc_tau = np.array([1.0 / m, 1.0 / m])
    C = np.zeros((4, n))
    D = np.zeros((4, 2))
    C[0, 0] = C[1, 1] = 1.0
    for row, mi, bi, ci in ((2, p.m1, p.b1, p.c1), (3, p.m2, p.b2, p.c2)):
        C[row, 0], C[row, 1] = -ci, -bi
        C[row] -= mi * acc_xi
        D[row, row - 2] = 1.0
        D[row] -= mi * acc_tau
    return C, D


def measurement_noise(noise: NoiseLevels) -> Array:
    """Diagonal ``R`` for ``[x_o, v_o, F1, F2]`` (the force entries are unused without sensors)."""
    sf = noise.force if noise.force is not None else 0.0
    sig = [max(s, NOISE_FLOOR) for s in (noise.position, noise.velocity, sf, sf)]
    return np.diag(np.square(sig))


def steady_state(A: Array, C: Array, Q: Array, R: Array) -> tuple[Array, Array, Array, Array]:
    """``(P_prior, P_post, K, S_inv)`` of the steady filter (DARE ``A P A^T - ... + Q = P``)."""
    try:
        P = solve_discrete_are(A.T, C.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ParameterError(
            f"estimator: the filter Riccati equation has no stabilising solution ({exc}); "
            "an undamped model (b = c = 0) needs process_force > 0 or the disturbance state"
        ) from exc
    P = 0.5 * (P + P.T)
    S = C @ P @ C.T + R
    S_inv = np.linalg.inv(S)
    K = P @ C.T @ S_inv
    IKC = np.eye(A.shape[0]) - K @ C
    P_post = IKC @ P @ IKC.T + K @ R @ K.T
    return P, 0.5 * (P_post + P_post.T), K, 0.5 * (S_inv + S_inv.T)


class ContactKalmanFilter:
    """Kalman filter of ``[x_o, v_o, d]`` with the controller's ``tau``/``u`` as known inputs.

    Parameters
    ----------
    params : Params
        The model the robot believes (palms are the robot's own, ``m_o`` its belief).
    dt : float
        Control period [s]; ``u`` is held over it.
    settings : EstimatorSettings
        ``gain``, ``process_force``, ``disturbance``, ``disturbance_drift``,
        ``disturbance_initial_std`` are used here.
    noise : NoiseLevels
        Measurement noise assumed (resolved: no ``None`` from the scenario left).
    delay : int
        Measurement delay [control periods] carried forward.
    """

    def __init__(
        self, params: Params, dt: float, settings: EstimatorSettings, noise: NoiseLevels, delay: int
    ) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0.0):
            raise ParameterError(f"dt: control period must be finite and > 0 s, got {dt!r}")
        if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 0:
            raise ParameterError(f"delay: expected an integer >= 0 control periods, got {delay!r}")
        self.dt = float(dt)
        self.settings = settings
        self.noise = noise
        self.delay = int(delay)
        self.has_force = noise.force is not None
        self.n = 3 if settings.disturbance else 2
        self._build(params)
        self._history: deque[tuple[Array, Array, Array]] = deque(maxlen=self.delay + 1)  # (tau_i, b_i, u_i)
        self._xi = np.zeros(self.n)
        self._P = np.zeros((self.n, self.n))
        self._j = 0  # time index of the lagged estimate
        self._k = 0  # time index of now
        self._xi_now = np.zeros(self.n)
        self._tau_now = np.zeros(2)
        self._tau_lag = np.zeros(2)
        self._u_lag = np.zeros(2)
        self._transient = True
        self._eye = np.eye(self.n)
        #: NIS ``nu^T S^-1 nu`` of the last fusion (``nan`` if nothing was fused), its rows, ``nu``,
        #: the measurement vector fused (``None``) and the input term ``G tau + H u`` of the prediction.
        self.last_nis: float = math.nan
        self.last_n_y: int = 0
        self.last_innovation: Array | None = None
        self.last_measurement: Array | None = None
        self.last_input = np.zeros(self.n)

    # ------------------------------------------------------------------ model

    def _build(self, params: Params) -> None:
        s = self.settings
        self.params = params
        n = self.n
        self.A, self.G, self.H = sampled_model(params, self.dt, s.disturbance)
        self.Q = process_noise(params, self.dt, s.disturbance, s.process_force, s.disturbance_drift)
        C, D = measurement_model(params, s.disturbance)
        R = measurement_noise(self.noise)
        rows = [0, 1, 2, 3] if self.has_force else [0, 1]
        self.C_all, self.D_all, self.R_all = C, D, R
        # Per measurement set (all rows, or position and velocity only): C, D, R and the steady gain.
        self._sets: dict[int, tuple[Array, Array, Array, Array, Array, Array]] = {}
        priors: dict[int, Array] = {}
        for r in {len(rows), 2}:
            idx = rows[:r]
            Cr, Dr, Rr = C[idx], D[idx], R[np.ix_(idx, idx)]
            priors[r], P_post, K, S_inv = steady_state(self.A, Cr, self.Q, Rr)
            self._sets[r] = (Cr, Dr, Rr, K, S_inv, P_post)
        #: Steady prior and posterior covariance of the DARE (all measured rows).
        self.P_steady_prior = priors[len(rows)]
        self.P_steady = self._sets[len(rows)][5]
        # Forward maps for the reported covariance of the now-estimate: A^s, sum A^i Q A^iT.
        self._forward_cov: dict[int, tuple[Array, Array]] = {0: (np.eye(n), np.zeros((n, n)))}
        p = params
        self._consts = (p.m, p.m1, p.m2, p.b, p.b1, p.b2, p.c, p.c1, p.c2)

    def measurement_set(self, rows: int) -> tuple[Array, Array, Array]:
        """``(C, D, R)`` of the first ``rows`` measurements (4: with forces, 2: position, velocity)."""
        C, D, R = self._sets[rows][:3]
        return C, D, R

    def set_params(self, params: Params) -> None:
        """Adopt new model parameters (e.g. an identified ``m_o``), keeping the estimate.

        Recomputes the sampled model, ``Q`` and the steady gains (two DAREs);
        the stored commands' input contributions are recomputed too, and with
        the steady gain the error covariance is propagated again until it
        settles at the new steady value.
        """
        self._build(params)
        self._transient = True
        self._history = deque(
            ((tau, self.G @ tau + self.H @ u, u) for tau, _, u in self._history),
            maxlen=self.delay + 1,
        )

    # ------------------------------------------------------------------ verbs

    def reset(self, x_o: float, v_o: float, F1: float, F2: float, tau0: Array) -> None:
        """Start at time index 0 from the first measurement, with the actuators at ``tau0`` [N].

        The posterior is ``[x_o, v_o]`` with the measurement's own covariance
        and ``d = 0`` with ``disturbance_initial_std``; measured forces (with
        force sensors) are then fused as a correction.
        """
        if not (math.isfinite(x_o) and math.isfinite(v_o)):
            raise ParameterError(f"reset: the first measurement must be finite, got x_o={x_o!r}, v_o={v_o!r}")
        n = self.n
        self._xi = np.zeros(n)
        self._xi[0], self._xi[1] = x_o, v_o
        P = np.zeros((n, n))
        P[0, 0], P[1, 1] = self.R_all[0, 0], self.R_all[1, 1]
        if n == 3:
            P[2, 2] = self.settings.disturbance_initial_std**2
        self._P = P
        self._history.clear()
        self._j = self._k = 0
        self._tau_now = np.asarray(tau0, dtype=float).reshape(2).copy()
        if self.has_force and math.isfinite(F1) and math.isfinite(F2):
            idx = [2, 3]
            C, D, R = self.C_all[idx], self.D_all[idx], self.R_all[np.ix_(idx, idx)]
            nu = np.array([F1, F2]) - C @ self._xi - D @ self._tau_now
            S = C @ P @ C.T + R
            K = P @ C.T @ np.linalg.inv(S)
            IKC = np.eye(n) - K @ C
            self._xi = self._xi + K @ nu
            P = IKC @ P @ IKC.T + K @ R @ K.T
            self._P = 0.5 * (P + P.T)
        self._xi_now = self._xi.copy()
        self._transient = True
        self._tau_lag = self._tau_now.copy()
        self._u_lag = np.zeros(2)
        self.last_nis, self.last_n_y, self.last_innovation = math.nan, 0, None

    def step(self, x_o: float, v_o: float, F1: float, F2: float, tau: Array, u_prev: Array) -> bool:
        """One control period later: fuse the (delayed) measurement, predict to now.

        Parameters
        ----------
        x_o, v_o, F1, F2 : float
            The measurement handed in now, taken ``delay`` periods ago
            (``nan`` entries are missing: non-finite ``x_o``/``v_o`` means
            predict only, non-finite forces mean position and velocity only).
        tau : array, shape (2,)
            Actuator forces now [N] (start of the coming period).
        u_prev : array, shape (2,)
            Rate held over the last period [N/s]; ``tau - u_prev dt`` is where it started.

        Returns
        -------
        bool
            Whether the lagged estimate moved on by one period (a fresh
            measurement time); :attr:`last_nis`, :attr:`last_n_y` and
            :attr:`last_innovation` describe this step's fusion (``nan``,
            0, ``None`` if nothing was fused).
        """
        tau_prev = tau - u_prev * self.dt
        self._history.append((tau_prev, self.G @ tau_prev + self.H @ u_prev, u_prev))
        self._k += 1
        self._tau_now = tau
        fresh = self._k - self.delay >= 1  # the measurement of time j + 1
        self.last_nis, self.last_n_y, self.last_innovation = math.nan, 0, None
        self.last_measurement = None
        if fresh:
            hist = self._history
            tau_j = tau if self.delay == 0 else hist[1][0]
            xi = self.A @ self._xi + hist[0][1]
            covariance = self.settings.gain == "covariance"
            track = covariance or self._transient  # propagate P (else it is the steady value)
            P = self.A @ self._P @ self.A.T + self.Q if track else self._P
            nis, n_y, nu = math.nan, 0, None
            if math.isfinite(x_o) and math.isfinite(v_o):
                r = 4 if self.has_force and math.isfinite(F1) and math.isfinite(F2) else 2
                C, D, R, K, S_inv, P_ss = self._sets[r]
                y = np.array((x_o, v_o, F1, F2)[:r])
                self.last_measurement = y
                nu = y - C @ xi - D @ tau_j
                if track:
                    S_inv = np.linalg.inv(C @ P @ C.T + R)
                    if covariance:
                        K = P @ C.T @ S_inv
                    IKC = self._eye - K @ C
                    P = IKC @ P @ IKC.T + K @ R @ K.T
                    P = 0.5 * (P + P.T)
                    if not covariance and np.max(np.abs(P - P_ss)) <= STEADY_TOLERANCE * np.max(np.abs(P_ss)):
                        P, self._transient = P_ss, False
                xi = xi + K @ nu
                nis, n_y = float(nu @ S_inv @ nu), r
            self._xi, self._P, self._tau_lag, self._u_lag = xi, P, tau_j, hist[0][2]
            self.last_input = hist[0][1]
            self.last_nis, self.last_n_y, self.last_innovation = nis, n_y, nu
            self._j += 1
        # Forward to now with the commands of the periods j .. k-1.
        x = self._xi
        steps = self._k - self._j
        if steps:
            A = self.A
            hist = self._history
            for i in range(len(hist) - steps, len(hist)):
                x = A @ x + hist[i][1]
        self._xi_now = x
        return fresh

    # ------------------------------------------------------------- read-outs

    @property
    def lag(self) -> int:
        """Periods between the lagged estimate and now (``delay`` once running)."""
        return self._k - self._j

    @property
    def state(self) -> Array:
        """``[x_o, v_o, (d)]`` predicted to now [m, m/s, N] (a copy)."""
        return self._xi_now.copy()

    @property
    def lagged_state(self) -> Array:
        """``[x_o, v_o, (d)]`` at the time of the last fused measurement (a copy)."""
        return self._xi.copy()

    @property
    def lagged_covariance(self) -> Array:
        """Covariance of :attr:`lagged_state` (a copy).

        With the steady gain: the fixed-gain filter's error covariance during
        the start-up, then held at the steady value (also across a step that
        fused fewer rows or nothing: there it is slightly optimistic).
        """
        return self._P.copy()

    @property
    def covariance(self) -> Array:
        """Covariance of :attr:`state` (the lagged posterior predicted to now)."""
        P = self.lagged_covariance
        s = self.lag
        fwd = self._forward_cov.get(s)
        if fwd is None:
            As, Qs = np.eye(self.n), np.zeros((self.n, self.n))
            for _ in range(s):
                As, Qs = self.A @ As, self.A @ Qs @ self.A.T + self.Q
            fwd = self._forward_cov[s] = (As, Qs)
        As, Qs = fwd
        return As @ P @ As.T + Qs

    @property
    def transient(self) -> bool:
        """Whether the error covariance is still being propagated (always with the ``covariance`` gain)."""
        return self.settings.gain == "covariance" or self._transient

    @property
    def lagged_index(self) -> int:
        """Time index (periods since reset) of the lagged estimate."""
        return self._j

    @property
    def u_lagged(self) -> Array:
        """Actuator rate of the period that ended at the lagged estimate [N/s] (a copy; 0 at reset)."""
        return self._u_lag.copy()

    @property
    def lagged_velocity(self) -> float:
        """``v_o`` of the lagged estimate [m/s]."""
        return float(self._xi[1])

    @property
    def tau_lagged(self) -> Array:
        """Actuator forces at the time of the lagged estimate [N] (a copy)."""
        return self._tau_lag.copy()

    def outputs(self, lagged: bool = False) -> tuple[float, float, float]:
        """``(a_o, F1, F2)`` the model gives [m/s^2, N, N].

        Of the now-estimate with the actuators at ``tau`` now, or (``lagged``)
        of the lagged estimate with the actuators then.
        """
        x = (self._xi if lagged else self._xi_now).tolist()
        tau = self._tau_lag if lagged else self._tau_now
        t1, t2 = float(tau[0]), float(tau[1])
        m, m1, m2, b, b1, b2, c, c1, c2 = self._consts
        xo, vo = x[0], x[1]
        a = (t1 + t2 - b * vo - c * xo + (x[2] if self.n == 3 else 0.0)) / m  # eq. 5 plus d
        F1 = t1 - b1 * vo - c1 * xo - m1 * a
        F2 = t2 - b2 * vo - c2 * xo - m2 * a
        return a, F1, F2
