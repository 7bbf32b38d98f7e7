"""The force planner of eq. 21, in the paper's two variants.

``F1_d = 0.5 m_o (a + |a|) + F_I_d``: the palm that accelerates the object
pushes hard, the other keeps ``F_I_d``.  With ``F1 = F1_d`` exactly,
``F2 = m_o a - F1_d = -F_I_d - m_o max(-a, 0)``.

``desired`` uses the reference acceleration ``a = x_d''``; ``actual`` uses "the
actual motion" (section 4), which the paper does not pin down.  The paper
controller reads it either as the acceleration the model implies for the
measured state (``z3``) or as a measured acceleration, the backward
difference of the sensed velocity (``acceleration: model | measured`` in
:mod:`mpc_push.controllers.paper`; the argument and the numbers of both in
``docs/paper_fidelity.md``).  Either way :func:`plan_F1` takes the
acceleration and its rate; the rate goes only into ``dF1_d/dt``.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

PlannerVariant = Literal["desired", "actual"]


class ForcePlan(NamedTuple):
    """Desired palm-1 force [N] and its time derivative [N/s]."""

    F1_d: float
    dF1_d: float


def plan_F1(a: float, jerk: float, F_I_d: float, dF_I_d: float, mo: float, dt: float = 0.0) -> ForcePlan:
    """Eq. 21 and its time derivative.

    Parameters
    ----------
    a, jerk : float
        The acceleration the planner uses [m/s^2] and its rate [m/s^3].
    F_I_d, dF_I_d : float
        Desired interaction force [N] and its rate [N/s].
    mo : float
        The object mass the planner believes [kg].
    dt : float
        Sample period [s] of the controller using the plan; 0 for continuous time.

    Notes
    -----
    ``d/dt 0.5 m_o (a + |a|) = m_o jerk`` where ``a > 0`` and 0 where ``a < 0``.
    A sampled controller holds its command over ``dt`` while ``a`` moves to
    ``a + jerk dt``, so with ``dt > 0`` the derivative is the secant
    ``(F1_d(a + jerk dt) - F1_d(a)) / dt``: it is exact across the kink at
    ``a = 0`` (where the one-sided derivative is wrong by ``m_o jerk`` and a
    rounding-level ``a`` would pick the branch), and equals ``m_o jerk [a > 0]``
    away from it.
    """
    push = a + abs(a)
    F1_d = 0.5 * mo * push + F_I_d
    if dt > 0.0:
        a_next = a + jerk * dt
        dF1_d = 0.5 * mo * ((a_next + abs(a_next)) - push) / dt + dF_I_d
    else:
        pushing = a > 0.0 or (a == 0.0 and jerk > 0.0)
        dF1_d = (mo * jerk if pushing else 0.0) + dF_I_d
    return _new_plan(ForcePlan, (F1_d, dF1_d))


#: ``ForcePlan(F1_d, dF1_d)`` without the Python-level ``__new__`` of a NamedTuple (the same tuple).
_new_plan = tuple.__new__


def planned_F2(a: float, F1_d: float, mo: float) -> float:
    """``F2`` that results when ``F1 = F1_d`` and the object accelerates at ``a``."""
    return mo * a - F1_d
