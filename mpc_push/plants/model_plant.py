"""The paper's exact in-contact model as a :class:`~mpc_push.plants.base.Plant`.

:class:`ModelPlant` integrates the discrete x-model of :mod:`mpc_push.core.model`
(``x = [x_o, x_o', tau_1, tau_2]``, ``x[k+1] = Ad x[k] + Bd u`` with ``u``
held, :func:`~mpc_push.core.model.discrete_x_model`) and reports the contact
forces of :func:`~mpc_push.core.model.contact_forces`.  It is the paper's
permanent-contact assumption made explicit: both palms are glued to the
object for ever.

**It is not a truth plant.**  It never separates: a palm asked to pull keeps
touching and the reported force has the wrong sign (``F1 < 0`` or
``F2 > 0``), exactly the pulls the paper's own simulation would show.  Use it
for tests (a controller whose model is exact: no model error, no plant
error, the controller's one-step force prediction is the plant's next force
to rounding) and to reproduce the paper's assumption on purpose; use
:class:`~mpc_push.plants.rigid.RigidPlant` (or the MuJoCo plant) to see what
really happens when a controller asks for a pull.

External force: a constant ``f_ext`` [N] on the object along +x enters eq. 5
as one more input, ``m x_o'' = tau_1 + tau_2 - b x_o' - c x_o + f_ext``,
integrated exactly (zero-order hold, like ``u``).  The palms share the
object's acceleration, so each contact force changes by ``-m_i f_ext / m``
(``F_i = tau_i - b_i x_o' - c_i x_o - m_i x_o''``); with ``f_ext = 0`` the
forces are :func:`~mpc_push.core.model.contact_forces` unchanged.

:class:`~mpc_push.plants.base.StepReport` extremes (``min_F1``, ``max_F2``)
are taken at the substep points ``j h`` of each call, start included, like
the rigid plant's; the state at the end of a call is one exact map over the
whole call (so it equals ``Ad x + Bd u`` of a controller with the same
period bit for bit).  ``separated_time``, ``max_gap`` and ``impacts`` are
always 0.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_push.core import model
from mpc_push.core.model import Params
from mpc_push.core.numbers import finite_number, whole_steps
from mpc_push.errors import ParameterError, SimulationError
from mpc_push.plants.base import Observation, Plant, StepReport, finite_pair

Array = NDArray[np.float64]


class _CallMaps:
    """Exact maps of one call length: the end state, and the forces at the substep points."""

    def __init__(self, p: Params, duration: float, n: int) -> None:
        A = model.state_matrix(p)
        e_f = np.array([[0.0], [1.0 / p.m], [0.0], [0.0]])  # f_ext enters x_o'' as f / m
        self.Ad, self.Bd = model.discrete_x_model(p, duration)
        self.Bf = model.zoh(A, e_f, duration)[1][:, 0]
        self.substeps = n
        # Forces [F1, F2] = Fx x at f = 0 (eq. 6, 1), plus F_f f.
        C2 = model.output_matrix(p)[1]
        Fx = np.vstack([C2, p.mo * A[1] - C2])  # A[1] @ x = x_o'' at f = 0
        F_f = -np.array([p.m1, p.m2]) / p.m
        # Substep points j h as powers of the one-substep map of w = [x, u, f]
        # (u and f constant); the last point is the exact end map itself.
        Ad_h, Bd_h = model.discrete_x_model(p, duration / n)
        E = np.eye(7)
        E[:4, :4], E[:4, 4:6] = Ad_h, Bd_h
        E[:4, 6] = model.zoh(A, e_f, duration / n)[1][:, 0]
        F_w = np.hstack([Fx, np.zeros((2, 2)), F_f[:, None]])  # forces of w
        end = np.hstack([self.Ad, self.Bd, self.Bf[:, None]])
        rows, Ej = [F_w], np.eye(7)
        for _ in range(1, n):
            Ej = E @ Ej
            rows.append(F_w @ Ej)
        rows.append(Fx @ end + np.hstack([np.zeros((2, 6)), F_f[:, None]]))
        self.forces = np.vstack(rows)  # (2 (n + 1), 7): [F1, F2] of each point from w


class ModelPlant(Plant):
    """The paper's in-contact model as a plant: never separates, reports pulls.

    Parameters
    ----------
    params : Params
        The model's parameters (kg, N s/m, N/m).
    timestep : float
        Substep ``h`` [s] at which the report's force extremes are sampled,
        default 1e-4 s; an :meth:`advance` duration must be a whole number of
        substeps.  The motion itself is exact whatever ``h``.

    Attributes
    ----------
    state : ndarray
        Copy of the model state ``[x_o, x_o', tau_1, tau_2]``.
    t : float
        Current time [s].

    Notes
    -----
    ``tau`` is part of the model state: :meth:`advance` starts from its
    ``tau0`` argument (the simulator passes the actuator force of the
    period), and :meth:`observe` evaluates the forces with the ``tau`` given.
    Palm positions equal the object's, gaps are 0.0 and both contacts are
    always on; ``F1 < 0`` or ``F2 > 0`` is a pull the model cannot refuse.
    """

    type = "model"

    def __init__(self, params: Params, timestep: float = 1e-4) -> None:
        if not isinstance(params, Params):
            raise ParameterError(f"params: expected Params, got {type(params).__name__}")
        timestep = finite_number(timestep, "timestep")
        if timestep <= 0.0:
            raise ParameterError(f"timestep: must be finite and > 0 s, got {timestep!r}")
        self.params = params
        self.timestep = timestep
        self._maps: dict[float, _CallMaps] = {}
        self._x = np.zeros(4)
        self._t0 = 0.0
        self._k = 0  # substeps since reset
        self._ready = False

    @property
    def state(self) -> Array:
        """``[x_o, x_o', tau_1, tau_2]`` now (a copy)."""
        return self._x.copy()

    @property
    def t(self) -> float:
        """Current time [s]."""
        return self._t0 + self._k * self.timestep

    # -------------------------------------------------------------- interface

    def reset(self, t0: float, x_o: float, v_o: float, tau0: ArrayLike) -> Observation:
        """Both palms on the object at ``x_o`` [m], all moving at ``v_o`` [m/s], actuators at ``tau0``."""
        t0 = finite_number(t0, "t0")
        x = finite_number(x_o, "x_o")
        v = finite_number(v_o, "v_o")
        self._t0, self._k = t0, 0
        tau1, tau2 = finite_pair(tau0, "tau0", self.type, t0)
        self._x[:] = (x, v, tau1, tau2)
        self._ready = True
        return self.observe(tau0)

    def observe(self, tau: ArrayLike, f_ext: float = 0.0) -> Observation:
        """The state now with the actuators at ``tau`` [N] and ``f_ext`` [N] on the object.

        ``F1``/``F2`` are the in-contact forces (eq. 6, 1), of either sign.
        """
        self._require_reset()
        tau1, tau2 = self._pair(tau, "tau")
        f = self._force(f_ext)
        x = np.array((self._x[0], self._x[1], tau1, tau2))
        F1, F2 = model.contact_forces(x, self.params)
        a = model.object_acceleration(x, self.params)
        if f:
            p = self.params
            a += f / p.m
            F1 -= p.m1 * f / p.m
            F2 -= p.m2 * f / p.m
        xo, vo = float(x[0]), float(x[1])
        return Observation(
            t=self.t,
            x_o=xo,
            v_o=vo,
            a_o=a,
            x1=xo,
            v1=vo,
            x2=xo,
            v2=vo,
            F1=F1,
            F2=F2,
            gap1=0.0,
            gap2=0.0,
            contact1=True,
            contact2=True,
        )

    def advance(self, tau0: ArrayLike, u: ArrayLike, duration: float, f_ext: float = 0.0) -> StepReport:
        """Integrate the in-contact model over ``duration`` [s] from ``tau0`` [N] at the rate ``u`` [N/s].

        ``f_ext`` [N] on the object is constant over the call.  The report's
        ``min_F1``/``max_F2`` are the extremes at the substep points, start
        included, of either sign (a negative ``min_F1`` or a positive
        ``max_F2`` is a pull).
        """
        self._require_reset()
        tau1, tau2 = self._pair(tau0, "tau0")
        u1, u2 = self._pair(u, "u")
        f = self._force(f_ext)
        maps = self._call_maps(duration)
        x = np.array((self._x[0], self._x[1], tau1, tau2))
        uu = np.array((u1, u2))
        F = (maps.forces @ np.concatenate([x, uu, [f]])).reshape(-1, 2)
        x = maps.Ad @ x + maps.Bd @ uu
        if f:
            x = x + maps.Bf * f
        if not math.isfinite(float(x.sum())):
            raise SimulationError(f"model plant: non-finite state {x.tolist()} at t = {self.t:.9g} s")
        self._x[:] = x
        self._k += maps.substeps
        return StepReport(
            separated_time=0.0,
            max_gap=0.0,
            impacts=0,
            min_F1=float(F[:, 0].min()),
            max_F2=float(F[:, 1].max()),
        )

    # ---------------------------------------------------------------- helpers

    def _call_maps(self, duration: float) -> _CallMaps:
        d = finite_number(duration, "duration")
        maps = self._maps.get(d)
        if maps is None:
            if d <= 0.0:
                raise ParameterError(f"duration: must be finite and > 0 s, got {duration!r}")
            n = whole_steps(d, self.timestep)
            if n is None:
                raise ParameterError(
                    f"duration: {d!r} s is not a multiple of the plant timestep {self.timestep!r} s"
                )
            maps = self._maps[d] = _CallMaps(self.params, d, n)
        return maps

    def _require_reset(self) -> None:
        if not self._ready:
            raise SimulationError("model plant: call reset() before observe()/advance()")

    def _pair(self, value: ArrayLike, name: str) -> tuple[float, float]:
        return finite_pair(value, name, self.type, self.t)

    def _force(self, value: float) -> float:
        try:
            f = float(value)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"f_ext: expected a number, got {value!r}") from exc
        if not math.isfinite(f):
            raise SimulationError(f"model plant: non-finite f_ext = {f!r} at t = {self.t:.9g} s")
        return f
