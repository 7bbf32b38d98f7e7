"""The section 3.3 bound on the interaction-force error.

With ``F1_d`` from eq. 21 on the *desired* acceleration and the *model*
mass (``F1_d = 0.5 m_o (a_d + |a_d|) + F_I_d``, :func:`mpc_push.core.planner.plan_F1`),
``e_1 = F1_d - F1``, ``e_I = F_I_d - F_I`` with ``F_I = min(F1, -F2)`` and the
object's true mass ``m_o + dm``::

    |e_I| <= |e_1| + m_o |e_x''| + |dm| |x_o''| + |f_ext|,    e_x'' = a_d - a_o.

The paper's bound is the one without ``|f_ext|``: it assumes
``m_o x_o'' = F1 + F2``.  With an external force on the object, Newton's law
for the object alone is ``F1 + F2 + f_ext = (m_o + dm) a_o``, so
``-F2 = F1 + f_ext - m a_o`` (``m = m_o + dm``) and
``F_I = min(F1, -F2) = F1 - max(0, m a_o - f_ext)``; with
``F1_d = F_I_d + m_o max(a_d, 0)``,

    e_I = e_1 - max(0, m_o a_d) + max(0, m a_o - f_ext),

and ``max(0, .)`` is 1-Lipschitz, so
``|e_I| <= |e_1| + |m a_o - f_ext - m_o a_d| <= |e_1| + m_o |a_o - a_d| + |dm| |a_o| + |f_ext|``.
It holds for any controller and any plant whose contact forces obey that law,
so on a correct log it can only be violated by rounding (``f_ext = 0``: the
paper's bound).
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
    f_ext: ArrayLike = 0.0,
) -> NDArray[np.float64]:
    """The bound ``|e_1| + m_o |a_d - a_o| + |dm| |a_o| + |f_ext|`` on ``|e_I|``, sample by sample [N].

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
    f_ext : array_like, optional
        External force on the object along +x [N] (0: the paper's bound).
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
    bound = np.abs(e1) + model_mass * np.abs(a_d - a_o) + abs(dm) * np.abs(a_o)
    return bound + np.abs(np.asarray(f_ext, dtype=float))
