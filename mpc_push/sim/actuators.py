"""Actuators: the force ramp the plant applies under an optional force limit."""

from __future__ import annotations


def ramp(start: float, rate: float, end: float, limit: float, dt: float) -> tuple[float, float, float]:
    """``(start, rate, end)`` of one actuator's applied ramp under ``|tau| <= limit``.

    The commanded ramp itself while both ends are inside the limit (bit for
    bit); otherwise the secant from ``clip(start)`` to ``clip(end)``.
    """
    s = -limit if start < -limit else limit if start > limit else start
    e = -limit if end < -limit else limit if end > limit else end
    if s == start and e == end:
        return start, rate, end
    return s, (e - s) / dt, e


def clip_pair(a: float, b: float, limit: float) -> tuple[float, float]:
    """``(clip(a), clip(b))`` to ``[-limit, limit]``; nan stays nan (the plant rejects it)."""
    return (
        -limit if a < -limit else limit if a > limit else a,
        -limit if b < -limit else limit if b > limit else b,
    )
