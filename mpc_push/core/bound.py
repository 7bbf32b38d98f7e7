"""The section 3.3 bound on the interaction-force error.

With ``F1_d`` from eq. 21 on the *desired* acceleration and the *model*
mass (``F1_d = 0.5 m_o (a_d + |a_d|) + F_I_d``, :func:`mpc_push.core.planner.plan_F1`),
``e_1 = F1_d - F1``, ``e_I = F_I_d - F_I`` with ``F_I = min(F1, -F2)`` and the
object's true mass ``m_o + dm``::

    |e_I| <= |e_1| + m_o |e_x''| + |dm| |x_o''|,    e_x'' = a_d - a_o.

It follows from Newton's law for the object alone, ``F1 + F2 = (m_o + dm) a_o``:
where ``a_o <= 0``, ``F_I = F1`` and ``e_I = e_1 - m_o max(a_d, 0)`` with
``max(a_d, 0) <= |a_d - a_o|``; where ``a_o >= 0``, ``F_I = -F2`` and
``e_I = e_1 + m_o (a_o - max(a_d, 0)) + dm a_o`` with
``|a_o - max(a_d, 0)| <= |a_d - a_o|``.  It holds for any controller and any
plant whose contact forces obey that law, so on a correct log it can only be
violated by rounding.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_push.core.planner import plan_F1


def interaction_force_error_bound(
    a_d: ArrayLike,
    a_o: ArrayLike,
    F1: ArrayLike,
    F_I_d: ArrayLike,
    *,
    model_mass: float,
    true_mass: float,
) -> NDArray[np.float64]:
    """The bound ``|e_1| + m_o |a_d - a_o| + |dm| |a_o|`` on ``|e_I|``, sample by sample [N].

    Parameters
    ----------
    a_d, a_o : array_like
        Desired and actual object acceleration [m/s^2].
    F1 : array_like
        Palm-1 contact force [N].
    F_I_d : array_like
        Desired interaction force [N].
    model_mass : float
        The object mass the controller believes, ``m_o`` [kg].
    true_mass : float
        The object's true mass [kg]; ``dm = true_mass - model_mass``.
    """
    a_d = np.asarray(a_d, dtype=float)
    a_o = np.asarray(a_o, dtype=float)
    F_I_d = np.asarray(F_I_d, dtype=float)
    F1_d = np.array(
        [plan_F1(a, 0.0, f, 0.0, model_mass).F1_d for a, f in zip(a_d.tolist(), F_I_d.tolist(), strict=True)],
        dtype=float,
    )
    e1 = F1_d - np.asarray(F1, dtype=float)
    dm = true_mass - model_mass
    return np.abs(e1) + model_mass * np.abs(a_d - a_o) + abs(dm) * np.abs(a_o)
