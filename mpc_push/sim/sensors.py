"""Sensors: what the robot measures of the plant, with seeded Gaussian noise."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from mpc_push.controllers.base import Measurement
from mpc_push.errors import ParameterError
from mpc_push.plants.base import Observation


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the measurement noise (SI units).

    ``force`` is ``None`` when the robot has no force sensors (the measured
    contact forces are then ``nan``).
    """

    position: float = 0.0
    velocity: float = 0.0
    force: float | None = None

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "force"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0.0):
                raise ParameterError(f"sensors.{name}_noise: must be finite and >= 0, got {value!r}")


#: Perfect sensors for position and velocity, no force sensors.
NO_NOISE = SensorNoise()


def measure(obs: Observation, draw: Sequence[float], has_force: bool) -> Measurement:
    if has_force:
        return Measurement(obs.x_o + draw[0], obs.v_o + draw[1], obs.F1 + draw[2], obs.F2 + draw[3])
    return Measurement(obs.x_o + draw[0], obs.v_o + draw[1])
