"""The controller interface: one small object a user's own loop can drive.

A controller is built from the parameters it believes (:class:`Params`), its
settings, the task and the control period.  Then::

    ctrl.reset(t0, measurement, tau0)
    every sample:  cmd = ctrl.step(t, measurement)   # apply cmd.tau, ramping at cmd.u

It sees only a :class:`Measurement` (what sensors give) and its own state —
the actuator forces ``tau`` it commands, which are the integrator states of
eq. 7.  ``u = tau'`` is held over the period, so ``tau`` ramps linearly from
``cmd.tau`` to ``cmd.tau + cmd.u * dt``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_push.core import model
from mpc_push.core.model import Params
from mpc_push.core.task import Task
from mpc_push.errors import ParameterError, SimulationError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Measurement:
    """What the robot's sensors report at a sample instant (SI units).

    ``F1``/``F2`` are the measured contact forces, ``nan`` when the robot has
    no force sensors.
    """

    x_o: float
    v_o: float
    F1: float = math.nan
    F2: float = math.nan


@dataclass(frozen=True)
class Command:
    """Actuator command for one control period.

    Attributes
    ----------
    tau : ndarray, shape (2,)
        Actuator forces at the start of the period [N].
    u : ndarray, shape (2,)
        Actuator force rates held over the period [N/s].
    info : dict
        Diagnostics (``F1_d``, ``F_I_d``, ``pull_demand``, ...), all floats.
    """

    tau: Array
    u: Array
    info: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class NextForces:
    """The model's contact forces one period ahead: ``[F1, F2] = Fx x + Fu u``.

    ``F1 = C2 x`` and ``F2 = m_o x_o'' - F1`` with ``x_o'' = T*[2] x`` (eq. 6, 1),
    both at ``x[k+1] = Ad x + Bd u`` with ``u`` held over the period.

    Attributes
    ----------
    Fx : ndarray, shape (2, 4)
        State part.
    Fu : ndarray, shape (2, 2)
        Input part.
    """

    Fx: Array
    Fu: Array

    @classmethod
    def of(cls, params: Params, dt: float) -> NextForces:
        """The map of the in-contact model ``params`` sampled at ``dt``."""
        Ad, Bd = model.discrete_x_model(params, dt)
        C2 = model.output_matrix(params)[1]
        F_of_x = np.vstack([C2, params.mo * model.T_star(params)[2] - C2])
        return cls(Fx=F_of_x @ Ad, Fu=F_of_x @ Bd)


class Controller(ABC):
    """Base class of every controller; subclasses implement :meth:`_compute`."""

    type: ClassVar[str]

    def __init__(self, params: Params, task: Task, dt: float) -> None:
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ParameterError(f"dt: control period must be > 0, got {dt!r}")
        self.params = params
        self.task = task
        self.dt = float(dt)
        self._Ad, self._Bd = model.discrete_x_model(params, dt)
        self._K, self._beta = model.decoupling_gains(params)
        self._T = model.T_star(params)
        #: the model-predicted contact forces one period ahead (logged as ``pull_demand``)
        self.next_forces = NextForces.of(params, dt)
        self._tau = np.zeros(2)
        self._k = 0
        self._delay = 0
        self._history: deque[tuple[Array, Array]] = deque()

    def set_delay_compensation(self, steps: int) -> None:
        """Compensate a known measurement delay of ``steps`` control periods.

        A measurement taken ``d`` periods ago is predicted forward to now with
        the controller's own in-contact model and its own last ``d`` commands
        (the actuator forces it applied are its own state): ``x[k] = Ad^d
        x[k-d] + sum Ad^(d-1-i) Bd u[k-d+i]``.  Before ``d`` commands exist the
        measurement is taken to be of time 0 (what a delayed sensor reports
        first), so the prediction spans the commands issued so far.  Exact for
        the in-contact model; it cannot know of separation or disturbances.
        """
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ParameterError(f"delay compensation: expected an integer >= 0, got {steps!r}")
        self._delay = steps
        self._history = deque(maxlen=steps) if steps else deque()

    # -- public verbs -------------------------------------------------------
    def reset(self, t0: float, measurement: Measurement, tau0: ArrayLike) -> None:
        """Start a run at ``t0`` with the actuators at ``tau0`` [N]."""
        tau0 = np.asarray(tau0, dtype=float).reshape(2)
        if not np.all(np.isfinite(tau0)):
            raise ParameterError(f"tau0: must be finite, got {tau0!r}")
        self._tau = tau0.copy()
        self._k = 0
        self._history.clear()
        self._reset(t0, measurement)

    def step(self, t: float, measurement: Measurement) -> Command:
        """Compute the command for the period starting at ``t``."""
        xo, vo = measurement.x_o, measurement.v_o
        tau1, tau2 = self._tau.tolist()
        finite = math.isfinite(xo) and math.isfinite(vo)
        if finite:
            if self._delay:
                xo, vo = self._predict_delayed(xo, vo)
                measurement = Measurement(xo, vo, measurement.F1, measurement.F2)
            x = np.array((xo, vo, tau1, tau2))
            u, info = self._compute(t, x, measurement)
        else:
            x = np.array((math.nan, math.nan, tau1, tau2))
            u, info = self._on_bad_measurement(t, measurement)
        u = np.asarray(u, dtype=float)
        if u.shape != (2,) or not (math.isfinite(u[0]) and math.isfinite(u[1])):
            raise SimulationError(
                f"{self.type} controller produced a non-finite command {u!r} at step {self._k}, t = {t:.6g} s"
            )
        if finite:  # model-predicted contact forces one period ahead
            nf = self.next_forces
            F1n, F2n = (nf.Fx @ x + nf.Fu @ u).tolist()
            info["pull_demand"] = model.pull_demand(F1n, F2n)
        else:
            info["pull_demand"] = math.nan
        tau = self._tau
        self._tau = tau + u * self.dt
        self._k += 1
        if self._delay:
            self._history.append((tau, u))
        return Command(tau=tau, u=u, info=info)

    def _predict_delayed(self, xo: float, vo: float) -> tuple[float, float]:
        """``(x_o, v_o)`` now, from a measurement ``len(history)`` periods old."""
        if not self._history:
            return xo, vo
        tau_then = self._history[0][0]
        x = np.array((xo, vo, tau_then[0], tau_then[1]))
        Ad, Bd = self._Ad, self._Bd
        for _, u in self._history:
            x = Ad @ x + Bd @ u
        return float(x[0]), float(x[1])

    def metrics(self) -> dict[str, float]:
        """Run-level numbers the controller collected (solve times, fallbacks, ...)."""
        return {}

    # -- for subclasses -----------------------------------------------------
    def _reset(self, t0: float, measurement: Measurement) -> None:  # noqa: B027
        """Hook: reset internal state."""

    @abstractmethod
    def _compute(self, t: float, x: Array, measurement: Measurement) -> tuple[Array, dict[str, float]]:
        """Return ``(u, info)`` for the model state ``x = [x_o, v_o, tau1, tau2]``."""

    def _on_bad_measurement(self, t: float, measurement: Measurement) -> tuple[Array, dict[str, float]]:
        raise SimulationError(
            f"non-finite measurement (x_o={measurement.x_o!r}, v_o={measurement.v_o!r}) at step "
            f"{self._k}, t = {t:.6g} s; the {self.type} controller has no fallback"
        )
