"""The task: a reference motion of the object and a desired interaction force."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, field_validator

from mpc_push.core.trajectories import Reference, SineTrajectory, Trajectory
from mpc_push.core.validated import LocatedError, NonNegative, PositiveQuantity, Validated, Wording

Force = Annotated[PositiveQuantity, Wording(unit="N")]
"""A desired interaction force [N]: > 0, at most 1e6 (:data:`~mpc_push.core.validated.QUANTITY_MAX`)."""


class Task(Validated):
    """What the palms must do: follow ``trajectory`` while squeezing with ``F_I_d``.

    A frozen, validated value object (a scenario's ``task`` section is one):
    a bad argument raises :class:`~mpc_push.errors.ParameterError`.

    Parameters
    ----------
    trajectory : SineTrajectory | MinJerkTrajectory
        Desired object motion (default: the paper's sine).
    interaction_force : float
        Desired interaction force ``F_I_d`` [N], > 0, at most 1e6.
    schedule : sequence of (t, F) pairs, optional
        Piecewise-linear ``F_I_d(t)`` [s, N], ``t >= 0`` strictly increasing,
        ``0 < F <= 1e6``; held constant outside its span.  Empty means the constant
        ``interaction_force``.
    """

    trajectory: Trajectory = Field(
        default_factory=SineTrajectory,
        description="reference motion of the object (type: sine | min_jerk)",
    )
    interaction_force: Force = Field(
        5.0, description="desired interaction (grip) force F_I_d [N], > 0, at most 1e6 (a meganewton)"
    )
    schedule: tuple[tuple[NonNegative, Force], ...] = Field(
        (),
        description="piecewise-linear F_I_d(t) as [t, F] pairs [s, N], t >= 0 strictly "
        "increasing, 0 < F <= 1e6; held outside its span; empty = constant interaction_force",
    )

    @field_validator("schedule")
    @classmethod
    def _increasing(cls, schedule: tuple[tuple[float, float], ...]) -> tuple[tuple[float, float], ...]:
        for i in range(1, len(schedule)):
            if not schedule[i][0] > schedule[i - 1][0]:
                raise LocatedError(
                    (i, 0),
                    f"times must be strictly increasing, got {schedule[i][0]!r} s "
                    f"after {schedule[i - 1][0]!r} s",
                )
        return schedule

    def reference(self, t: ArrayLike) -> Reference:
        return self.trajectory.sample(t)

    def reference_at(self, t: float) -> tuple[float, float, float, float]:
        """``(x_d, v_d, a_d, j_d)`` at one time as floats (fast path for controllers)."""
        return self.trajectory.sample_at(t)

    def force_reference_at(self, t: float) -> tuple[float, float]:
        """``(F_I_d, dF_I_d/dt)`` at one time as floats (fast path for controllers)."""
        if not self.schedule:
            return self.interaction_force, 0.0
        F, dF = self.force_reference(t)
        return float(F), float(dF)

    def force_reference(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(F_I_d(t), dF_I_d/dt(t))`` [N, N/s], vectorised over ``t``."""
        t = np.asarray(t, dtype=float)
        if not self.schedule:
            return np.full_like(t, self.interaction_force), np.zeros_like(t)
        ts = np.array([p[0] for p in self.schedule])
        fs = np.array([p[1] for p in self.schedule])
        F = np.interp(t, ts, fs)
        if len(ts) == 1:
            return F, np.zeros_like(t)
        slopes = np.diff(fs) / np.diff(ts)
        idx = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2)
        dF = np.where((t >= ts[0]) & (t < ts[-1]), slopes[idx], 0.0)
        return F, dF

    @property
    def scale(self) -> float:
        """Amplitude of the motion [m] (relative position errors are against it)."""
        return self.trajectory.scale
