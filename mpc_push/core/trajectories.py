"""Reference motions of the object with derivatives up to jerk, in closed form.

Each trajectory is a frozen, validated pydantic model (so a scenario file can
hold it directly) with one verb, :meth:`sample`, that works on scalars and on
arrays of times and returns a :class:`Reference`.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, NamedTuple, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]


class Reference(NamedTuple):
    """Desired position [m], velocity [m/s], acceleration [m/s^2], jerk [m/s^3]."""

    x: NDArray[np.float64]
    v: NDArray[np.float64]
    a: NDArray[np.float64]
    j: NDArray[np.float64]


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", strict=False)


class SineTrajectory(_Strict):
    """``x_d(t) = offset + amplitude * sin(2 pi frequency t + phase)`` (eq. 23)."""

    type: Literal["sine"] = "sine"
    amplitude: FiniteFloat = Field(1.0, description="m")
    frequency: FiniteFloat = Field(0.5, ge=0.0, description="Hz (not rad/s)")
    phase: FiniteFloat = Field(0.0, description="rad")
    offset: FiniteFloat = Field(0.0, description="m")

    def sample(self, t: ArrayLike) -> Reference:
        t = np.asarray(t, dtype=float)
        w = 2.0 * math.pi * self.frequency
        s = np.sin(w * t + self.phase)
        c = np.cos(w * t + self.phase)
        A = self.amplitude
        return Reference(self.offset + A * s, A * w * c, -A * w * w * s, -A * w**3 * c)

    def sample_at(self, t: float) -> tuple[float, float, float, float]:
        """:meth:`sample` at one time, as plain floats (the controllers' fast path)."""
        w = 2.0 * math.pi * self.frequency
        s = math.sin(w * t + self.phase)
        c = math.cos(w * t + self.phase)
        A = self.amplitude
        return self.offset + A * s, A * w * c, -A * w * w * s, -A * w**3 * c

    @property
    def scale(self) -> float:
        """Motion amplitude [m], the yardstick of relative position errors."""
        return abs(self.amplitude)


class MinJerkTrajectory(_Strict):
    """Rest-to-rest minimum-jerk (quintic) move from ``start`` to ``goal``.

    ``x = start + (goal - start) (10 s^3 - 15 s^4 + 6 s^5)``, ``s = (t - t_start)/duration``;
    at rest at ``start`` before ``t_start`` and at ``goal`` after ``t_start + duration``.
    Jerk jumps at both ends (the quintic's acceleration is continuous).
    """

    type: Literal["min_jerk"] = "min_jerk"
    start: FiniteFloat = Field(0.0, description="m")
    goal: FiniteFloat = Field(0.5, description="m")
    duration: FiniteFloat = Field(1.0, gt=0.0, description="s")
    t_start: FiniteFloat = Field(0.0, ge=0.0, description="s")

    def sample(self, t: ArrayLike) -> Reference:
        t = np.asarray(t, dtype=float)
        T = self.duration
        s = np.clip((t - self.t_start) / T, 0.0, 1.0)
        inside = ((t - self.t_start) > 0.0) & ((t - self.t_start) < T)
        d = self.goal - self.start
        x = self.start + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
        v = d / T * (30 * s**2 - 60 * s**3 + 30 * s**4)
        a = d / T**2 * (60 * s - 180 * s**2 + 120 * s**3)
        j = np.where(inside, d / T**3 * (60 - 360 * s + 360 * s**2), 0.0)
        return Reference(x, v, a, j)

    def sample_at(self, t: float) -> tuple[float, float, float, float]:
        """:meth:`sample` at one time, as plain floats (the controllers' fast path)."""
        T = self.duration
        tau = t - self.t_start
        s = min(max(tau / T, 0.0), 1.0)
        d = self.goal - self.start
        x = self.start + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
        v = d / T * (30 * s**2 - 60 * s**3 + 30 * s**4)
        a = d / T**2 * (60 * s - 180 * s**2 + 120 * s**3)
        j = d / T**3 * (60 - 360 * s + 360 * s**2) if 0.0 < tau < T else 0.0
        return x, v, a, j

    @property
    def scale(self) -> float:
        return abs(self.goal - self.start)


Trajectory = Annotated[Union[SineTrajectory, MinJerkTrajectory], Field(discriminator="type")]  # noqa: UP007
