"""Settings of the estimator: the YAML ``estimator:`` block, validated.

Pure pydantic: reading a scenario imports this module, never scipy.  The
filter that uses them is :mod:`mpc_push.estimation.estimator` (the Kalman
filter, the mass identifier and the model-trust monitor); the equations and
the tuning guide are in ``docs/estimation.md``.

Units are SI; relative quantities say so and name what they are relative to.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from mpc_push.core.validated import NOISE_MAX, QUANTITY_MAX, QUANTITY_MIN

PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
NoiseStd = Annotated[float, Field(ge=0.0, le=NOISE_MAX, allow_inf_nan=False)]
"""A noise level in ``[0, 1e3]`` (:data:`~mpc_push.core.validated.NOISE_MAX`: the filter squares
and inverts it next to the model's entries)."""
Fraction = Annotated[float, Field(ge=QUANTITY_MIN, le=QUANTITY_MAX, allow_inf_nan=False)]
"""A multiple of the model's ``m_o`` in ``[1e-6, 1e6]``: the mass it gives is a mass the model
can divide by (:data:`~mpc_push.core.validated.QUANTITY_MIN`, ``QUANTITY_MAX``)."""


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class NoiseLevels(_Frozen):
    """Standard deviations of the measurement noise the estimator assumes.

    ``force`` is ``None`` when the robot has no force sensors: measured
    contact forces are then ignored even if a measurement carries them.
    """

    position: NoiseStd = Field(description="std of the object position measurement [m], 0 .. 1e3")
    velocity: NoiseStd = Field(description="std of the object velocity measurement [m/s], 0 .. 1e3")
    force: NoiseStd | None = Field(
        None, description="std of each contact force measurement [N], 0 .. 1e3; null = no force sensors"
    )


class IdentificationSettings(_Frozen):
    """Online identification of the object mass ``m_o`` and a constant external force ``f``.

    A Kalman filter on ``theta = [m_o, f]`` (random-walk parameters) fed by
    the filtered total equation ``H[m_o a - f] = H[tau1 + tau2 - b v - c x - (m1 + m2) a]``
    and, with force sensors, the object's ``H[m_o a - f] = H[F1 + F2]`` too,
    ``H(s) = lambda^2 / (s + lambda)^2`` (``mpc_push.estimation.identification``,
    ``docs/estimation.md``).  Mass quantities are fractions of the model's
    ``m_o`` (the settings do not know the model).
    """

    enabled: bool = Field(True, description="identify m_o and f online")
    bandwidth: PositiveFloat = Field(
        20.0, description="lambda of the regressor filter lambda^2/(s + lambda)^2 [rad/s]"
    )
    mass_prior_std: PositiveFloat = Field(
        0.5, le=NOISE_MAX, description="prior std of m_o [fraction of the model's m_o], > 0, at most 1e3"
    )
    force_prior_std: PositiveFloat = Field(
        10.0, le=QUANTITY_MAX, description="prior std of the constant external force f [N], > 0, at most 1e6"
    )
    mass_drift: NoiseStd = Field(
        0.01,
        description="random-walk intensity of m_o [fraction of the model's m_o per sqrt(s)], 0 .. 1e3; "
        "0 = a constant mass (no re-adaptation)",
    )
    force_drift: NoiseStd = Field(
        0.1, description="random-walk intensity of f [N/sqrt(s)], 0 .. 1e3; 0 = a constant force"
    )
    mass_range: tuple[Fraction, Fraction] = Field(
        (0.1, 10.0),
        description="the estimate of m_o is kept in [lo, hi] [fractions of the model's m_o, 1e-6 .. 1e6]",
    )
    palms: bool = Field(
        False,
        description="identify the palms' damping and stiffness too: their totals b1 + b2 and c1 + c2 "
        "from positions and velocities, palm 1's own with force sensors (docs/estimation.md); "
        "false = the palms are taken as the model's, exactly",
    )
    palm_prior_std: PositiveFloat = Field(
        1.0,
        le=NOISE_MAX,
        description="prior std of the palms' damping and stiffness [fraction of the model's value; "
        "1 N s/m or 1 N/m where it is 0], > 0, at most 1e3",
    )
    palm_drift: NoiseStd = Field(
        0.01,
        description="random-walk intensity of the palms' damping and stiffness [fraction of the "
        "model's value per sqrt(s)], 0 .. 1e3",
    )
    contact_gate: float = Field(
        0.0,
        allow_inf_nan=False,
        description="a sample is used only while min(F1, -F2) > this [N] (measured forces if "
        "the robot has force sensors, else the filter's estimate)",
    )

    @model_validator(mode="after")
    def _check_range(self) -> IdentificationSettings:
        lo, hi = self.mass_range
        if not lo < 1.0 < hi:
            raise ValueError(
                f"mass_range: expected lo < 1 < hi (fractions of the model's m_o), got {lo}, {hi}"
            )
        return self


class MonitorSettings(_Frozen):
    """Model-trust monitor: chi-square test on open-loop prediction residuals.

    Every ``horizon`` seconds the filter's estimate of ``horizon`` ago is
    predicted open loop with the commands issued and compared with the
    measurement, normalised by its predicted covariance; the sum over the last
    ``window`` seconds is chi-square on the right model and the alarm
    threshold is its ``1 - false_alarm`` quantile (``mpc_push.estimation.monitor``).
    """

    horizon: PositiveFloat = Field(0.2, description="open-loop prediction horizon of one residual [s]")
    window: PositiveFloat = Field(1.0, description="residuals summed over this long [s], >= horizon")
    false_alarm: float = Field(
        1e-4,
        gt=0.0,
        lt=0.5,
        allow_inf_nan=False,
        description="probability that one evaluation (every horizon) exceeds the threshold on the "
        "right model",
    )

    @model_validator(mode="after")
    def _check_window(self) -> MonitorSettings:
        if self.window < self.horizon:
            raise ValueError(f"window: must be >= horizon ({self.horizon} s), got {self.window}")
        return self


class EstimatorSettings(_Frozen):
    """The estimator (YAML ``estimator:``): Kalman filter + identification + monitor.

    ``noise`` and ``delay`` left ``null`` are taken from the scenario's
    ``sensors`` block (what the robot is known to have); set them to tell the
    estimator something else (e.g. a deliberately wrong noise level).
    """

    type: Literal["kalman"] = "kalman"
    gain: Literal["steady", "covariance"] = Field(
        "steady",
        description="'steady': the constant gain of the filter Riccati equation (DARE), computed once; "
        "'covariance': the time-varying gain of the covariance recursion",
    )
    noise: NoiseLevels | None = Field(
        None, description="measurement noise assumed; null = the scenario's sensors block"
    )
    delay: int | None = Field(
        None,
        ge=0,
        le=1000,
        description="measurement delay carried forward [control periods]; null = the scenario's",
    )
    process_force: NoiseStd = Field(
        0.05,
        description="intensity of a white unmodelled force on the moving bodies [N sqrt(s)], 0 .. 1e3",
    )
    disturbance: bool = Field(True, description="estimate a force on the object as a random-walk state")
    disturbance_drift: PositiveFloat = Field(
        0.5,
        ge=QUANTITY_MIN,
        le=NOISE_MAX,
        description="random-walk intensity of the disturbance force [N/sqrt(s)], 1e-6 .. 1e3 "
        "(the filter's steady gain needs some drift: measured, 1e-16 has no Riccati solution)",
    )
    disturbance_initial_std: PositiveFloat = Field(
        10.0, le=QUANTITY_MAX, description="prior std of the disturbance force at reset [N], > 0, at most 1e6"
    )
    identification: IdentificationSettings = Field(default_factory=IdentificationSettings)
    monitor: MonitorSettings = Field(default_factory=MonitorSettings)
