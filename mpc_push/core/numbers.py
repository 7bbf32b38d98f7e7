"""Number rules used everywhere: finite scalars and whole numbers of steps.

One definition each, so the scenario validator, the closed loop and the
plants agree on what "a whole number of periods" means.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mpc_push.errors import ParameterError

#: Relative tolerance of "a whole number of steps": ``span / step`` may miss an
#: integer by this much (decimal times such as 0.5 s on a 1 ms grid never divide
#: exactly in binary floating point).
WHOLE_STEPS_RTOL = 1e-9


def periods(span: float, step: float) -> float:
    """``span / step``, snapped to the nearest integer when within :data:`WHOLE_STEPS_RTOL`.

    A ratio beyond the floats (``1e308 / 1e-3``, ``1.0 / 5e-324``) is ``inf``, returned as it is.
    """
    r = span / step
    if not math.isfinite(r):
        return r
    k = round(r)
    return float(k) if abs(r - k) <= WHOLE_STEPS_RTOL * max(1.0, abs(r)) else r


def whole_steps(span: float, step: float) -> int | None:
    """The number of ``step``-long steps in ``span``; ``None`` unless it is a whole number >= 1."""
    if not (step > 0.0 and math.isfinite(step) and math.isfinite(span)):
        return None
    r = periods(span, step)
    return int(r) if math.isfinite(r) and r >= 1.0 and r == int(r) else None


def finite_number(value: Any, name: str) -> float:
    """``value`` as a float; a :class:`ParameterError` naming ``name`` unless it is a finite real number."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ParameterError(f"{name}: must be finite, got {value!r}")
    return float(value)
