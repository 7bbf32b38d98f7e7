"""The task: a reference motion of the object and a desired interaction force."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_push.core.trajectories import MinJerkTrajectory, Reference, SineTrajectory


@dataclass(frozen=True)
class Task:
    """What the palms must do: follow ``trajectory`` while squeezing with ``F_I_d``.

    Parameters
    ----------
    trajectory : SineTrajectory | MinJerkTrajectory
        Desired object motion.
    interaction_force : float
        Desired interaction force ``F_I_d`` [N], > 0.
    schedule : tuple of (t, F) pairs, optional
        Piecewise-linear ``F_I_d(t)`` [s, N]; held constant outside its span.
        Empty means the constant ``interaction_force``.
    """

    trajectory: SineTrajectory | MinJerkTrajectory
    interaction_force: float
    schedule: tuple[tuple[float, float], ...] = ()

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
