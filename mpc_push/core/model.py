"""The paper's model of one-dimensional two-arm pushing, as pure functions.

State ``x = [x_o, x_o', tau_1, tau_2]`` and input ``u = [tau_1', tau_2']``
(eq. 7): the actuator forces are integrator states.  Outputs
``y = [x_o, F_1] = C x`` (eq. 9).  The decoupling transform
``z = T* x = [x_o, x_o', x_o'', F_1]`` (eq. 13) and the state feedback
``u = alpha(x) + beta v`` (eq. 14-15, with the erratum of docs/design.md §2) turn
the system into a triple integrator ``z1''' = v1`` and a single integrator
``z4' = v2``.

Sign conventions: palm 1 is on the left and pushes in +x (``F_1 >= 0``),
palm 2 is on the right and pushes in -x (``F_2 <= 0``).  Every function here
assumes both palms touch the object; the truth plant (``mpc_push.plants``)
does not.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field

from mpc_push.core.validated import Divisor, NonNegativeQuantity, Validated, Wording

Array = NDArray[np.float64]


Mass = Annotated[Divisor, Wording(what="mass")]
"""A mass [kg] in ``[1e-6, 1e6]`` (:data:`~mpc_push.core.validated.QUANTITY_MIN`,
:data:`~mpc_push.core.validated.QUANTITY_MAX`: the model divides by masses)."""


class Params(Validated):
    """Physical parameters of the palms and the object (SI units).

    A frozen, validated value object (:class:`~mpc_push.core.validated.Validated`):
    ``Params(mo=-1.0)`` raises :class:`~mpc_push.errors.ParameterError`; a
    scenario's ``plant.params`` is validated by the same field declarations.

    Parameters
    ----------
    m1, m2 : float
        Effective masses of palm 1 and palm 2 [kg], in ``[1e-6, 1e6]``.
    mo : float
        Object mass [kg], in ``[1e-6, 1e6]``.
    b1, b2 : float
        Palm damping [N s/m], in ``[0, 1e6]``.
    c1, c2 : float
        Palm stiffness [N/m], in ``[0, 1e6]`` (springs about the touching position).

    The ranges (:data:`~mpc_push.core.validated.QUANTITY_MAX`) keep the ratios the
    model forms (``1/m``, ``b/m``, ``c/m``) finite; a combination whose QP or
    filter is still unsound is refused where the controller is built.
    """

    m1: Mass = Field(1.0, description="effective mass of palm 1 [kg], 1e-6 .. 1e6 (the model divides by it)")
    m2: Mass = Field(1.0, description="effective mass of palm 2 [kg], 1e-6 .. 1e6 (the model divides by it)")
    mo: Mass = Field(1.0, description="object mass [kg], 1e-6 .. 1e6 (the model divides by it)")
    b1: NonNegativeQuantity = Field(1.0, description="damping of palm 1 [N s/m], 0 .. 1e6")
    b2: NonNegativeQuantity = Field(1.0, description="damping of palm 2 [N s/m], 0 .. 1e6")
    c1: NonNegativeQuantity = Field(1.0, description="stiffness of palm 1 [N/m], 0 .. 1e6")
    c2: NonNegativeQuantity = Field(1.0, description="stiffness of palm 2 [N/m], 0 .. 1e6")

    @property
    def m(self) -> float:
        """Total mass ``m1 + m2 + mo`` moving together in contact [kg]."""
        return self.m1 + self.m2 + self.mo

    @property
    def b(self) -> float:
        """Total damping ``b1 + b2`` [N s/m]."""
        return self.b1 + self.b2

    @property
    def c(self) -> float:
        """Total stiffness ``c1 + c2`` [N/m]."""
        return self.c1 + self.c2

    def replace(self, **changes: float) -> Params:
        """Return a copy with some parameters changed (validated again)."""
        return Params(**{**self.model_dump(), **changes})


# ---------------------------------------------------------------------------
# State equation and outputs (eq. 5-9)
# ---------------------------------------------------------------------------


def state_matrix(p: Params) -> Array:
    """``A`` with ``f(x) = A x`` (eq. 7): the drift is linear in 1-D."""
    m = p.m
    return np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-p.c / m, -p.b / m, 1.0 / m, 1.0 / m],
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0],
        ]
    )


def input_matrix() -> Array:
    """``g`` of eq. 7 (constant): ``tau_i' = u_i``."""
    return np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])


