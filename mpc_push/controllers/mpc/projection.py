"""First-move safety: project the applied move onto the push-only half-planes.

OSQP meets bounds only to its tolerance.  The first step's push rows carry a
``back_off`` (:class:`~.settings.MpcConstraints`) and the applied ``u`` is
then projected (Euclidean, closed form in 2-D: two half-planes) so that the
model-predicted next ``F1`` and ``-F2`` are ``>= F_min + PROJECTION_MARGIN``.
The prediction is the base class's own one-step force map
(:attr:`~mpc_push.controllers.base.Controller.next_forces`), the one it logs
as ``pull_demand``.  Every applied command (QP, shifted plan, paper
fallback) goes through the projection.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpc_push.controllers.base import Array, NextForces

#: Margin of the first-move projection above ``F_min`` [N]: covers the
#: round-off between the projection's and the logger's arithmetic.
PROJECTION_MARGIN = 1e-9


@dataclass(frozen=True, slots=True)
class PushProjection:
    """Closest ``u`` (Euclidean) whose model-predicted next ``F1``, ``-F2`` are ``>= F_min``.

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
    """

    Fx: Array
    fx: tuple[float, ...]
    a11: float
    a12: float
    a21: float
    a22: float
    lo: float

    @classmethod
    def of(cls, forces: NextForces, F_min: float) -> PushProjection:
        """The projection onto ``F1 >= F_min``, ``-F2 >= F_min`` of the forces ``forces`` predicts."""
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
        )

    def next_F1(self, x: Array, u: Array) -> float:
        """Model-predicted ``F1`` one period ahead [N]."""
        return float(self.Fx[0] @ x + self.a11 * u[0] + self.a12 * u[1])

    def __call__(self, x: Array, u: Array, force: float = 0.0) -> tuple[Array, bool, float]:
        """Project ``u`` at the model state ``x``.

        ``force`` [N] is a constant force on the object the model state does
        not carry in its ``-F2`` (offset-free tracking, :mod:`.adaptive`): with
        ``x`` the state whose ``z = T* x`` includes it, the true
        ``-F2 = (model -F2 of x) + force``, so line 2's target drops by ``force``.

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
        if g1 >= 0.0 and g2 >= 0.0:
            return u, False, shortfall
        # candidates in order: onto line 1 (if 2 then holds), onto line 2 (if 1 holds), the vertex
        if g1 < 0.0:
            s = -g1 / (a11 * a11 + a12 * a12)
            c1, c2 = u1 + s * a11, u2 + s * a12
            if f2 + a21 * c1 + a22 * c2 - lo2 >= 0.0:
                return np.array([c1, c2]), True, shortfall
        if g2 < 0.0:
            s = -g2 / (a21 * a21 + a22 * a22)
            c1, c2 = u1 + s * a21, u2 + s * a22
            if f1 + a11 * c1 + a12 * c2 - lo >= 0.0:
                return np.array([c1, c2]), True, shortfall
        det = a11 * a22 - a12 * a21
        r1, r2 = lo - f1, lo2 - f2
        return np.array([(r1 * a22 - a12 * r2) / det, (a11 * r2 - a21 * r1) / det]), True, shortfall
