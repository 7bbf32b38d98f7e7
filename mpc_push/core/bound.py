"""The section 3.3 bound on the interaction-force error, and the same bound in the controller's view.

**The paper's bound is an identity of Newton's law.**  With ``F1_d`` from
eq. 21 on the *desired* acceleration and the *model* mass
(``F1_d = 0.5 m_o (a_d + |a_d|) + F_I_d``, :func:`mpc_push.core.planner.plan_F1`),
``e_1 = F1_d - F1``, ``e_I = F_I_d - F_I`` with ``F_I = min(F1, -F2)`` and the
object's true mass ``m = m_o + dm``::

    |e_I| <= |e_1| + m_o |e_x''| + |dm| |x_o''| + |f_ext|,    e_x'' = a_d - a_o.

The paper's bound is the one without ``|f_ext|``: it assumes
``m_o x_o'' = F1 + F2``.  With an external force on the object, Newton's law
for the object alone is ``F1 + F2 + f_ext = m a_o``, so
``-F2 = F1 + f_ext - m a_o`` and
``F_I = min(F1, -F2) = F1 - max(0, m a_o - f_ext)``; with
``F1_d = F_I_d + max(0, m_o a_d)``,

    e_I = e_1 - max(0, m_o a_d) + max(0, m a_o - f_ext),

and ``max(0, .)`` is 1-Lipschitz, so
``|e_I| <= |e_1| + |m a_o - f_ext - m_o a_d| <= |e_1| + m_o |a_o - a_d| + |dm| |a_o| + |f_ext|``.

*What it can show and what it cannot.*  Every step uses only Newton's law
for the object and the definition of ``F_I``: the inequality holds for any
``F1`` (any controller, any target), any motion, any contact state.  A palm
that has let go (``F1 = 0``) makes ``|e_1|`` large by exactly as much as
``|e_I|``.  So :func:`interaction_force_error_bound` evaluated on a log can
exceed ``|e_I|``'s value only by rounding, or on a log whose forces, mass or
acceleration break ``m a_o = F1 + F2 + f_ext`` (a plant or logging error):
it checks the log, not the controller.  It cannot show that the grip was
kept, nor that the controller knew its grip error.

**The bound in the controller's view** (:func:`believed_error_bound`).  What
the paper uses the bound for is the controller's side: it controls ``F1``
towards its own target and believes its grip error is small when its own
``e_1`` and motion error are.  Evaluate the same chain on what the
controller has: its ``F1`` target ``F1_t`` (what it aimed at: the paper
planner's ``F1_d`` with the mass it uses now, the MPC's planned ``F1``) and
its belief of the contact forces ``F1^, F2^`` (its in-contact model of the
state it acts on, or its estimate).  In its model
``F_I^ = min(F1^, -F2^) = F1^ - max(0, F1^ + F2^)``, and with
``P_t = F1_t - F_I_d`` (the push the target adds to the grip) and
``P^ = max(0, F1^ + F2^)`` (the push it believes the motion takes),

    e_I^ = F_I_d - F_I^ = (F1_t - F1^) - (P_t - P^),
    |e_I^| <= |F1_t - F1^| + |P_t - P^| =: B_own.

For an eq. 21 target on an acceleration ``a_t`` with the controller's mass
``m_o^`` and force ``f^`` (``F1^ + F2^ = m_o^ a^ - f^``),
``|P_t - P^| <= m_o^ |a_t - a^|``: the paper's bound with the controller's
mass (``dm = 0`` in its view) and acceleration.  ``B_own`` bounds the
controller's *believed* grip error for any target; compared with the plant's
true ``|e_I|`` it fails exactly where the belief of ``F_I`` is wrong:

    |e_I| - B_own <= |e_I| - |e_I^| <= |F_I^ - F_I|,

so ``|e_I| - B_own > 0`` proves the controller's ``F_I`` was off by at least
that much (separation it does not model, a wrong mass or wrong palms); an
exact belief keeps it ``<= 0`` up to rounding.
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

    An identity of the object's Newton's law (module docstring): on a log
    that obeys ``m a_o = F1 + F2 + f_ext`` it is never below ``|e_I|`` beyond
    rounding, whatever the controller did.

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


def believed_error_bound(
    F1_target: ArrayLike, F1_believed: ArrayLike, F2_believed: ArrayLike, F_I_d: ArrayLike
) -> NDArray[np.float64]:
    """``B_own = |F1_t - F1^| + |F1_t - F_I_d - max(0, F1^ + F2^)|``, sample by sample [N].

    The section 3.3 bound in the controller's view (module docstring): its
    ``F1`` target ``F1_t`` and its believed contact forces ``F1^``, ``F2^``.
    It bounds the controller's believed grip error
    ``|F_I_d - min(F1^, -F2^)|`` exactly; the plant's ``|e_I|`` above it
    measures how wrong the controller's ``F_I`` was.

    Parameters
    ----------
    F1_target : array_like
        The ``F1`` the controller aimed at [N].
    F1_believed, F2_believed : array_like
        The contact forces the controller believes [N] (``F1 >= 0``, ``F2 <= 0`` in contact).
    F_I_d : array_like
        Desired interaction force [N].
    """
    F1_t = np.asarray(F1_target, dtype=float)
    F1_b = np.asarray(F1_believed, dtype=float)
    push_believed = np.maximum(0.0, F1_b + np.asarray(F2_believed, dtype=float))
    push_target = F1_t - np.asarray(F_I_d, dtype=float)
    return np.abs(F1_t - F1_b) + np.abs(push_target - push_believed)
