"""Settings of the adaptive MPC: the YAML ``adaptive:`` block of ``type: mpc``, validated.

Pure pydantic: reading a scenario imports this module, never the solver.
Every feature is opt-in and the defaults change nothing: with
``adaptive: {}`` (or no block) the MPC is the one of
:mod:`mpc_push.controllers.mpc.problem`, bit for bit.  What each key does, the
derivations and the update rules are in :mod:`mpc_push.controllers.mpc.adaptive`.

The features that use the estimate (``mass``, ``robust``, ``disturbance``)
need the controller to act through an estimator (``estimator:`` in the
controller's settings); ``mass`` and ``robust`` need its identification on.
``force_objective`` works with or without one.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


class AdaptiveSettings(BaseModel):
    """What the MPC takes from the estimate, and how it tracks ``F1`` (YAML: ``adaptive:``).

    Every key, with its default::

        adaptive:
          mass: false              # identified m_o in the prediction (in-place QP update)
          mass_update_fraction: 0.02   # adopt when |m_hat - m_used| > this m_used ...
          mass_update_stds: 2.0        # ... and > this mo_std, at most every 50 ms
          robust: false            # push/grip rows for m_o in [m_hat -+ k mo_std]
          robust_stds: 3.0         # k
          robust_min: 0.02         # [fraction of the m_o in use] smallest half-width
          robust_max: 3.0          # [fraction] largest half-width on the heavy side
          lightest: 0.1            # [fraction] the light case never goes below this mass
          robust_grip: 1.0         # the ends keep F_min + this (F_I_d - F_min); 0 = contact alone
          alarm_widening: 2.0      # half-widths times this while the model-trust monitor alarms
          split_stds: 2.0          # with palm identification: grip rows keep this many stds of the palm split
          disturbance: off         # off | filter | identified: a constant force in the prediction
          force_objective: plan    # plan | least_squeeze
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    mass: bool = Field(
        False,
        description="use the identified object mass in the prediction, the force rows and the "
        "reference (the QP's matrices are updated in place); needs an estimator with identification",
    )
    mass_update_fraction: NonNegativeFloat = Field(
        0.02,
        description="adopt the identified mass once it differs from the one in use by more than this "
        "fraction of it ... [-]",
    )
    mass_update_stds: NonNegativeFloat = Field(
        2.0,
        description="... and by more than this many of its standard deviations (at most every 50 ms) [-]",
    )
    robust: bool = Field(
        False,
        description="write the push-only and grip rows for the masses m_hat - k mo_std and "
        "m_hat + k mo_std (clipped, see robust_min/robust_max/lightest), narrowing as the "
        "identification converges; needs an estimator with identification",
    )
    robust_stds: PositiveFloat = Field(3.0, description="k: half-width of the mass interval in mo_std [-]")
    robust_min: NonNegativeFloat = Field(
        0.02, description="smallest half-width of the mass interval [fraction of the m_o in use]"
    )
    robust_max: PositiveFloat = Field(
        3.0,
        le=1e3,
        description="largest half-width on the heavy side [fraction of the m_o in use], > 0, at most 1e3 "
        "(the heavy end is a mass the QP's rows divide by)",
    )
    lightest: float = Field(
        0.1,
        ge=1e-6,
        lt=1.0,
        allow_inf_nan=False,
        description="the light end of the mass interval is at least this [fraction of the m_o in use], "
        "1e-6 .. < 1 (the light end is a mass the QP's rows divide by)",
    )
    robust_grip: float = Field(
        1.0,
        ge=0.0,
        le=1.0,
        allow_inf_nan=False,
        description="the fraction of the grip margin F_I_d - F_min the interval's two ends keep: "
        "1 = F_I >= F_I_d at every mass of the interval; 0 = contact alone (F1, -F2 >= F_min, hard) "
        "at the ends and the grip at the estimate [-]",
    )
    alarm_widening: float = Field(
        2.0,
        ge=1.0,
        allow_inf_nan=False,
        description="while the estimator's model-trust monitor alarms, the half-widths are multiplied "
        "by this (then clipped) [-]",
    )
    split_stds: float = Field(
        2.0,
        ge=0.0,
        le=100.0,
        allow_inf_nan=False,
        description="with robust and the estimator's palm identification: the grip rows keep "
        "split_stds x (std of palm 1's damping |v| + std of its stiffness |x|) to spare, the part of "
        "the palms a robot without force sensors cannot identify (0 = none) [-]",
    )
    disturbance: Literal["off", "filter", "identified"] = Field(
        "off",
        description="a force on the object held constant over the horizon, in the prediction, the -F2 "
        "rows and the F1 target (offset-free tracking): 'filter' = the Kalman filter's disturbance "
        "state, 'identified' = the identified constant external force; 'off' = none",
    )
    force_objective: Literal["plan", "least_squeeze"] = Field(
        "plan",
        description="'plan': track eq. 21 on the reference acceleration (the default MPC); "
        "'least_squeeze': track the smallest F1 that meets every grip row at the previous plan's "
        "predicted acceleration (eq. 21 on the predicted acceleration)",
    )

    @model_validator(mode="after")
    def _check_widths(self) -> AdaptiveSettings:
        if self.robust_min > self.robust_max:
            raise ValueError(f"robust_min ({self.robust_min}) must not exceed robust_max ({self.robust_max})")
        return self

    @property
    def uses_estimate(self) -> bool:
        """Whether any feature reads the estimate (the controller then needs an estimator)."""
        return self.mass or self.robust or self.disturbance != "off"

    @property
    def enabled(self) -> bool:
        """Whether anything differs from the default MPC."""
        return self.uses_estimate or self.force_objective != "plan"


def adaptive_settings(settings: object) -> AdaptiveSettings:
    """The ``adaptive`` block of an MPC's settings (the defaults if the settings have none)."""
    found = getattr(settings, "adaptive", None)
    return found if isinstance(found, AdaptiveSettings) else AdaptiveSettings()
