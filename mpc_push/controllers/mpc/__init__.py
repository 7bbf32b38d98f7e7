"""The MPC: settings (pure pydantic), the OSQP controller and its cvxpy reference.

Importing this package does not import a solver: ``MpcSettings`` and its parts
come from :mod:`.settings`; ``MpcController`` (OSQP) and the cvxpy reference
are imported when first asked for.
"""

from __future__ import annotations

from typing import Any

from mpc_push.controllers.mpc.settings import MpcConstraints, MpcSettings, MpcSolverSettings, MpcWeights

__all__ = ["MpcConstraints", "MpcController", "MpcSettings", "MpcSolverSettings", "MpcWeights"]


def __getattr__(name: str) -> Any:
    if name == "MpcController":
        from mpc_push.controllers.mpc.controller import MpcController

        return MpcController
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
