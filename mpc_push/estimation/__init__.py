"""State estimation and online identification: what a controller may know of the plant, from measurements.

``EstimatorSettings`` (and its parts) are pure pydantic and import no solver;
the filter classes import scipy and load on first use.
"""

from __future__ import annotations

from typing import Any

from mpc_push.estimation.settings import (
    EstimatorSettings,
    IdentificationSettings,
    MonitorSettings,
    NoiseLevels,
)

__all__ = [
    "ESTIMATE_COLUMNS",
    "ContactKalmanFilter",
    "Estimate",
    "Estimator",
    "EstimatorSettings",
    "IdentificationSettings",
    "MassIdentifier",
    "MonitorSettings",
    "NoiseLevels",
    "ResidualMonitor",
    "time_within",
]

_LAZY = {
    "ESTIMATE_COLUMNS": "mpc_push.estimation.estimator",
    "Estimate": "mpc_push.estimation.estimator",
    "Estimator": "mpc_push.estimation.estimator",
    "time_within": "mpc_push.estimation.estimator",
    "ContactKalmanFilter": "mpc_push.estimation.kalman",
    "MassIdentifier": "mpc_push.estimation.identification",
    "ResidualMonitor": "mpc_push.estimation.monitor",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)
