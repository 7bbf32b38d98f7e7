"""Every controller type a scenario can name: ``type`` -> (settings model, controller class).

The settings models are imported eagerly (pure pydantic: the schema needs
them); each controller class is imported only when a run builds one, so
reading a scenario never imports a solver.  Adding a controller means adding
one :class:`ControllerType` here.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from pydantic import BaseModel

from mpc_push.controllers.base import Controller
from mpc_push.controllers.mpc.settings import MpcCvxpySettings, MpcSettings
from mpc_push.controllers.paper import PaperSettings


@dataclass(frozen=True)
class ControllerType:
    """One registered controller kind.

    Attributes
    ----------
    name : str
        The YAML ``type`` value.
    settings : type[BaseModel]
        Its frozen, validated settings (a ``type: Literal[name]`` field first).
    module, cls : str
        Where the controller class lives (imported on first use).
    summary : str
        One line for reports and ``--help``: what this controller is.
    """

    name: str
    settings: type[BaseModel]
    module: str
    cls: str
    summary: str

    def controller_class(self) -> type[Controller]:
        found = getattr(importlib.import_module(self.module), self.cls)
        if not (isinstance(found, type) and issubclass(found, Controller)):  # pragma: no cover
            raise TypeError(f"{self.module}.{self.cls} is not a Controller")
        return found


CONTROLLER_TYPES: tuple[ControllerType, ...] = (
    ControllerType(
        "paper",
        PaperSettings,
        "mpc_push.controllers.paper",
        "PaperController",
        "the paper's decoupling state feedback with pole placement and the eq. 21 force planner",
    ),
    ControllerType(
        "mpc",
        MpcSettings,
        "mpc_push.controllers.mpc.controller",
        "MpcController",
        "MPC on the decoupled model, push-only constraints hard; QP by OSQP (or DAQP: solver.backend)",
    ),
    ControllerType(
        "mpc-cvxpy",
        MpcCvxpySettings,
        "mpc_push.controllers.mpc.cvxpy_reference",
        "MpcCvxpyController",
        "the same MPC with its QP written readably in cvxpy (Clarabel): slow, for prototyping QP changes",
    ),
)

BY_NAME: dict[str, ControllerType] = {c.name: c for c in CONTROLLER_TYPES}


def controller_class(type_name: str) -> type[Controller]:
    """The controller class of YAML ``type: type_name``."""
    return BY_NAME[type_name].controller_class()
