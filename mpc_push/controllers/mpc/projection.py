"""First-move safety: project the applied move onto the push-only half-planes and the actuator limits.

OSQP meets bounds only to its tolerance.  The first step's push rows carry a
``back_off`` (:class:`~.settings.MpcConstraints`) and the applied ``u`` is
then projected (Euclidean, exact, closed form in 2-D) onto the set ``U`` of
moves that meet, one period ahead,

* the push rows: model-predicted ``F1`` and ``-F2`` ``>= F_min + PROJECTION_MARGIN``
  (two half-planes);
* the rate limit ``|u_i| <= rate_max`` and the force limit
  ``|tau_i + dt u_i| <= tau_max`` (``tau`` ramps linearly under a held ``u``,
  so the limit at the end of the period is the limit over it): a box
  ``lo <= u <= hi``, when ``constraints.tau_max`` / ``rate_max`` are set.

The prediction is the base class's own one-step force map
(:attr:`~mpc_push.controllers.base.Controller.next_forces`), the one it logs
as ``pull_demand``; the force limit is checked in the base class's own
arithmetic (``tau + u * dt``), so the applied ``|tau|`` never exceeds
``tau_max``, not even by a rounding.  Every applied command (QP, shifted
plan, paper fallback) goes through the projection.

The nearest point of a convex polygon (the box cut by two half-planes)
---------------------------------------------------------------------
If ``u`` is in ``U`` it is returned as it is (the same object).  Otherwise
the nearest point ``p`` of ``U`` is either the nearest point of the box
(``clip(u, lo, hi)``, when that meets both half-planes: the box contains
``U``), or it lies on one of the two lines ``g_j = 0`` (if no half-plane were
active at ``p``, the box alone would be active and ``p`` would be the clip).
On line ``j`` the nearest point to ``u`` is its orthogonal projection moved
along the line into the segment the box and the other half-plane leave
(distance along the line is ``|t| |d|``: the clamp of ``t = 0`` to the
segment is optimal).  So ``p`` is the closest of at most three candidates,
each computed exactly; vertices of ``U`` are segment ends.

When ``U`` is empty (no push-only move within the limits: the QP is then
infeasible too, and it is the fallback's move being projected; or an
actuator already beyond ``tau_max`` that the rate limit cannot bring back),
push-only wins: the move is the box's nearest point projected onto the two
half-planes, which may exceed a limit (``max_abs_tau``, ``max_abs_u`` show
it).  The project's one promise on every applied move is push-only on the
model; the limits are kept exactly whenever they allow it.  Without any
limit the box is the whole plane and the projection is the two-half-plane
one it has always been (the same arithmetic, so runs without limits are unchanged).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mpc_push.controllers.base import Array, NextForces
from mpc_push.controllers.mpc.settings import MpcConstraints

#: Margin of the first-move projection above ``F_min`` [N]: covers the
#: round-off between the projection's and the logger's arithmetic.
PROJECTION_MARGIN = 1e-9


@dataclass(frozen=True, slots=True)
class ActuatorLimits:
    """The actuator limits the applied move must meet exactly.

    Attributes
    ----------
    dt : float
        Control period [s]: ``tau`` at the end of the period is ``tau + u dt``.
    tau_max : float
        ``|tau_i| <= tau_max`` [N]; ``inf`` for none.
    rate_max : float
        ``|u_i| <= rate_max`` [N/s]; ``inf`` for none.
    """

    dt: float
    tau_max: float = math.inf
    rate_max: float = math.inf

    @classmethod
    def of(cls, constraints: MpcConstraints, dt: float) -> ActuatorLimits | None:
        """The limits of ``constraints`` (``None`` when it sets neither)."""
        if constraints.tau_max is None and constraints.rate_max is None:
            return None
        return cls(
            dt=float(dt),
            tau_max=math.inf if constraints.tau_max is None else float(constraints.tau_max),
            rate_max=math.inf if constraints.rate_max is None else float(constraints.rate_max),
        )

    def box(self, tau: float) -> tuple[float, float]:
        """``(lo, hi)`` of ``u_i`` for an actuator at ``tau`` [N]: both limits, base class arithmetic.

        ``tau + hi * dt <= tau_max`` and ``tau + lo * dt >= -tau_max`` hold as
        computed in floating point (``hi``, ``lo`` moved by an ulp where the
        division rounded out).  An actuator already beyond ``tau_max`` that
        the rate limit cannot bring back in one period gets the rate limit
        towards the range: ``lo = hi``.
        """
        r, T, dt = self.rate_max, self.tau_max, self.dt
        lo, hi = -r, r
        if T < math.inf:
            h = (T - tau) / dt
            while tau + h * dt > T:
                h = math.nextafter(h, -math.inf)
            g = (-T - tau) / dt
            while tau + g * dt < -T:
                g = math.nextafter(g, math.inf)
            lo, hi = max(lo, g), min(hi, h)
            if lo > hi:  # out of range by more than the rate limit can undo: head back at full rate
                lo = hi = -r if tau > 0.0 else r
        return lo, hi


@dataclass(frozen=True, slots=True)
class PushProjection:
    """Closest ``u`` (Euclidean) within the limits whose model-predicted next ``F1``, ``-F2`` >= ``F_min``.

    ``[F1, -F2]`` one period ahead is ``Fx x + Fu u`` with ``Fu = [[a11, a12],
    [a21, a22]]``; the target is ``F_min + PROJECTION_MARGIN``: the base class
    evaluates the same forces in another order, and round-off must not show as
    a pull.

    Attributes
    ----------
    Fx : ndarray, shape (2, 4)
        State part of ``[F1, -F2]`` one period ahead.
    fx : tuple of 8 floats
        ``Fx`` flattened, for the scalar arithmetic of :meth:`__call__`.
    a11, a12, a21, a22 : float
        Input part ``Fu``.
    lo : float
        ``F_min + PROJECTION_MARGIN`` [N].
    limits : ActuatorLimits or None
        The actuator limits the move must meet too (``None``: none).
    """

    Fx: Array
    fx: tuple[float, ...]
    a11: float
    a12: float
    a21: float
    a22: float
    lo: float
    limits: ActuatorLimits | None = None

    @classmethod
    def of(cls, forces: NextForces, F_min: float, limits: ActuatorLimits | None = None) -> PushProjection:
        """The projection onto ``F1, -F2 >= F_min`` (as ``forces`` predicts) within ``limits``."""
        flip = np.array([[1.0], [-1.0]])  # [F1, F2] -> [F1, -F2]
        Fx, Fu = flip * forces.Fx, flip * forces.Fu
        return cls(
            Fx=Fx,
            fx=tuple(Fx.ravel().tolist()),
            a11=float(Fu[0, 0]),
            a12=float(Fu[0, 1]),
            a21=float(Fu[1, 0]),
            a22=float(Fu[1, 1]),
            lo=F_min + PROJECTION_MARGIN,
            limits=limits,
        )

    @classmethod
    def for_constraints(cls, forces: NextForces, constraints: MpcConstraints, dt: float) -> PushProjection:
        """The MPC's projection: ``constraints.F_min`` and its actuator limits at the period ``dt`` [s]."""
        return cls.of(forces, constraints.F_min, ActuatorLimits.of(constraints, dt))

    def next_F1(self, x: Array, u: Array) -> float:
        """Model-predicted ``F1`` one period ahead [N]."""
        return float(self.Fx[0] @ x + self.a11 * u[0] + self.a12 * u[1])

    def __call__(
        self, x: Array, u: Array, force: float = 0.0, tau2: float | None = None
    ) -> tuple[Array, bool, float]:
        """Project ``u`` at the model state ``x``.

        ``force`` [N] is a constant force on the object the model state does
        not carry in its ``-F2`` (offset-free tracking, :mod:`.adaptive`): with
        ``x`` the state whose ``z = T* x`` includes it (``x[3] = tau2 + force``),
        the true ``-F2 = (model -F2 of x) + force``, so line 2's target drops
        by ``force``.  ``tau2`` [N] is then the controller's own actuator force
        (the force limit's box is built on it: ``x[3] - force`` can differ from
        it by a rounding, and the box by as much beyond ``tau_max``); ``None``
        takes ``x[3] - force``.

        Returns
        -------
        u : ndarray, shape (2,)
            ``u`` itself when it is safe, else the closest safe input [N/s].
        projected : bool
            Whether ``u`` was moved.
        shortfall : float
            ``PROJECTION_MARGIN - min(g1, g2)`` with ``g`` the predicted
            ``F1``, ``-F2`` above the target: how far the given ``u`` misses
            (``<= 0`` when it is safe) [N].
        """
        x1, x2, x3, x4 = x.tolist()
        F = self.fx
        f1 = F[0] * x1 + F[1] * x2 + F[2] * x3 + F[3] * x4
        f2 = F[4] * x1 + F[5] * x2 + F[6] * x3 + F[7] * x4
        u1, u2 = u.tolist()
        a11, a12, a21, a22, lo = self.a11, self.a12, self.a21, self.a22, self.lo
        lo2 = lo - force  # == lo exactly without a force
        g1 = f1 + a11 * u1 + a12 * u2 - lo
        g2 = f2 + a21 * u1 + a22 * u2 - lo2
        shortfall = PROJECTION_MARGIN - (g1 if g1 < g2 else g2)
        limits = self.limits
        if limits is not None:
            if tau2 is None:
                tau2 = x4 - force  # == x4 exactly without a force
            box = (*limits.box(x3), *limits.box(tau2))
            return self._within_box(box, u, (f1, f2, lo, lo2), g1, g2, shortfall)
        if g1 >= 0.0 and g2 >= 0.0:
            return u, False, shortfall
        return self._push_only(u1, u2, g1, g2, f1, f2, lo, lo2), True, shortfall

    def _push_only(
        self, u1: float, u2: float, g1: float, g2: float, f1: float, f2: float, lo1: float, lo2: float
    ) -> Array:
        """The nearest point to ``(u1, u2)`` of the half-planes ``g_j = f_j + a_j . u - lo_j >= 0``.

        ``g1``, ``g2`` are the ``g_j`` of ``(u1, u2)``, at least one negative.
        Candidates in order: onto line 1 (if 2 then holds), onto line 2 (if 1
        holds), the vertex.
        """
        a11, a12, a21, a22 = self.a11, self.a12, self.a21, self.a22
        if g1 < 0.0:
            s = -g1 / (a11 * a11 + a12 * a12)
            c1, c2 = u1 + s * a11, u2 + s * a12
            if f2 + a21 * c1 + a22 * c2 - lo2 >= 0.0:
                return np.array([c1, c2])
        if g2 < 0.0:
            s = -g2 / (a21 * a21 + a22 * a22)
            c1, c2 = u1 + s * a21, u2 + s * a22
            if f1 + a11 * c1 + a12 * c2 - lo1 >= 0.0:
                return np.array([c1, c2])
        det = a11 * a22 - a12 * a21
        if det == 0.0:  # parallel rows with no common point: not a physical model (|det| ~ dt^2 m_o/m)
            worse, (b1, b2) = (g1, (a11, a12)) if g1 < g2 else (g2, (a21, a22))
            s = -worse / (b1 * b1 + b2 * b2)
            return np.array([u1 + s * b1, u2 + s * b2])
        r1, r2 = lo1 - f1, lo2 - f2
        return np.array([(r1 * a22 - a12 * r2) / det, (a11 * r2 - a21 * r1) / det])

    def _within_box(
        self,
        box: tuple[float, float, float, float],
        u: Array,
        targets: tuple[float, float, float, float],
        g1: float,
        g2: float,
        shortfall: float,
    ) -> tuple[Array, bool, float]:
        """The nearest point of the box ``(lo1, hi1, lo2, hi2)`` cut by ``g_j = f_j + a_j . u - t_j >= 0``.

        ``targets = (f1, f2, t1, t2)``; ``g1``, ``g2`` are the ``g_j`` of ``u``
        itself (module notes).
        """
        lo1, hi1, lo2, hi2 = box
        f1, f2, t1, t2 = targets
        h1, h2 = f1 - t1, f2 - t2
        u1, u2 = u.tolist()
        inside = lo1 <= u1 <= hi1 and lo2 <= u2 <= hi2
        if inside and g1 >= 0.0 and g2 >= 0.0:
            return u, False, shortfall
        a11, a12, a21, a22 = self.a11, self.a12, self.a21, self.a22
        # 1. the nearest point of the box, if it is push-only
        c1 = lo1 if u1 < lo1 else hi1 if u1 > hi1 else u1
        c2 = lo2 if u2 < lo2 else hi2 if u2 > hi2 else u2
        if h1 + a11 * c1 + a12 * c2 >= 0.0 and h2 + a21 * c1 + a22 * c2 >= 0.0:
            return np.array([c1, c2]), True, shortfall
        # 2. on line j, within the box and the other half-plane
        best: tuple[float, float] | None = None
        best_d = math.inf
        for (b1, b2, g), (o1, o2, ho) in (
            ((a11, a12, g1), (a21, a22, h2)),
            ((a21, a22, g2), (a11, a12, h1)),
        ):
            nn = b1 * b1 + b2 * b2
            s = -g / nn
            p1, p2 = u1 + s * b1, u2 + s * b2  # foot of u on the line
            d1, d2 = -b2, b1  # along the line
            t_lo, t_hi = -math.inf, math.inf
            for p, d, lo_, hi_ in ((p1, d1, lo1, hi1), (p2, d2, lo2, hi2)):
                if d > 0.0:
                    t_lo, t_hi = max(t_lo, (lo_ - p) / d), min(t_hi, (hi_ - p) / d)
                elif d < 0.0:
                    t_lo, t_hi = max(t_lo, (hi_ - p) / d), min(t_hi, (lo_ - p) / d)
                elif not lo_ <= p <= hi_:
                    t_lo, t_hi = math.inf, -math.inf
            # the other half-plane: ho + o.(p + t d) >= 0
            od, op = o1 * d1 + o2 * d2, ho + o1 * p1 + o2 * p2
            if od > 0.0:
                t_lo = max(t_lo, -op / od)
            elif od < 0.0:
                t_hi = min(t_hi, -op / od)
            elif op < 0.0:
                t_lo, t_hi = math.inf, -math.inf
            if t_lo > t_hi:
                continue
            t = 0.0 if t_lo <= 0.0 <= t_hi else (t_lo if t_lo > 0.0 else t_hi)
            q1 = min(max(p1 + t * d1, lo1), hi1)  # exactly within the box
            q2 = min(max(p2 + t * d2, lo2), hi2)
            dist = (q1 - u1) ** 2 + (q2 - u2) ** 2
            if dist < best_d:
                best, best_d = (q1, q2), dist
        if best is not None:
            return np.array(best), True, shortfall
        # 3. no push-only move within the limits: push-only wins, from the box's nearest point
        return (
            self._push_only(c1, c2, h1 + a11 * c1 + a12 * c2, h2 + a21 * c1 + a22 * c2, f1, f2, t1, t2),
            True,
            shortfall,
        )
