"""Reference motions of the object with derivatives up to jerk, in closed form.

Each trajectory is a frozen, validated pydantic model (so a scenario file can
hold it directly) with one verb, :meth:`sample`, that works on scalars and on
arrays of times and returns a :class:`Reference`.
"""

# No ``from __future__ import annotations`` here: Reference's generated ``__new__`` carries the
# field annotations but not this module's names, so as strings they would not resolve (the API
# reference, tests/test_api_docs.py, reads its signature from there).

import math
from collections.abc import Callable
from functools import partial
from typing import Annotated, Literal, NamedTuple, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field

from mpc_push.core.validated import QUANTITY_MAX, QUANTITY_MIN

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
Length = Annotated[float, Field(ge=-QUANTITY_MAX, le=QUANTITY_MAX, allow_inf_nan=False)]
"""A position [m] of magnitude at most 1e6 (:data:`~mpc_push.core.validated.QUANTITY_MAX`)."""


class Reference(NamedTuple):
    """Desired position [m], velocity [m/s], acceleration [m/s^2], jerk [m/s^3]."""

    x: NDArray[np.float64]
    v: NDArray[np.float64]
    a: NDArray[np.float64]
    j: NDArray[np.float64]


#: ``t -> (x_d, v_d, a_d, j_d)`` as floats (:meth:`SineTrajectory.sampler`).
Sampler = Callable[[float], tuple[float, float, float, float]]


class _Strict(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", strict=False)


class SineTrajectory(_Strict):
    """``x_d(t) = offset + amplitude * sin(2 pi frequency t + phase)`` (eq. 23)."""

    type: Literal["sine"] = "sine"
    amplitude: Length = Field(1.0, description="m, at most 1e6 in magnitude")
    frequency: FiniteFloat = Field(
        0.5,
        ge=0.0,
        le=QUANTITY_MAX,
        description="Hz (not rad/s), 0 .. 1e6 (the reference's jerk grows as frequency^3)",
    )
    phase: FiniteFloat = Field(0.0, description="rad")
    offset: Length = Field(0.0, description="m, at most 1e6 in magnitude")

    def sample(self, t: ArrayLike) -> Reference:
        t = np.asarray(t, dtype=float)
        w = 2.0 * math.pi * self.frequency
        s = np.sin(w * t + self.phase)
        c = np.cos(w * t + self.phase)
        A = self.amplitude
        return Reference(self.offset + A * s, A * w * c, -A * w * w * s, -A * w**3 * c)

    def sample_at(self, t: float) -> tuple[float, float, float, float]:
        """:meth:`sample` at one time, as plain floats (the controllers' fast path)."""
        return self.sampler()(t)

    def sampler(self) -> Sampler:
        """:meth:`sample_at` as a function with the constants taken once (for many samples).

        The same floats as :meth:`sample`: its products are evaluated left to
        right, so their constant heads (``A w``, ``-A w w``, ``-A w^3``) can be
        taken first.  The trajectory is frozen, so the function stays right.
        """
        w = 2.0 * math.pi * self.frequency
        A = self.amplitude
        return partial(_sine_at, w, self.phase, self.offset, A, A * w, -A * w * w, -A * w**3)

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
    start: Length = Field(0.0, description="m, at most 1e6 in magnitude")
    goal: Length = Field(0.5, description="m, at most 1e6 in magnitude")
    duration: FiniteFloat = Field(
        1.0,
        ge=QUANTITY_MIN,
        le=QUANTITY_MAX,
        description="s, 1e-6 .. 1e6 (the jerk is (goal - start) / duration^3 times a polynomial)",
    )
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
        return self.sampler()(t)

    def sampler(self) -> Sampler:
        """:meth:`sample_at` as a function with the constants (``d / T``, ``d / T^2``, ``d / T^3``)
        taken once, for many samples; the trajectory is frozen, so the function stays right."""
        T = self.duration
        d = self.goal - self.start
        return partial(_min_jerk_at, T, self.t_start, self.start, d, d / T, d / T**2, d / T**3)

    @property
    def scale(self) -> float:
        return abs(self.goal - self.start)


def _sine_at(
    w: float, phase: float, offset: float, A: float, Aw: float, mAww: float, mAw3: float, t: float
) -> tuple[float, float, float, float]:
    """:meth:`SineTrajectory.sample_at` with its constants given (:meth:`SineTrajectory.sampler`)."""
    s = math.sin(w * t + phase)
    c = math.cos(w * t + phase)
    return offset + A * s, Aw * c, mAww * s, mAw3 * c


def _min_jerk_at(
    T: float, t_start: float, start: float, d: float, dT: float, dT2: float, dT3: float, t: float
) -> tuple[float, float, float, float]:
    """:meth:`MinJerkTrajectory.sample_at` with its constants given (:meth:`MinJerkTrajectory.sampler`)."""
    tau = t - t_start
    s = min(max(tau / T, 0.0), 1.0)
    x = start + d * (10 * s**3 - 15 * s**4 + 6 * s**5)
    v = dT * (30 * s**2 - 60 * s**3 + 30 * s**4)
    a = dT2 * (60 * s - 180 * s**2 + 120 * s**3)
    j = dT3 * (60 - 360 * s + 360 * s**2) if 0.0 < tau < T else 0.0
    return x, v, a, j


Trajectory = Annotated[Union[SineTrajectory, MinJerkTrajectory], Field(discriminator="type")]  # noqa: UP007
