"""External forces on the object, as mean forces per control period.

Each disturbance is a frozen, validated value object
(:class:`~mpc_push.core.validated.Validated`); a scenario's ``disturbances``
list holds these same classes, chosen by ``type``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated, Literal, Union

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from mpc_push.core.numbers import periods
from mpc_push.core.validated import Finite, NonNegative, PositiveQuantity, Quantity, Validated, Wording
from mpc_push.errors import ParameterError


class Impulse(Validated):
    """An impulse ``impulse`` [N s] on the object along +x at ``time`` [s].

    It goes whole to the control period that contains ``time`` (a time on the
    grid starts its period), as the constant force ``impulse / dt`` over it.
    """

    type: Literal["impulse"] = Field("impulse", description="disturbance kind: an impulse")
    time: Annotated[NonNegative, Wording(label="impulse time", unit="s")] = Field(
        description="start of the control period that receives it [s], >= 0"
    )
    impulse: Quantity = Field(description="impulse on the object along +x [N s], at most 1e6 in magnitude")

    def period_means(self, n: int, dt: float, start: int = 0) -> NDArray[np.float64]:
        out = np.zeros(n)
        at = periods(self.time, dt)
        if not math.isfinite(at):  # a time beyond the last float period: never
            return out
        k = math.floor(at) - start
        if 0 <= k < n:
            out[k] = self.impulse / dt
        return out


class StepForce(Validated):
    """A constant force ``force`` [N] on the object along +x from ``time`` [s] on."""

    type: Literal["step"] = Field("step", description="disturbance kind: a step force")
    time: Annotated[NonNegative, Wording(label="step time", unit="s")] = Field(description="onset [s], >= 0")
    force: Annotated[Quantity, Wording(label="step force")] = Field(
        description="force on the object along +x [N], at most 1e6 in magnitude"
    )

    def period_means(self, n: int, dt: float, start: int = 0) -> NDArray[np.float64]:
        # the share of period k = [k dt, (k+1) dt] after the onset, exactly
        share = np.clip(np.arange(start + 1, start + n + 1) - periods(self.time, dt), 0.0, 1.0)
        return self.force * share


class SineForce(Validated):
    """``amplitude sin(2 pi frequency t + phase)`` [N] on the object along +x."""

    type: Literal["sine"] = Field("sine", description="disturbance kind: a sine force")
    amplitude: Annotated[Quantity, Wording(label="sine amplitude")] = Field(
        description="force amplitude along +x [N], at most 1e6 in magnitude"
    )
    frequency: Annotated[PositiveQuantity, Wording(label="sine frequency", unit="Hz")] = Field(
        description="frequency [Hz], > 0, at most 1e6"
    )
    phase: Annotated[Finite, Wording(label="sine phase")] = Field(0.0, description="phase [rad]")

    def period_means(self, n: int, dt: float, start: int = 0) -> NDArray[np.float64]:
        # (1/dt) int_{t_k}^{t_k+dt} A sin(w t + phi) dt
        #   = A sin(w (t_k + dt/2) + phi) sin(w dt/2) / (w dt/2)   (no cancellation)
        w = 2.0 * math.pi * self.frequency
        half = 0.5 * w * dt
        # sin(h)/h -> 1 as h -> 0; below 1e-8 the series 1 - h^2/6 is 1 in float64 (and a
        # frequency of 5e-324 Hz would make h exactly 0)
        shape = math.sin(half) / half if half > 1e-8 else 1.0
        mid = (np.arange(start, start + n) + 0.5) * dt
        return self.amplitude * shape * np.sin(w * mid + self.phase)


Disturbance = Annotated[Union[Impulse, StepForce, SineForce], Field(discriminator="type")]  # noqa: UP007
"""An external force on the object, chosen by ``type`` (impulse | step | sine); several are summed."""


def mean_external_force(
    disturbances: Sequence[Disturbance], n: int, dt: float, start: int = 0
) -> NDArray[np.float64]:
    """Mean external force on the object over each control period ``[k dt, (k+1) dt]`` [N],
    ``k = start .. start + n - 1`` (the same numbers for a period whatever the ``start``, so a
    run can take them a chunk at a time).

    Exact for steps whose onset lies inside a period and for sines (through
    their integral); an impulse ``J`` goes whole to its period as ``J / dt``.
    The plant then holds each mean over its period, so the impulse the object
    receives per period is exact.
    """
    total = np.zeros(n)
    for d in disturbances:
        if not isinstance(d, (Impulse, StepForce, SineForce)):
            raise ParameterError(f"disturbances: expected Impulse, StepForce or SineForce, got {d!r}")
        total += d.period_means(n, dt, start)
    return total
