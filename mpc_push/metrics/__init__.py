"""Numbers from a logged run, and the registry that says what each one is.

:mod:`mpc_push.metrics.registry` (labels, units, directions, definitions,
tolerances; imported eagerly, it is light) and
:mod:`mpc_push.metrics.compute` (the computation; loaded on first use of one
of its names, so reading the registry does not import the simulator).
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from mpc_push.metrics.registry import (
    CONTROLLER_METRICS,
    METRICS,
    REPORT_TABLE,
    RUN_SUMMARY,
    SWEEP_DEFAULT,
    Better,
    MetricPattern,
    MetricSpec,
    RunMetrics,
    Tolerance,
    UnregisteredMetricError,
    golden_mismatches,
    is_registered,
    spec,
    success_metrics,
    timing_pattern,
)

if TYPE_CHECKING:
    from mpc_push.metrics.compute import (
        compute_metrics,
        error_bound_excess,
        role_swaps,
        settling_time,
        slip_metrics,
    )

_COMPUTE = ("compute_metrics", "error_bound_excess", "role_swaps", "settling_time", "slip_metrics")

__all__ = [
    "CONTROLLER_METRICS",
    "METRICS",
    "REPORT_TABLE",
    "RUN_SUMMARY",
    "SWEEP_DEFAULT",
    "Better",
    "MetricPattern",
    "MetricSpec",
    "RunMetrics",
    "Tolerance",
    "UnregisteredMetricError",
    "compute_metrics",
    "error_bound_excess",
    "golden_mismatches",
    "is_registered",
    "role_swaps",
    "settling_time",
    "slip_metrics",
    "spec",
    "success_metrics",
    "timing_pattern",
]


def __getattr__(name: str) -> Any:
    if name in _COMPUTE:
        return getattr(import_module("mpc_push.metrics.compute"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
