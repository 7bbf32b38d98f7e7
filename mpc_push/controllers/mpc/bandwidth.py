"""MPC weights for a chosen closed-loop bandwidth, and the poles a set of weights gives.

Unconstrained, the MPC is the infinite-horizon LQR of its sampled z-model
(the terminal cost is the Riccati solution, :mod:`.problem`), so its
closed-loop poles are the LQR's.  To compare the MPC with the paper's
pole-placement controller at *comparable effort*, the weights can be chosen
so that those poles sit where the paper configs put theirs (motion
``-20, -20, -20`` rad/s, force ``-50`` rad/s).

Derivation (continuous time; the 1 kHz sampled model is within a fraction of
a percent, :func:`closed_loop_poles` measures it).  The motion chain is the
triple integrator ``z1''' = v1`` with the cost ``q_p e1^2 + q_v e2^2 + q_a e3^2 + r v1^2``.
The LQR's closed-loop poles are the stable roots of the return-difference
equation ``1 + G(-s)' Q G(s) / r = 0``, ``G(s) = [1/s^3, 1/s^2, 1/s]``:

    ``r s^6 - q_a s^4 + q_v s^2 - q_p = 0``.

A triple pole at ``-p`` needs this polynomial to be ``r (s^2 - p^2)^3 =
r (s^6 - 3 p^2 s^4 + 3 p^4 s^2 - p^6)``, hence

    ``q_a = 3 p^2 r,   q_v = 3 p^4 r,   q_p = p^6 r``.

The force chain ``z4' = v2`` with ``q_F e4^2 + r_2 v2^2`` has its pole at
``-sqrt(q_F / r_2)``, so ``r_2 = q_F / p_f^2``.  Only the ratios matter to
the LQR; the absolute level sets the QP's scaling (``S = 1/sqrt(weight)``,
:mod:`.layout`), so the position weight is kept at the default's ``1e6``
(a 1 mm scale) and the force weight at the default's ``1`` (a 1 N scale,
which also keeps the grip's L1 price ``grip_l1`` meaningful).

At ``p = 20``, ``p_f = 50``: ``position 1e6``, ``velocity 7500``,
``acceleration 18.75``, ``input [0.015625, 4e-4]`` (the defaults' ``force``
and force-rate weights already give ``-50``).  The default weights instead
weight every derivative alike, ``q_p/r = 1e9``, ``q_v/r = 1e6``,
``q_a/r = 1e3``: with ``w = s^2`` the polynomial is ``(w - 1000)(w^2 + 10^6)``, poles
``-31.6`` and ``-22.4 +- 22.4j`` (31.6 rad/s), faster than the paper's.

Measured on the sampled model (``Params()``, 1 kHz; ``tests/test_mpc_adaptive.py``):
the matched weights give ``-19.1``, ``-20.4 +- 0.9j`` and ``-50.0`` (the
triple root splits slightly under sampling and the palms' ``b``, ``c``), at
object masses from 0.25 to 4 kg alike.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from mpc_push.controllers.base import Array
from mpc_push.controllers.mpc.problem import sampled_z_model
from mpc_push.controllers.mpc.settings import MpcWeights
from mpc_push.core.model import Params
from mpc_push.errors import ParameterError


def matched_weights(
    motion_pole: float = -20.0, force_pole: float = -50.0, position: float = 1.0e6, force: float = 1.0
) -> MpcWeights:
    """Weights whose LQR puts a triple motion pole at ``motion_pole`` and the force pole at ``force_pole``.

    Parameters
    ----------
    motion_pole, force_pole : float
        The closed-loop poles [rad/s], < 0.
    position, force : float
        The position [1/m^2] and force [1/N^2] weights (the scaling); the
        others follow (module notes).  ``grip_l1`` and ``grip_quadratic`` are
        the defaults.
    """
    if not (motion_pole < 0.0 and force_pole < 0.0 and position > 0.0 and force > 0.0):
        raise ParameterError(
            f"matched_weights: poles must be < 0 and weights > 0, got {motion_pole!r}, {force_pole!r}, "
            f"{position!r}, {force!r}"
        )
    p, pf = -motion_pole, -force_pole
    r = position / p**6
    return MpcWeights(
        position=position,
        velocity=3.0 * p**4 * r,
        acceleration=3.0 * p**2 * r,
        force=force,
        input=(r, force / pf**2),
    )


def closed_loop_poles(params: Params, dt: float, weights: MpcWeights) -> Array:
    """Continuous-time equivalents ``log(lambda) / dt`` of the unconstrained MPC's closed-loop poles.

    The LQR of the sampled z-model (:func:`~.problem.sampled_z_model`) with
    ``Q = diag(position, velocity, acceleration, force)``, ``R = diag(input)``;
    sorted by real part (4 values: three motion poles, one force pole) [rad/s].
    """
    Az, Bz = sampled_z_model(params, dt)
    Q = np.diag([weights.position, weights.velocity, weights.acceleration, weights.force])
    R = np.diag(np.asarray(weights.input, dtype=float))
    P = scipy.linalg.solve_discrete_are(Az, Bz, Q, R)
    K = np.linalg.solve(R + Bz.T @ P @ Bz, Bz.T @ P @ Az)
    lam = np.linalg.eigvals(Az - Bz @ K).astype(complex)
    poles = np.log(lam) / dt
    return poles[np.argsort(poles.real)]
