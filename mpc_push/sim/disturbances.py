"""External forces on the object, as mean forces per control period."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mpc_push.core.numbers import finite_number, periods
from mpc_push.errors import ParameterError


@dataclass(frozen=True)
class Impulse:
    """An impulse ``impulse`` [N s] on the object along +x at ``time`` [s].

    It goes whole to the control period that contains ``time`` (a time on the
    grid starts its period), as the constant force ``impulse / dt`` over it.
    """

    time: float
    impulse: float

    def __post_init__(self) -> None:
        if finite_number(self.time, "impulse time") < 0.0:
            raise ParameterError(f"impulse time: must be >= 0 s, got {self.time!r}")
        finite_number(self.impulse, "impulse")

    def period_means(self, n: int, dt: float) -> NDArray[np.float64]:
        out = np.zeros(n)
        k = math.floor(periods(self.time, dt))
        if k < n:
            out[k] = self.impulse / dt
        return out


@dataclass(frozen=True)
class StepForce:
    """A constant force ``force`` [N] on the object along +x from ``time`` [s] on."""

    time: float
    force: float

    def __post_init__(self) -> None:
        if finite_number(self.time, "step time") < 0.0:
            raise ParameterError(f"step time: must be >= 0 s, got {self.time!r}")
        finite_number(self.force, "step force")

    def period_means(self, n: int, dt: float) -> NDArray[np.float64]:
        # the share of period k = [k dt, (k+1) dt] after the onset, exactly
        share = np.clip(np.arange(1, n + 1) - periods(self.time, dt), 0.0, 1.0)
        return self.force * share


@dataclass(frozen=True)
class SineForce:
    """``amplitude sin(2 pi frequency t + phase)`` [N] on the object along +x."""

    amplitude: float
    frequency: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        finite_number(self.amplitude, "sine amplitude")
        if finite_number(self.frequency, "sine frequency") <= 0.0:
            raise ParameterError(f"sine frequency: must be > 0 Hz, got {self.frequency!r}")
        finite_number(self.phase, "sine phase")

    def period_means(self, n: int, dt: float) -> NDArray[np.float64]:
        # (1/dt) int_{t_k}^{t_k+dt} A sin(w t + phi) dt
        #   = A sin(w (t_k + dt/2) + phi) sin(w dt/2) / (w dt/2)   (no cancellation)
        w = 2.0 * math.pi * self.frequency
        half = 0.5 * w * dt
        mid = (np.arange(n) + 0.5) * dt
        return self.amplitude * (math.sin(half) / half) * np.sin(w * mid + self.phase)


Disturbance = Impulse | StepForce | SineForce
"""An external force on the object; several are summed."""


def mean_external_force(disturbances: Sequence[Disturbance], n: int, dt: float) -> NDArray[np.float64]:
    """Mean external force on the object over each control period ``[k dt, (k+1) dt]`` [N].

    Exact for steps whose onset lies inside a period and for sines (through
    their integral); an impulse ``J`` goes whole to its period as ``J / dt``.
    The plant then holds each mean over its period, so the impulse the object
    receives per period is exact.
    """
    total = np.zeros(n)
    for d in disturbances:
        if not isinstance(d, (Impulse, StepForce, SineForce)):
            raise ParameterError(f"disturbances: expected Impulse, StepForce or SineForce, got {d!r}")
        total += d.period_means(n, dt)
    return total