def f(x: ArrayLike, p: Params) -> Array:
    """Drift ``f(x)`` of eq. 7."""
    return state_matrix(p) @ np.asarray(x, dtype=float)


def g(p: Params) -> Array:  # noqa: ARG001 - kept for the paper's signature
    """Input field ``g(x)`` of eq. 7 (independent of the state)."""
    return input_matrix()


def object_acceleration(x: ArrayLike, p: Params) -> float:
    """``x_o'' = (tau1 + tau2 - b x_o' - c x_o) / m`` (eq. 5), in contact."""
    x = np.asarray(x, dtype=float)
    return float((x[2] + x[3] - p.b * x[1] - p.c * x[0]) / p.m)


def output_matrix(p: Params) -> Array:
    """``C = [C1; C2]`` of eq. 9: ``y = [x_o, F_1] = C x``."""
    m = p.m
    return np.array(
        [
            [1.0, 0.0, 0.0, 0.0],
            [p.m1 * p.c / m - p.c1, p.m1 * p.b / m - p.b1, 1.0 - p.m1 / m, -p.m1 / m],
        ]
    )


def contact_forces(x: ArrayLike, p: Params) -> tuple[float, float]:
    """``(F1, F2)`` implied by the state while both palms touch (eq. 6, 1).

    ``F1 = C2 x`` and ``F2 = m_o x_o'' - F1``.
    """
    x = np.asarray(x, dtype=float)
    F1 = float(output_matrix(p)[1] @ x)
    F2 = p.mo * object_acceleration(x, p) - F1
    return F1, F2


def interaction_force(F1: ArrayLike, F2: ArrayLike) -> NDArray[np.float64] | float:
    """``F_I = min(F1, -F2)`` (eq. 4); works on scalars and arrays."""
    out = np.minimum(np.asarray(F1, dtype=float), -np.asarray(F2, dtype=float))
    return float(out) if out.ndim == 0 else out


def pull_demand(F1: float, F2: float) -> float:
    """The largest pull a pair of contact forces asks for: ``max(F2, -F1, 0)``."""
    return max(F2, -F1, 0.0)


# ---------------------------------------------------------------------------
# Decoupling (eq. 12-15)
# ---------------------------------------------------------------------------


def T_star(p: Params) -> Array:
    """Differential ``T*`` of the state transformation ``z = T* x`` (eq. 13)."""
    m = p.m
    C2 = output_matrix(p)[1]
    return np.array(
        [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [-p.c / m, -p.b / m, 1.0 / m, 1.0 / m],
            C2,
        ]
    )


def T_star_inv(p: Params) -> Array:
    """Inverse of ``T*`` in closed form: ``x = T*^-1 z``.

    From rows 3 and 4 of ``T*``: ``tau1 + tau2 = m z3 + b z2 + c z1`` and
    ``F1 = tau1 - m1 z3 - b1 z2 - c1 z1``, hence
    ``tau1 = z4 + m1 z3 + b1 z2 + c1 z1`` and ``tau2 = (m - m1) z3 + b2 z2 + c2 z1 - z4``.
    """
    return np.array(
        [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [p.c1, p.b1, p.m1, 1.0],
            [p.c2, p.b2, p.m - p.m1, -1.0],
        ]
    )


def Phi(p: Params) -> Array:
    """Decoupling matrix ``Phi`` of eq. 12 (constant, ``det = -1/m``)."""
    m = p.m
    return np.array([[1.0 / m, 1.0 / m], [1.0 - p.m1 / m, -p.m1 / m]])


def Phi_inv(p: Params) -> Array:
    """``Phi^-1 = [[m1, 1], [m - m1, -1]]`` (the typeset inverse is broken)."""
    return np.array([[p.m1, 1.0], [p.m - p.m1, -1.0]])


def lie_terms(x: ArrayLike, p: Params) -> Array:
    """``[L_f^3 h1, L_f h2]`` at ``x`` (eq. 15, second row per the erratum)."""
    return lie_matrix(p) @ np.asarray(x, dtype=float)


