"""Online identification of the object mass ``m_o`` and a constant external force ``f``.

What is identifiable
--------------------
In contact the three bodies move together; the robot knows its palms
(``m_i, b_i, c_i``: they are its own) and its actuator forces ``tau_i``
exactly (its own commands).  The object obeys ``m_o a = F1 + F2 + f`` and the
palms ``m_i a + b_i v + c_i x = tau_i - F_i``.

* With force sensors the object equation alone identifies ``m_o`` and ``f``:
  ``F1 + F2 = m_o a - f``, no palm parameter needed.
* Without force sensors the sum of all three equations,
  ``m a + b v + c x = tau1 + tau2 + f`` with ``m = m1 + m2 + m_o``, still
  identifies ``m`` (the inputs ``tau`` are known exactly), hence
  ``m_o = m - m1 - m2``: ``tau1 + tau2 - b v - c x - (m1 + m2) a = m_o a - f``.
  What is lost is *where* the external force acts: a force on a palm and one
  on the object move the glued bodies alike, so ``f`` is the total external
  force on the assembly, and the split of the squeeze between the palms is
  not seen.  Both need an acceleration that is not constant (persistent
  excitation): during a constant-acceleration or resting phase ``m_o a`` and
  ``f`` cannot be told apart, and the filter keeps its prior there.

Regression without differentiating
----------------------------------
``a`` is not measured.  Both sides are passed through the same stable filter
``H(s) = lambda^2 / (s + lambda)^2`` (``H(0) = 1``), started from rest at a
restart time ``t_r`` with ``v_r`` the velocity estimate then; for ``t >= t_r``,
exactly (the signals switched on at ``t_r``):

    ``W = s H[v - v_r] = H[a] + delta h_2(t)``,   ``delta = v(t_r) - v_r``,
    ``H[f] = f s_2(t)``,  ``s_2 = H[1] = 1 - (1 + lambda t) e^(-lambda t)``,  ``h_2 = s_2'``.

With ``theta = [m_o, f, delta]`` the two equations read

    (A, total)   ``y_A = H[tau1 + tau2 - b v - c x] - (m1 + m2) W = m_o W - f s_2 - m delta h_2 + e_A``
    (B, object)  ``y_B = H[F1 + F2]                                = m_o W - f s_2 - m_o delta h_2 + e_B``

at every sample after a restart: no transient to wait for.  ``delta`` (the
error of ``v_r``, prior std = the filter's velocity std then) is a nuisance
parameter that only matters while ``h_2`` has not decayed (``~ 5 / lambda``);
estimating it removes the start-up error ``m delta h_2`` (1.5 N peak for a
2.5-sigma velocity error at 5 cm/s noise) that would otherwise bias the
first, weakly excited samples.  The filters are sampled exactly for inputs
linear between samples (first-order hold; exact for the ``tau`` ramp, second
order in ``dt`` for ``x``, ``v``, ``F``: about 1e-5 relative at 1 kHz).

Noise model
-----------
``e_A = -b H[n_v] - c H[n_x] - m s H[n_v]`` and ``e_B = H[n_F1 + n_F2] - m_o s H[n_v]``
(the velocity noise enters through ``W``).  Filtered white noise is not
white; what matters for the estimate is its spectrum where the regressor
``W`` has its power, at the motion's RMS frequency ``w`` (estimated online as
``sqrt(<j^2> / <a^2>)`` from the filter's acceleration and jerk, running means
over :data:`FREQUENCY_AVERAGING`, capped at ``lambda``).  The white-equivalent
variances there are

    ``r_AA = (b s_v)^2 + (c s_x)^2 + (m w s_v)^2``,  ``r_BB = 2 s_F^2 + (m_o w s_v)^2``,
    ``r_AB = m m_o (w s_v)^2``,

each plus :data:`EQUATION_ERROR_FLOOR` squared.  Both equations have the same
regressor, so fusing them is fusing their best linear combination
``y = alpha y_A + (1 - alpha) y_B``, ``alpha = (r_BB - r_AB) / (r_AA + r_BB - 2 r_AB)``
(kept in [0, 1]), variance ``r = alpha^2 r_AA + (1 - alpha)^2 r_BB + 2 alpha (1 - alpha) r_AB``.
Without force sensors ``alpha = 1``.  Velocity noise hurts little (it is
differentiated only up to ``w``, not to ``lambda``): at 5 cm/s and 1 N noise
the total equation carries most of the weight.

Estimator
---------
An extended Kalman filter on ``theta`` (``m_o``, ``f`` random walks with the
drifts ``q`` per sqrt(s); ``delta`` constant), linearised at the estimate
(``y`` is bilinear in ``m_o`` and ``delta``)::

    P <- P + diag(q_m^2, q_f^2, 0) dt,   then P_ii is capped at the prior P0_ii (m_o, f)
    phi = [W - delta h_2, -s_2, -m_r h_2],   m_r = alpha m + (1 - alpha) m_o
    S = phi^T P phi + r,   K = P phi / S,   theta <- theta + K e,   P <- P - K phi^T P

``m_o`` is then clipped to ``mass_range`` times the model's ``m_o``.  The cap
is the windup protection: without excitation ``P`` grows only back to the
prior, never beyond, and the drifts keep ``sqrt(P_00)`` from collapsing to
zero, so a changed mass is followed.  At the defaults on the paper's sine it
settles at 0.006-0.010 kg: mostly the force's random walk (0.1 N/sqrt(s) is,
over a second, what 0.01 kg times the ~10 m/s^2 acceleration looks like).  ``sqrt(P_00)`` is the
standard deviation of ``m_o`` a robust controller may use as its margin.  A
sample is used only while the contact is believed closed (the filter's
``min(F1, -F2) > contact_gate``); after a gap the filters restart.

"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from mpc_push.core.model import Params
from mpc_push.errors import ParameterError
from mpc_push.estimation.settings import IdentificationSettings, NoiseLevels

#: Smallest equation-error std assumed [N]: sampling, rounding and brief contact transients with perfect
#: sensors (e.g. a palm lifting off for a few ms at the start while the squeeze builds up).
EQUATION_ERROR_FLOOR = 1e-2
#: Time constant of the running means of a^2 and jerk^2 that give the motion's RMS frequency [s].
FREQUENCY_AVERAGING = 1.0


def regressor_filter(bandwidth: float, dt: float) -> tuple[float, float, float, float, float, float, float]:
    """First-order-hold sampling of ``z1' = l (u - z1)``, ``z2' = l (z1 - z2)``.

    Returns ``(f11, f21, f22, g01, g02, g11, g12)`` with
    ``z1+ = f11 z1 + g01 u_k + g11 u_k+1`` and ``z2+ = f21 z1 + f22 z2 + g02 u_k + g12 u_k+1``
    (``u`` linear between the samples; ``f12 = 0``).
    """
    lam = bandwidth
    M = np.zeros((4, 4))  # [z1, z2, u, u']
    M[0, 0], M[0, 2] = -lam, lam
    M[1, 0], M[1, 1] = lam, -lam
    M[2, 3] = 1.0
    E = expm(M * dt)
    g0 = E[:2, 2] - E[:2, 3] / dt
    g1 = E[:2, 3] / dt
    return (
        float(E[0, 0]),
        float(E[1, 0]),
        float(E[1, 1]),
        float(g0[0]),
        float(g0[1]),
        float(g1[0]),
        float(g1[1]),
    )


class MassIdentifier:
    """Recursive estimate of ``theta = [m_o, f]`` with its covariance.

    Parameters
    ----------
    params : Params
        The robot's model: palms known, ``m_o`` the prior mean [kg].
    dt : float
        Sample period [s].
    settings : IdentificationSettings
    noise : NoiseLevels
        Measurement noise assumed (sets the equation-error variance).
    """

    def __init__(
        self, params: Params, dt: float, settings: IdentificationSettings, noise: NoiseLevels
    ) -> None:
        if settings.bandwidth * dt > 1.0:
            raise ParameterError(
                f"identification.bandwidth: lambda dt must be <= 1 for the sampled filter, got "
                f"{settings.bandwidth!r} rad/s at dt = {dt!r} s"
            )
        self.params = params
        self.dt = dt
        self.settings = settings
        self.noise = noise
        self.has_force = noise.force is not None
        self._lam = settings.bandwidth
        self._coef = regressor_filter(settings.bandwidth, dt)
        mo = params.mo
        self.mass_bounds = (settings.mass_range[0] * mo, settings.mass_range[1] * mo)
        self._P0 = ((settings.mass_prior_std * mo) ** 2, settings.force_prior_std**2)
        self._q = ((settings.mass_drift * mo) ** 2 * dt, settings.force_drift**2 * dt)
        self._beta = min(1.0, dt / FREQUENCY_AVERAGING)
        # White-equivalent noise variances (docs/estimation.md): of the total equation without the
        # regressor term, and of F1 + F2.
        sv, sx = noise.velocity, noise.position
        self._b, self._c, self._m12 = params.b, params.c, params.m1 + params.m2
        self._rA0 = (params.b * sv) ** 2 + (params.c * sx) ** 2
        self._rB0 = 2.0 * noise.force**2 if noise.force is not None else math.inf
        self.reset()

    def reset(self) -> None:
        """Back to the prior ``[m_o, 0]``, ``diag(P0)``; the filters wait for a restart."""
        self.theta = [self.params.mo, 0.0, 0.0]  # m_o [kg], f [N], delta [m/s]
        # Symmetric P of theta, stored as its upper triangle (P00, P01, P02, P11, P12, P22).
        self._P = [self._P0[0], 0.0, 0.0, self._P0[1], 0.0, 0.0]
        self._z: list[float] = [0.0] * 8  # the regressor filters' states (from rest at each restart)
        self._active = False
        self._a2 = self._j2 = 0.0
        self.omega = self._lam
        self.r = math.nan
        self.updates = 0
        self.skipped = 0
        self.restarts = 0

    @property
    def covariance(self) -> list[list[float]]:
        """Covariance of ``theta = [m_o, f, delta]`` [kg, N, m/s] (a copy, 3 x 3)."""
        p00, p01, p02, p11, p12, p22 = self._P
        return [[p00, p01, p02], [p01, p11, p12], [p02, p12, p22]]

    # -------------------------------------------------------------- samples

    def sample(
        self,
        x_o: float,
        v_o: float,
        F1: float,
        F2: float,
        tau_sum: float,
        v_ref: float,
        v_ref_std: float,
        a_ref: float,
        jerk_ref: float,
        usable: bool,
        tau1: float = math.nan,
    ) -> None:
        """One measurement sample (every period, in time order).

        Parameters
        ----------
        x_o, v_o, F1, F2 : float
            Measured position [m], velocity [m/s] and contact forces [N] (forces used with sensors only).
        tau_sum : float
            ``tau1 + tau2`` at the sample time [N].
        v_ref, v_ref_std : float
            Velocity estimate at this sample and its std [m/s]: ``v_r`` and the
            prior of ``delta`` if the filters restart here.
        a_ref, jerk_ref : float
            Model estimates of the acceleration [m/s^2] and jerk [m/s^3]: the
            motion's RMS frequency for the noise model.
        usable : bool
            Whether the contact is believed closed and the sample finite.
        tau1 : float
            Palm 1's actuator force at the sample time [N]: read by
            :class:`PalmIdentifier` with force sensors, not here.
        """
        self._predict()
        b = self._beta
        self._a2 += b * (a_ref * a_ref - self._a2)
        self._j2 += b * (jerk_ref * jerk_ref - self._j2)
        if not usable:
            self._active = False
            self.skipped += 1
            return
        rA = tau_sum - self._b * v_o - self._c * x_o
        rB = F1 + F2 if self.has_force else 0.0
        e = v_o - v_ref if not self._active else v_o - self._vr
        if not self._active:  # restart: filters from rest, the identity holds from here on
            self._restart(v_ref, v_ref_std)
            self._u = (rA, rB, e)
            return
        f11, f21, f22, g01, g02, g11, g12 = self._coef
        uA, uB, uE = self._u
        # (z1, z2) per channel: r_A, r_B, v - v_r, and the constant 1 (u = 1 on both ends)
        zA1, zA2, zB1, zB2, zE1, zE2, z11, z12 = self._z
        zA1, zA2 = f11 * zA1 + g01 * uA + g11 * rA, f21 * zA1 + f22 * zA2 + g02 * uA + g12 * rA
        if self.has_force:
            zB1, zB2 = f11 * zB1 + g01 * uB + g11 * rB, f21 * zB1 + f22 * zB2 + g02 * uB + g12 * rB
        zE1, zE2 = f11 * zE1 + g01 * uE + g11 * e, f21 * zE1 + f22 * zE2 + g02 * uE + g12 * e
        z11, z12 = f11 * z11 + g01 + g11, f21 * z11 + f22 * z12 + g02 + g12
        self._z = [zA1, zA2, zB1, zB2, zE1, zE2, z11, z12]
        self._u = (rA, rB, e)
        lam = self._lam
        W = lam * (zE1 - zE2)  # s H[v - v_r] = H[a] + delta h_2
        s2 = z12  # H[1]
        h2 = lam * (z11 - z12)  # d/dt H[1]: the impulse response
        yA = zA2 - self._m12 * W
        y, r, m_r = self._combine(yA, zB2)
        self._correct(W, s2, h2, m_r, y, r)

    def _restart(self, v_ref: float, v_ref_std: float) -> None:
        """Filters from rest at this sample; ``delta = v(t_r) - v_r`` gets its prior."""
        self._vr = v_ref
        self._z = [0.0] * 8  # (z1, z2) of r_A, r_B, v - v_r and 1
        self._active = True
        self.restarts += 1
        P = self._P
        self.theta[2] = 0.0
        P[2] = P[4] = 0.0
        P[5] = v_ref_std * v_ref_std

    def _combine(self, yA: float, yB: float) -> tuple[float, float, float]:
        """The best linear combination of the two equations, its variance and its ``delta`` mass.

        Both are ``m_o W - f s_2 - m_e delta h_2 + e`` (``m_e = m`` for the
        total equation, ``m_o`` for the object's): ``e_A`` of variance
        ``(b s_v)^2 + (c s_x)^2 + (m w s_v)^2``, ``e_B`` of ``2 s_F^2 + (m_o w s_v)^2``,
        correlated by ``m m_o (w s_v)^2`` (the shared regressor noise), at the
        motion's RMS frequency ``w``; the weights are kept in [0, 1].
        """
        w = self._lam
        if self._a2 > 0.0:
            w_rms = math.sqrt(self._j2 / self._a2)
            w = w if w < w_rms else w_rms  # min(w_rms, lambda)
        self.omega = w
        mo = self.theta[0]
        m = self._m12 + mo
        d2 = (w * self.noise.velocity) ** 2
        floor = EQUATION_ERROR_FLOOR**2
        rAA = self._rA0 + m * m * d2 + floor
        if not self.has_force:
            self.r = rAA
            return yA, rAA, m
        rBB = self._rB0 + mo * mo * d2 + floor
        rAB = m * mo * d2
        den = rAA + rBB - 2.0 * rAB
        if den > 0.0:  # (rBB - rAB) / den kept in [0, 1]
            alpha = (rBB - rAB) / den
            alpha = 0.0 if 0.0 > alpha else (1.0 if 1.0 < alpha else alpha)
        else:
            alpha = 0.5
        r = alpha * alpha * rAA + (1.0 - alpha) ** 2 * rBB + 2.0 * alpha * (1.0 - alpha) * rAB
        self.r = r
        return alpha * yA + (1.0 - alpha) * yB, r, alpha * m + (1.0 - alpha) * mo

    def _predict(self) -> None:
        P = self._P
        P[0] += self._q[0]
        P[3] += self._q[1]
        # Windup cap: no variance above the prior (scale the row and column down).
        cap_m, cap_f = self._P0
        if P[0] > cap_m:
            s = math.sqrt(cap_m / P[0])
            P[0], P[1], P[2] = cap_m, P[1] * s, P[2] * s
        if P[3] > cap_f:
            s = math.sqrt(cap_f / P[3])
            P[3], P[1], P[4] = cap_f, P[1] * s, P[4] * s

    def _correct(self, W: float, s2: float, h2: float, m_r: float, y: float, r: float) -> None:
        """EKF update with ``y = m_o W - f s_2 - m_r delta h_2`` linearised at the estimate."""
        mo, f, delta = self.theta
        # phi = d y / d (m_o, f, delta); d m_r / d m_o = 1
        a0, a1, a2 = W - delta * h2, -s2, -m_r * h2
        p00, p01, p02, p11, p12, p22 = self._P
        h0 = p00 * a0 + p01 * a1 + p02 * a2
        h1 = p01 * a0 + p11 * a1 + p12 * a2
        h2_ = p02 * a0 + p12 * a1 + p22 * a2
        S = a0 * h0 + a1 * h1 + a2 * h2_ + r
        e = y - (mo * W - f * s2 - m_r * delta * h2)
        k0, k1, k2 = h0 / S, h1 / S, h2_ / S
        lo, hi = self.mass_bounds
        mo = mo + k0 * e
        mo = lo if lo > mo else (hi if hi < mo else mo)  # kept in [lo, hi]
        self.theta = [mo, f + k1 * e, delta + k2 * e]
        # the variances kept >= 0 (written out: builtin max() costs more than the arithmetic here)
        p00, p11, p22 = p00 - k0 * h0, p11 - k1 * h1, p22 - k2 * h2_
        self._P = [
            0.0 if 0.0 > p00 else p00,
            p01 - k0 * h1,
            p02 - k0 * h2_,
            0.0 if 0.0 > p11 else p11,
            p12 - k1 * h2_,
            0.0 if 0.0 > p22 else p22,
        ]
        self.updates += 1

    # ------------------------------------------------------------- read-outs

    @property
    def active(self) -> bool:
        """Whether the regressor filters are running (a restart is due at the next usable sample if not)."""
        return self._active

    @property
    def mass(self) -> float:
        """Estimated object mass [kg]."""
        return self.theta[0]

    @property
    def mass_std(self) -> float:
        """Standard deviation of :attr:`mass` [kg]."""
        return math.sqrt(self._P[0])

    @property
    def force(self) -> float:
        """Estimated constant external force along +x [N] (on the assembly without force sensors)."""
        return self.theta[1]

    @property
    def force_std(self) -> float:
        """Standard deviation of :attr:`force` [N]."""
        return math.sqrt(self._P[3])

    def estimate(self) -> tuple[float, float, float, float]:
        """``(mass, mass_std, force, force_std)`` [kg, kg, N, N] in one call (the per-step read-out)."""
        P = self._P
        return self.theta[0], math.sqrt(P[0]), self.theta[1], math.sqrt(P[3])


#: Prior std of a palm total whose model value is 0 [N s/m or N/m, times ``palm_prior_std``].
PALM_PRIOR_UNIT = 1.0
#: The identified palm damping and stiffness are kept in ``[0, this x]`` the model's (or the unit).
PALM_MAX_FACTOR = 10.0
#: An equation whose normalised innovation ``e^2 / S`` exceeds this is not fused (an outlier: a palm
#: that separated while the filter believed contact, a hit): chi-square(1) at 1 - 1e-4.
INNOVATION_GATE = 15.137
#: Time constant of the running share of refused equations [s]; above :data:`REFUSED_RESTART` the
#: covariance goes back to the prior (the estimate keeps its value): a confident wrong estimate
#: that refuses every sample is re-opened instead of locked.
REFUSED_AVERAGING = 0.1
REFUSED_RESTART = 0.5


def _given_sum(s1: float, s2: float) -> float:
    """Std of ``x1`` given ``x1 + x2``, for independent ``x1``, ``x2`` of stds ``s1``, ``s2``."""
    return s1 * s2 / math.hypot(s1, s2)


class PalmIdentifier(MassIdentifier):
    """:class:`MassIdentifier` that also identifies the palms' damping and stiffness.

    ``theta = [m_o, f, delta, B, C]`` with ``B = b1 + b2`` and ``C = c1 + c2``
    the totals, and with force sensors ``[B1, C1]``, palm 1's own
    (:attr:`palm1`; ``docs/estimation.md``, "What the sensors identify").
    The total equation is regressed on the applied force alone,

        ``y_A = H[tau1 + tau2] - (m1 + m2) W = m_o W - f s_2 - m delta h_2 + B H[v] + C H[x]``.

    Without force sensors it is the only equation, one extended Kalman filter
    on all five.  With them the three equations separate: the object's
    ``y_B = H[F1 + F2] = m_o W - f s_2 - m_o delta h_2`` holds no palm, so it
    alone updates ``[m_o, f, delta]``; ``y_A`` then updates ``[B, C]`` at that
    estimate, and palm 1's ``y_1 = H[tau1 - F1] - m1 W = B1 H[v] + C1 H[x] - m1 delta h_2``
    updates ``[B1, C1]``: three small filters, the covariance block-diagonal
    (the correlations through the shared regressor noise are left out).
    The palm masses are the robot's own and taken as known.  The priors are
    the model's values with the std ``palm_prior_std`` times the model's
    value (:data:`PALM_PRIOR_UNIT` for a model value of 0); ``palm_drift``
    is the random walk, capped at the prior like the mass's.

    Where the motion does not excite them apart the covariance keeps the
    confusion: on a sine of frequency ``w`` alone, ``m_o a + C x = (m_o - C/w^2) a``,
    so only ``m_o - C / w^2`` is learned there and ``mo_std`` stays as wide as
    the stiffness prior makes it; the start (a step of velocity and the
    correction of the initial error) separates them.
    """

    def __init__(
        self, params: Params, dt: float, settings: IdentificationSettings, noise: NoiseLevels
    ) -> None:
        # the palms' priors first: the base class's __init__ ends with reset(), this class's
        fr, qd = settings.palm_prior_std, settings.palm_drift

        def scale(v: float) -> float:  # a model value, or the unit where it is 0
            return v if v > 0.0 else PALM_PRIOR_UNIT

        self._palm0 = (params.b, params.c, params.b1, params.c1)
        self._palm_P0 = tuple((fr * scale(v)) ** 2 for v in self._palm0)
        self._palm_q = tuple((qd * scale(v)) ** 2 * dt for v in self._palm0)
        self._palm_hi = tuple(PALM_MAX_FACTOR * scale(v) for v in self._palm0)
        self._split_prior = (
            _given_sum(fr * scale(params.b1), fr * scale(params.b2)),
            _given_sum(fr * scale(params.c1), fr * scale(params.c2)),
        )
        self._m1 = params.m1
        self._sF2 = noise.force**2 if noise.force is not None else math.inf
        self._sv2, self._sx2 = noise.velocity**2, noise.position**2
        self._r1_0 = self._sF2 + EQUATION_ERROR_FLOOR**2  # palm 1's equation: F1's noise and the floor
        self._gamma = min(1.0, dt / REFUSED_AVERAGING)
        super().__init__(params, dt, settings, noise)

    def reset(self) -> None:
        """Back to the prior (the model's mass and palms, no force), the filters waiting for a restart."""
        super().reset()
        n = 5
        self._n = n
        B, C, B1, C1 = self._palm0
        #: the estimate ``[m_o, f, delta, B, C]`` (floats: a list, not an array, for speed)
        self.vec = [self.params.mo, 0.0, 0.0, B, C]
        diag = [self._P0[0], self._P0[1], 0.0, *self._palm_P0[:2]]
        self._P2 = [[diag[i] if i == j else 0.0 for j in range(n)] for i in range(n)]  # rows of P
        self._cap = [(math.inf if i == 2 else diag[i]) for i in range(n)]
        #: (index, variance added per sample) of the random walks
        self._walks = [(i, q) for i, q in enumerate([self._q[0], self._q[1], 0.0, *self._palm_q[:2]]) if q]
        #: palm 1's own ``[B1, C1]`` and its covariance ``(P00, P01, P11)`` (force sensors only): a
        #: filter of its own, its equation holds neither m_o nor f
        self.palm1 = [B1, C1]
        self._P1 = [self._palm_P0[2], 0.0, self._palm_P0[3]]
        self._zx = [0.0, 0.0, 0.0, 0.0]  # (z1, z2) of x and, with force sensors, of tau1 - F1
        self.refused = 0  # equations not fused (INNOVATION_GATE)
        self.reopened = 0  # covariance restarts (REFUSED_RESTART)
        self._refused_share = 0.0

    def sample(
        self,
        x_o: float,
        v_o: float,
        F1: float,
        F2: float,
        tau_sum: float,
        v_ref: float,
        v_ref_std: float,
        a_ref: float,
        jerk_ref: float,
        usable: bool,
        tau1: float = math.nan,
    ) -> None:
        """One sample (:meth:`MassIdentifier.sample`); ``tau1`` [N] is palm 1's force then (force sensors)."""
        self._predict_palms()
        b = self._beta
        self._a2 += b * (a_ref * a_ref - self._a2)
        self._j2 += b * (jerk_ref * jerk_ref - self._j2)
        if not usable:
            self._active = False
            self.skipped += 1
            return
        rA = tau_sum
        rB = F1 + F2 if self.has_force else 0.0
        r1 = tau1 - F1 if self.has_force else 0.0
        e = v_o - v_ref if not self._active else v_o - self._vr
        if not self._active:
            self._restart(v_ref, v_ref_std)
            self.vec[2] = 0.0
            P = self._P2
            for row in P:
                row[2] = 0.0
            P[2] = [0.0] * self._n
            P[2][2] = v_ref_std * v_ref_std
            self._zx = [0.0, 0.0, 0.0, 0.0]
            self._u = (rA, rB, e)
            self._ux = (x_o, r1)
            return
        f11, f21, f22, g01, g02, g11, g12 = self._coef
        uA, uB, uE = self._u
        ux, u1 = self._ux
        zA1, zA2, zB1, zB2, zE1, zE2, z11, z12 = self._z
        zX1, zX2, zP1, zP2 = self._zx
        zA1, zA2 = f11 * zA1 + g01 * uA + g11 * rA, f21 * zA1 + f22 * zA2 + g02 * uA + g12 * rA
        zE1, zE2 = f11 * zE1 + g01 * uE + g11 * e, f21 * zE1 + f22 * zE2 + g02 * uE + g12 * e
        zX1, zX2 = f11 * zX1 + g01 * ux + g11 * x_o, f21 * zX1 + f22 * zX2 + g02 * ux + g12 * x_o
        if self.has_force:
            zB1, zB2 = f11 * zB1 + g01 * uB + g11 * rB, f21 * zB1 + f22 * zB2 + g02 * uB + g12 * rB
            zP1, zP2 = f11 * zP1 + g01 * u1 + g11 * r1, f21 * zP1 + f22 * zP2 + g02 * u1 + g12 * r1
        z11, z12 = f11 * z11 + g01 + g11, f21 * z11 + f22 * z12 + g02 + g12
        self._z = [zA1, zA2, zB1, zB2, zE1, zE2, z11, z12]
        self._zx = [zX1, zX2, zP1, zP2]
        self._u = (rA, rB, e)
        self._ux = (x_o, r1)
        lam = self._lam
        W = lam * (zE1 - zE2)  # s H[v - v_r] = H[a] + delta h_2
        s2 = z12
        h2 = lam * (z11 - z12)
        Hv = zE2 + self._vr * s2  # H[v] = H[v - v_r] + v_r H[1]
        Hx = zX2
        self._correct_palms(W, s2, h2, Hv, Hx, zA2 - self._m12 * W, zB2, zP2 - self._m1 * W)

    def _predict_palms(self) -> None:
        if self.has_force:
            P1, (q0, q1), (c0, c1) = self._P1, self._palm_q[2:], self._palm_P0[2:]
            P1[0] += q0
            P1[2] += q1
            if P1[0] > c0:
                sc = math.sqrt(c0 / P1[0])
                P1[0], P1[1] = c0, P1[1] * sc
            if P1[2] > c1:
                sc = math.sqrt(c1 / P1[2])
                P1[2], P1[1] = c1, P1[1] * sc
        P, cap = self._P2, self._cap
        for i, q in self._walks:
            row = P[i]
            row[i] += q
            if row[i] > cap[i]:  # windup cap: no variance above the prior (row and column scaled down)
                sc = math.sqrt(cap[i] / row[i])
                P[i] = row = [v * sc for v in row]
                for other in P:
                    other[i] *= sc
                row[i] = cap[i]

    def _noise(self) -> tuple[float, float]:
        """``r_AA, r_BB`` at the motion's RMS frequency and the current estimate (module docstring).

        (Their correlation ``r_AB`` is not needed: with force sensors the two equations update
        separate parameters, without them there is no ``y_B``.)
        """
        w = self._lam
        if self._a2 > 0.0:
            w_rms = math.sqrt(self._j2 / self._a2)
            w = w if w < w_rms else w_rms
        self.omega = w
        th = self.vec
        mo, B, C = th[0], th[3], th[4]
        m = self._m12 + mo
        d2 = w * w * self._sv2
        floor = EQUATION_ERROR_FLOOR * EQUATION_ERROR_FLOOR
        rAA = B * B * self._sv2 + C * C * self._sx2 + m * m * d2 + floor
        rBB = self._rB0 + mo * mo * d2 + floor
        return rAA, rBB

    def _update(self, phi: list[float], e: float, r: float) -> bool:
        """Fuse one scalar equation unless its normalised innovation is beyond the gate; whether fused.

        ``P phi``, ``S = phi^T P phi + r``, ``K = P phi / S``, ``theta += K e``,
        ``P -= K (P phi)^T``, written out on the five plain-float rows of ``P``.
        """
        f0, f1, f2, f3, f4 = phi
        row0, row1, row2, row3, row4 = self._P2  # symmetric: the upper triangle is read
        p00, p01, p02, p03, p04 = row0
        p11, p12, p13, p14 = row1[1:]
        p22, p23, p24 = row2[2:]
        p33, p34 = row3[3:]
        p44 = row4[4]
        h0 = p00 * f0 + p01 * f1 + p02 * f2 + p03 * f3 + p04 * f4
        h1 = p01 * f0 + p11 * f1 + p12 * f2 + p13 * f3 + p14 * f4
        h2 = p02 * f0 + p12 * f1 + p22 * f2 + p23 * f3 + p24 * f4
        h3 = p03 * f0 + p13 * f1 + p23 * f2 + p33 * f3 + p34 * f4
        h4 = p04 * f0 + p14 * f1 + p24 * f2 + p34 * f3 + p44 * f4
        S = f0 * h0 + f1 * h1 + f2 * h2 + f3 * h3 + f4 * h4 + r
        if e * e > INNOVATION_GATE * S:
            self.refused += 1
            return False
        g = e / S
        v0, v1, v2, v3, v4 = self.vec
        self.vec = [v0 + h0 * g, v1 + h1 * g, v2 + h2 * g, v3 + h3 * g, v4 + h4 * g]
        inv = 1.0 / S
        k0, k1, k2, k3, k4 = h0 * inv, h1 * inv, h2 * inv, h3 * inv, h4 * inv
        p00, p01, p02, p03, p04 = p00 - k0 * h0, p01 - k0 * h1, p02 - k0 * h2, p03 - k0 * h3, p04 - k0 * h4
        p11, p12, p13, p14 = p11 - k1 * h1, p12 - k1 * h2, p13 - k1 * h3, p14 - k1 * h4
        p22, p23, p24 = p22 - k2 * h2, p23 - k2 * h3, p24 - k2 * h4
        p33, p34, p44 = p33 - k3 * h3, p34 - k3 * h4, p44 - k4 * h4
        self._P2 = [
            [p00, p01, p02, p03, p04],
            [p01, p11, p12, p13, p14],
            [p02, p12, p22, p23, p24],
            [p03, p13, p23, p33, p34],
            [p04, p14, p24, p34, p44],
        ]
        return True

    def _update_object(self, a0: float, a1: float, a2: float, e: float, r: float) -> None:
        """The object's equation on ``[m_o, f, delta]`` alone (force sensors), gated as the others."""
        P = self._P2
        (p00, p01, p02), (_, p11, p12), (_, _, p22) = P[0][:3], P[1][:3], P[2][:3]
        h0 = p00 * a0 + p01 * a1 + p02 * a2
        h1 = p01 * a0 + p11 * a1 + p12 * a2
        h2 = p02 * a0 + p12 * a1 + p22 * a2
        S = a0 * h0 + a1 * h1 + a2 * h2 + r
        fused = e * e <= INNOVATION_GATE * S
        g = self._gamma
        self._refused_share += g * ((0.0 if fused else 1.0) - self._refused_share)
        if not fused:
            self.refused += 1
            if self._refused_share > REFUSED_RESTART:  # locked on a wrong estimate: re-open it
                P[0][0], P[1][1], P[0][1] = self._cap[0], self._cap[1], 0.0
                P[1][0] = P[0][2] = P[2][0] = P[1][2] = P[2][1] = 0.0
                self._refused_share = 0.0
                self.reopened += 1
            return
        k0, k1, k2 = h0 / S, h1 / S, h2 / S
        v = self.vec
        v[0], v[1], v[2] = v[0] + k0 * e, v[1] + k1 * e, v[2] + k2 * e
        p00, p01, p02 = p00 - k0 * h0, p01 - k0 * h1, p02 - k0 * h2
        p11, p12, p22 = p11 - k1 * h1, p12 - k1 * h2, p22 - k2 * h2
        P[0][0], P[0][1], P[0][2] = p00, p01, p02
        P[1][0], P[1][1], P[1][2] = p01, p11, p12
        P[2][0], P[2][1], P[2][2] = p02, p12, p22

    def _update_totals(self, Hv: float, Hx: float, e: float, r: float) -> None:
        """The total equation on ``[B, C]`` alone, at the object's estimate (force sensors), gated."""
        P = self._P2
        p00, p01, p11 = P[3][3], P[3][4], P[4][4]
        h0, h1 = p00 * Hv + p01 * Hx, p01 * Hv + p11 * Hx
        S = Hv * h0 + Hx * h1 + r
        if e * e > INNOVATION_GATE * S:
            self.refused += 1
            return
        k0, k1 = h0 / S, h1 / S
        v = self.vec
        v[3], v[4] = v[3] + k0 * e, v[4] + k1 * e
        p01 = p01 - k0 * h1
        P[3][3], P[3][4], P[4][3], P[4][4] = p00 - k0 * h0, p01, p01, p11 - k1 * h1

    def _update_palm1(self, Hv: float, Hx: float, e: float, r: float) -> None:
        """Palm 1's own ``y = B1 H[v] + C1 H[x]``: a two-parameter Kalman update, gated as the others."""
        p00, p01, p11 = self._P1
        h0, h1 = p00 * Hv + p01 * Hx, p01 * Hv + p11 * Hx
        S = Hv * h0 + Hx * h1 + r
        if e * e > INNOVATION_GATE * S:
            self.refused += 1
            return
        k0, k1 = h0 / S, h1 / S
        b1, c1 = self.palm1[0] + k0 * e, self.palm1[1] + k1 * e
        top_b, top_c = self._palm_hi[2], self._palm_hi[3]
        self.palm1 = [0.0 if b1 < 0.0 else min(b1, top_b), 0.0 if c1 < 0.0 else min(c1, top_c)]
        p00, p11 = p00 - k0 * h0, p11 - k1 * h1
        self._P1 = [0.0 if p00 < 0.0 else p00, p01 - k0 * h1, 0.0 if p11 < 0.0 else p11]

    def _correct_palms(
        self, W: float, s2: float, h2: float, Hv: float, Hx: float, yA: float, yB: float, y1: float
    ) -> None:
        mo, f, delta, B, C = self.vec[:5]
        m = self._m12 + mo
        n = self._n
        rAA, rBB = self._noise()
        self.r = rAA
        if self.has_force:
            # the object's equation on [m_o, f, delta], the total on [B, C] at that estimate, palm 1 on
            # [B1, C1]: with the contact forces measured the three separate (module notes), so each is
            # a small filter of its own and the covariance stays block-diagonal
            mo, f, delta, B, C = self.vec
            hB = mo * W - f * s2 - mo * delta * h2
            self._update_object(W - delta * h2, -s2, -mo * h2, yB - hB, rBB)
            mo, f, delta = self.vec[0], self.vec[1], self.vec[2]
            m = self._m12 + mo
            eA = yA - (mo * W - f * s2 - m * delta * h2 + B * Hv + C * Hx)
            self._update_totals(Hv, Hx, eA, rAA)
            m1 = self._m1
            B1, C1 = self.palm1
            sv2, sx2, w = self._sv2, self._sx2, self.omega
            r1 = self._r1_0 + (B1 * B1 + m1 * m1 * w * w) * sv2 + C1 * C1 * sx2
            self._update_palm1(Hv, Hx, y1 + m1 * delta * h2 - B1 * Hv - C1 * Hx, r1)
        else:
            phiA = [W - delta * h2, -s2, -m * h2, Hv, Hx]
            hA = mo * W - f * s2 - m * delta * h2 + B * Hv + C * Hx
            fused = self._update(phiA, yA - hA, rAA)
            g = self._gamma
            self._refused_share += g * ((0.0 if fused else 1.0) - self._refused_share)
            if self._refused_share > REFUSED_RESTART:  # locked on a wrong estimate: re-open the covariance
                d2 = self._P2[2][2]
                self._P2 = [[self._cap[i] if i == j else 0.0 for j in range(n)] for i in range(n)]
                self._P2[2][2] = d2
                self._refused_share = 0.0
                self.reopened += 1
        th = self.vec
        lo, hi = self.mass_bounds
        mo, B, C = th[0], th[3], th[4]
        th[0] = lo if lo > mo else (hi if hi < mo else mo)
        top_b, top_c = self._palm_hi[0], self._palm_hi[1]  # damping, stiffness in [0, 10x the model's]
        th[3] = 0.0 if B < 0.0 else (top_b if B > top_b else B)
        th[4] = 0.0 if C < 0.0 else (top_c if C > top_c else C)
        P = self._P2
        r0, r1_, r2, r3, r4 = P
        if r0[0] < 0.0 or r1_[1] < 0.0 or r2[2] < 0.0 or r3[3] < 0.0 or r4[4] < 0.0:
            for i in range(n):
                if P[i][i] < 0.0:
                    P[i][i] = 0.0
        self.theta = th[:3]
        self.updates += 1

    # ------------------------------------------------------------- read-outs

    @property
    def mass(self) -> float:
        return self.vec[0]

    @property
    def mass_std(self) -> float:
        return math.sqrt(self._P2[0][0])

    @property
    def force(self) -> float:
        return self.vec[1]

    @property
    def force_std(self) -> float:
        return math.sqrt(self._P2[1][1])

    @property
    def cov(self) -> np.ndarray:
        """Covariance of ``theta = [m_o, f, delta, B, C]`` as an array (5 x 5; a copy)."""
        return np.array(self._P2)

    @property
    def covariance(self) -> list[list[float]]:
        """Covariance of ``theta = [m_o, f, delta, B, C]`` (5 x 5; a copy)."""
        return [row[:] for row in self._P2]

    def estimate(self) -> tuple[float, float, float, float]:
        th, P = self.vec, self._P2
        return th[0], math.sqrt(P[0][0]), th[1], math.sqrt(P[1][1])

    def palms(self) -> tuple[float, float, float, float]:
        """``(B, B_std, C, C_std)``: the identified total damping [N s/m] and stiffness [N/m] with stds."""
        th, P = self.vec, self._P2
        return th[3], math.sqrt(P[3][3]), th[4], math.sqrt(P[4][4])

    def split_stds(self) -> tuple[float, float]:
        """Stds of palm 1's own damping [N s/m] and stiffness [N/m] given the identified totals.

        With force sensors, the identified ``B1``, ``C1``'s.  Without them the
        split is not identifiable: the palms' priors taken as independent,
        the std of palm 1's share given the total, ``s1 s2 / sqrt(s1^2 + s2^2)``
        (``s_i = palm_prior_std`` times the model's ``b_i``, ``c_i``).
        """
        if self.has_force:
            p00, _, p11 = self._P1
            return math.sqrt(p00), math.sqrt(p11)
        return self._split_prior

    def params_now(self, base: Params) -> Params:
        """``base`` with the identified mass and palms.

        The totals are split between the palms as identified with force
        sensors (palm 1's own ``B1``, ``C1``, palm 2 the rest, each kept
        in ``[0, total]``); without them in the model's proportion (equal halves
        for a model total of 0): the split is not identifiable from position and
        velocity, and its error is what the robust rows must carry.
        """
        th = self.vec
        mo, B, C = th[0], th[3], th[4]
        b0, c0, b10, c10 = self._palm0
        if self.has_force:
            b1 = min(max(self.palm1[0], 0.0), B)
            c1 = min(max(self.palm1[1], 0.0), C)
        else:
            b1 = B * (b10 / b0 if b0 > 0.0 else 0.5)
            c1 = C * (c10 / c0 if c0 > 0.0 else 0.5)
        return base.replace(mo=mo, b1=b1, b2=B - b1, c1=c1, c2=C - c1)
