"""Controllers behind one interface (:class:`~mpc_push.controllers.base.Controller`).

``paper`` (the paper's decoupling law and force planner) and ``mpc`` (OSQP).
The MPC's solver is imported only when ``MpcController`` is first used.
"""

from __future__ import annotations

from typing import Any

from mpc_push.controllers.base import Command, Controller, Measurement
from mpc_push.controllers.mpc.settings import MpcSettings
from mpc_push.controllers.paper import PaperController, PaperSettings

__all__ = [
    "Command",
    "Controller",
    "Measurement",
    "MpcController",
    "MpcSettings",
    "PaperController",
    "PaperSettings",
]


def __getattr__(name: str) -> Any:
    if name == "MpcController":
        from mpc_push.controllers.mpc.controller import MpcController

        return MpcController
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