def lie_matrix(p: Params) -> Array:
    """``L`` with ``[L_f^3 h1, L_f h2] = L x`` (both are linear in 1-D).

    ``L_f^3 h1 = -(c/m) x2 + (b/m) [(b/m) x2 + (c/m) x1 - (x3 + x4)/m]``;
    ``L_f h2 = ((m1 c - m c1)/m) x2 - ((m1 b - m b1)/m) [(b/m) x2 + (c/m) x1 - (x3 + x4)/m]``.
    """
    m, b, c = p.m, p.b, p.c
    bracket = np.array([c / m, b / m, -1.0 / m, -1.0 / m])  # coefficients of [...]
    row1 = np.array([0.0, -c / m, 0.0, 0.0]) + (b / m) * bracket
    row2 = np.array([0.0, (p.m1 * c - m * p.c1) / m, 0.0, 0.0]) - ((p.m1 * b - m * p.b1) / m) * bracket
    return np.vstack([row1, row2])


def decoupling_gains(p: Params) -> tuple[Array, Array]:
    """``(K, beta)`` with ``u = alpha(x) + beta v``, ``alpha(x) = K x``.

    ``beta = Phi^-1`` and ``K = -Phi^-1 L`` (eq. 14).
    """
    Pinv = Phi_inv(p)
    return -Pinv @ lie_matrix(p), Pinv


def decoupling_law(x: ArrayLike, v: ArrayLike, p: Params) -> Array:
    """``u = Phi^-1 (v - [L_f^3 h1, L_f h2])`` (eq. 15)."""
    return Phi_inv(p) @ (np.asarray(v, dtype=float) - lie_terms(x, p))


def decoupled_input(x: ArrayLike, u: ArrayLike, p: Params) -> Array:
    """Inverse of the decoupling law: the ``v`` that ``u`` realises at ``x``."""
    return Phi(p) @ np.asarray(u, dtype=float) + lie_terms(x, p)


# ---------------------------------------------------------------------------
# Discrete models
# ---------------------------------------------------------------------------


def zoh(A: Array, B: Array, dt: float) -> tuple[Array, Array]:
    """Exact zero-order-hold discretisation of ``x' = A x + B u`` over ``dt``."""
    from scipy.linalg import expm

    n, k = B.shape
    M = np.zeros((n + k, n + k))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def discrete_x_model(p: Params, dt: float) -> tuple[Array, Array]:
    """``x[k+1] = Ad x[k] + Bd u[k]`` with ``u`` held over ``dt`` (in contact)."""
    return zoh(state_matrix(p), input_matrix(), dt)


def discrete_z_model(dt: float) -> tuple[Array, Array]:
    """The decoupled model with ``v`` held: triple integrator + integrator.

    ``z = [z1, z2, z3, z4]``, ``v = [v1, v2]``; exact for ``v`` constant over ``dt``.
    """
    A = np.array(
        [
            [1.0, dt, dt * dt / 2.0, 0.0],
            [0.0, 1.0, dt, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    B = np.array([[dt**3 / 6.0, 0.0], [dt * dt / 2.0, 0.0], [dt, 0.0], [0.0, dt]])
    return A, B


def discrete_z_model_sampled(p: Params, dt: float) -> tuple[Array, Array]:
    """The decoupled model of the *sampled* loop, exact when ``u`` is held.

    A sampled controller computes ``u[k] = K x[k] + Phi^-1 v[k]`` at the sample
    instant and holds ``u`` (not ``v``) over the period.  In ``z`` coordinates
    this is exactly ``z[k+1] = Az z[k] + Bz v[k]`` with
    ``Az = T (Ad + Bd K) T^-1`` and ``Bz = T Bd Phi^-1``.  It tends to
    :func:`discrete_z_model` as ``dt -> 0`` and equals it when ``b = c = 0``.
    """
    Ad, Bd = discrete_x_model(p, dt)
    K, beta = decoupling_gains(p)
    T, Ti = T_star(p), T_star_inv(p)
    return T @ (Ad + Bd @ K) @ Ti, T @ Bd @ beta


def rest_actuator_forces(x_o: float, v_o: float, p: Params) -> Array:
    """``tau_i = b_i v + c_i x``: the paper's start, both palms touching, ``F1 = F2 = 0``."""
    return np.array([p.b1 * v_o + p.c1 * x_o, p.b2 * v_o + p.c2 * x_o])
