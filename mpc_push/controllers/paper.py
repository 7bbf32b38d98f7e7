"""The paper's controller: decoupling state feedback, pole placement, eq. 21.

``u = Phi^-1 (v - [L_f^3 h1, L_f h2])`` (eq. 15) makes ``z1''' = v1`` and
``z4' = v2``.  The outer loops place the poles:

* motion: ``v1 = x_d''' + k2 (x_d'' - z3) + k1 (x_d' - z2) + k0 (x_d - z1)``
  with ``s^3 + k2 s^2 + k1 s + k0 = (s - p1)(s - p2)(s - p3)``;
* force: ``v2 = [F1_d'] + k_f (F1_d - z4)`` with ``k_f = -p_f``; the
  bracketed planner feedforward is optional.

It runs sampled: ``u`` is computed at the sample instant and held over the
period.  ``z3`` (the acceleration) and ``z4 = F1`` come from the model and the
controller's own ``tau``; nothing of the plant's internals is used.

With an estimator (``estimator:`` in the settings; ``docs/estimation.md``)
two things change, both through the base class
(:class:`~mpc_push.controllers.base.Controller`):

* **State.**  ``x = [x_o, v_o, tau1, tau2]`` takes ``x_o``, ``v_o`` from the
  estimate (filtered, predicted across the measurement delay, bridged across
  missing samples) instead of the raw measurement; with ``force_feedback:
  measured`` the fed-back ``F1`` is the estimate's (the filtered measured
  force, predicted to now).  The law itself is unchanged: ``z = T* x``.
* **Mass.**  With identification on, the identified ``m_o`` replaces the
  believed one in ``T*`` (hence ``z3``, ``z4``), ``K``, ``beta`` (the closed
  forms of :mod:`mpc_push.core.model`) and the planner's ``m_o`` (eq. 21), and
  the estimator's filter adopts it too.  Not every step: only when the
  estimate has moved from the mass in use by more than 2 % of it and by more
  than two of its standard deviations, at most every 50 ms
  (:meth:`~mpc_push.controllers.base.Controller.mass_to_adopt`), so the law
  does not chase the identification noise.  Why: with a wrong mass, eq. 21
  plans ``F1_d`` for the wrong inertial force and ``z4`` (``F1`` from the
  model) is wrong by ``m1 dm a / m``, so the grip error carries the
  ``|dm| |x_o''|`` term of the section 3.3 bound; the right mass removes it.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mpc_push.controllers.base import Array, Controller, Measurement
from mpc_push.core.model import Params
from mpc_push.core.planner import plan_F1
from mpc_push.core.task import Task
from mpc_push.estimation.settings import EstimatorSettings

NegativeFloat = Annotated[float, Field(lt=0.0, allow_inf_nan=False)]


class PaperSettings(BaseModel):
    """Settings of the paper's controller (YAML: ``type: paper``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    type: Literal["paper"] = "paper"
    planner: Literal["desired", "actual"] = Field(
        "desired",
        description="eq. 21 with the reference ('desired') or the model-state ('actual') acceleration",
    )
    motion_poles: tuple[NegativeFloat, NegativeFloat, NegativeFloat] = Field(
        (-20.0, -20.0, -20.0), description="closed-loop poles of the motion loop [1/s], real, < 0"
    )
    force_pole: NegativeFloat = Field(-50.0, description="closed-loop pole of the force loop [1/s], < 0")
    feedforward: bool = Field(True, description="feed the planner's dF1_d/dt forward in the force loop")
    delay_compensation: int = Field(
        0,
        ge=0,
        le=1000,
        description="known measurement delay the controller predicts across with its own model "
        "and commands [control periods]; 0 = none",
    )
    force_feedback: Literal["model", "measured"] = Field(
        "model",
        description="z4 = F1 from the model (C2 x) or from a measured contact force "
        "(needs sensors.force_noise)",
    )
    estimator: EstimatorSettings | None = Field(
        None,
        description="act on a Kalman estimate (state, delay, identified mass) instead of the raw "
        "measurement; null = the raw measurement (docs/estimation.md)",
    )


def motion_gains(poles: tuple[float, float, float]) -> tuple[float, float, float]:
    """``(k0, k1, k2)`` of ``s^3 + k2 s^2 + k1 s + k0 = prod (s - p_i)``."""
    coeffs = np.real(np.poly(np.asarray(poles, dtype=float)))  # [1, k2, k1, k0]
    return float(coeffs[3]), float(coeffs[2]), float(coeffs[1])


class PaperController(Controller):
    """Decoupling + pole placement + force planner (eq. 15-21)."""

    type = "paper"

    def __init__(self, params: Params, task: Task, dt: float, settings: PaperSettings | None = None) -> None:
        super().__init__(params, task, dt)
        self.settings = settings or PaperSettings()
        self._k0, self._k1, self._k2 = motion_gains(self.settings.motion_poles)
        self._kf = -self.settings.force_pole
        self.set_delay_compensation(self.settings.delay_compensation)

    def law(self, t: float, x: Array, measurement: Measurement) -> tuple[Array, dict[str, float]]:
        """Evaluate the control law (eq. 15-21) at time ``t`` for the model state ``x``.

        It reads only the controller's constants (model in use, gains, task,
        settings) and changes nothing; ``tau`` is taken from ``x``.  So another controller
        may evaluate it for any state, e.g. one it predicted (the MPC's
        fallback does).  :meth:`step` applies it to the measured state.

        Parameters
        ----------
        t : float
            Time [s]: the reference and ``F_I_d`` are taken there.
        x : ndarray, shape (4,)
            Model state ``[x_o, v_o, tau1, tau2]``.
        measurement : Measurement
            Only its ``F1`` is used, with ``force_feedback: measured`` (when finite).

        Returns
        -------
        u : ndarray, shape (2,)
            The actuator force rates [N/s].
        info : dict
            ``F1_d`` (the planner's force [N]), ``F_I_d`` [N], and the
            decoupled inputs ``v1`` [m/s^3], ``v2`` [N/s].
        """
        s = self.settings
        mo = self.model_in_use.mo
        z1, z2, z3, z4 = (self._T @ x).tolist()
        xd, vd, ad, jd = self.task.reference_at(t)
        FId, dFId = self.task.force_reference_at(t)

        v1 = jd + self._k2 * (ad - z3) + self._k1 * (vd - z2) + self._k0 * (xd - z1)
        if s.planner == "desired":
            plan = plan_F1(ad, jd, FId, dFId, mo, self.dt)
        else:  # the acceleration the model state implies, and its commanded rate v1
            plan = plan_F1(z3, v1, FId, dFId, mo, self.dt)
        F1 = z4
        if s.force_feedback == "measured" and math.isfinite(measurement.F1):
            F1 = measurement.F1
        v2 = (plan.dF1_d if s.feedforward else 0.0) + self._kf * (plan.F1_d - F1)
        u = self._K @ x + self._beta @ np.array([v1, v2])
        return u, {"F1_d": plan.F1_d, "F_I_d": FId, "v1": v1, "v2": v2}

    def _compute(self, t: float, x: Array, measurement: Measurement) -> tuple[Array, dict[str, float]]:
        mo = self.mass_to_adopt(t)  # None without an estimator that identifies the mass
        if mo is not None:
            self.adopt_mass(t, mo)
        return self.law(t, x, measurement)
