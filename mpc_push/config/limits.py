"""Pre-flight limits: what a scenario would cost, checked before any work.

A scenario that validates can still ask for more than a machine has: a
``duration`` of ``2e4`` s at 1 kHz is 2e7 control steps, a rigid
``plant.timestep`` of ``1e-12`` s is 1e9 plant steps per millisecond, an MPC
``horizon`` of 5000 builds a QP whose set-up alone outgrows the memory.  Each
scenario is checked against three limits when it is loaded (so ``validate``,
``run``, ``compare`` and every run of a ``sweep`` apply the same rules), and
a scenario over one is refused with one line naming the key and the
estimate::

    x.yaml:3 duration: 2e+07 control steps (2e+04 s / 0.001 s; its log 5.28 GB on disk), more than
    the limit of 1000000 (MPC_PUSH_MAX_STEPS)

The limits and what they bound (defaults far above the shipped configs,
which have at most 8000 control steps, 40,000 plant steps and a horizon of 20):

``MPC_PUSH_MAX_STEPS`` (1,000,000)
    Control steps ``duration / control.timestep``: 1000 s at 1 kHz.  The
    loop's memory does not grow with them (:mod:`mpc_push.sim.log` streams
    the log to an unnamed temporary file), but the log on disk, the
    ``trajectory.csv`` and the metrics do: one row per step.
``MPC_PUSH_MAX_PLANT_STEPS`` (100,000,000)
    Plant integration steps ``duration / plant.timestep``: the run's time.
``MPC_PUSH_MAX_QP_VARIABLES`` (3500)
    An MPC's decision variables, ``7 N`` for horizon ``N``
    (:class:`mpc_push.controllers.mpc.layout.DecisionLayout`): a horizon of
    at most 500.  Building the QP grows with ``N^2``.

An estimator's model-trust monitor (``estimator.monitor``) counts against
``MPC_PUSH_MAX_STEPS`` too: its set-up takes one matrix product per control
step of its ``horizon``, and it keeps one residual per ``horizon`` of its
``window`` (:mod:`mpc_push.estimation.monitor`).

Each environment variable takes a positive integer; a bad one is a
:class:`~mpc_push.errors.ConfigError` naming it.  Raise a limit for one
command with e.g. ``MPC_PUSH_MAX_STEPS=5000000 mpc-push run long.yaml``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

from mpc_push.core.validated import LocatedError
from mpc_push.errors import ConfigError
from mpc_push.sim.log import COLUMNS

if TYPE_CHECKING:
    from mpc_push.config.scenario import Scenario

__all__ = ["ENVIRONMENT", "QP_VARIABLES_PER_STEP", "SEED_MAX", "Limits", "check_limits", "qp_variables"]

SEED_MAX = 2**63 - 1
"""Largest seed (a scenario's ``seed``, a sweep's ``seeds`` and ``seed``): a signed 64-bit
integer, as a sweep's run table (``array('q')``, :mod:`mpc_push.experiments.sweep_definition`)
and its SQLite store (:mod:`mpc_push.experiments.store`) hold it."""

#: Decision variables of the MPC's QP per predicted step: 4 state errors, 2 input
#: errors, 1 grip slack (``DecisionLayout.n = 7 N``; ``tests/test_resources.py`` checks it).
QP_VARIABLES_PER_STEP = 7

#: The environment variable of each limit.
ENVIRONMENT: dict[str, str] = {
    "max_steps": "MPC_PUSH_MAX_STEPS",
    "max_plant_steps": "MPC_PUSH_MAX_PLANT_STEPS",
    "max_qp_variables": "MPC_PUSH_MAX_QP_VARIABLES",
}


@dataclass(frozen=True)
class Limits:
    """The most a scenario may ask for; :meth:`from_env` reads the environment's overrides."""

    max_steps: int = 1_000_000
    max_plant_steps: int = 100_000_000
    max_qp_variables: int = 3_500

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> Limits:
        """The defaults with each ``MPC_PUSH_MAX_*`` variable that is set applied.

        Raises
        ------
        ConfigError
            A variable that is not a positive integer (named, with its value).
        """
        env = os.environ if environ is None else environ
        values: dict[str, int] = {}
        for f in fields(cls):
            var = ENVIRONMENT[f.name]
            text = env.get(var)
            if text is None or text.strip() == "":
                continue
            try:
                value = int(text.strip().replace("_", ""))
            except ValueError:
                value = 0
            if value < 1:
                raise ConfigError(
                    f"expected a positive integer, got {text[:40]!r}", source=f"environment variable {var}"
                )
            values[f.name] = value
        return cls(**values)


def qp_variables(horizon: int) -> int:
    """Decision variables of the MPC's QP for ``horizon`` predicted steps."""
    return QP_VARIABLES_PER_STEP * horizon


def _bytes(n: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


def check_limits(scenario: Scenario, limits: Limits | None = None) -> None:
    """Refuse a scenario whose control steps, plant steps or QP size exceed ``limits``.

    Arithmetic on the validated numbers only: nothing is built or allocated.

    Parameters
    ----------
    limits
        ``None`` = :meth:`Limits.from_env`.

    Raises
    ------
    LocatedError
        At ``duration``, ``plant.timestep`` or ``controllers.<name>.horizon``,
        with the estimate and the limit's environment variable.
    """
    lim = Limits.from_env() if limits is None else limits
    dt = scenario.control.timestep
    steps = scenario.duration / dt
    if steps > lim.max_steps:
        log = steps * len(COLUMNS) * 8
        raise LocatedError(
            ("duration",),
            f"{steps:.4g} control steps ({scenario.duration:.4g} s / {dt!r} s; its log {_bytes(log)} "
            f"on disk), more than the limit of {lim.max_steps} ({ENVIRONMENT['max_steps']})",
        )
    plant_steps = scenario.duration / scenario.plant.timestep
    if plant_steps > lim.max_plant_steps:
        raise LocatedError(
            ("plant", "timestep"),
            f"{scenario.plant.timestep!r} s gives {plant_steps:.4g} plant steps over the "
            f"{scenario.duration:.4g} s run ({dt / scenario.plant.timestep:.4g} per control step), "
            f"more than the limit of {lim.max_plant_steps} ({ENVIRONMENT['max_plant_steps']})",
        )
    for name, settings in scenario.controllers.items():
        _check_monitor(name, getattr(settings, "estimator", None), dt, lim)
        horizon = getattr(settings, "horizon", None)
        if isinstance(horizon, int) and qp_variables(horizon) > lim.max_qp_variables:
            most = lim.max_qp_variables // QP_VARIABLES_PER_STEP
            raise LocatedError(
                ("controllers", name, "horizon"),
                f"{horizon} gives a QP of {qp_variables(horizon)} variables, more than the limit of "
                f"{lim.max_qp_variables} (a horizon of at most {most}; {ENVIRONMENT['max_qp_variables']})",
            )


def _check_monitor(name: str, estimator: object, dt: float, lim: Limits) -> None:
    """The model-trust monitor's set-up (``horizon / dt`` steps), memory (``window / horizon`` residuals)."""
    monitor = getattr(estimator, "monitor", None)
    if monitor is None:
        return
    path = ("controllers", name, "estimator", "monitor")
    steps = monitor.horizon / dt
    if steps > lim.max_steps:
        raise LocatedError(
            (*path, "horizon"),
            f"{monitor.horizon!r} s is {steps:.4g} control steps of open-loop prediction per residual "
            f"(dt = {dt!r} s), more than the limit of {lim.max_steps} ({ENVIRONMENT['max_steps']})",
        )
    blocks = monitor.window / monitor.horizon
    if blocks > lim.max_steps:
        raise LocatedError(
            (*path, "window"),
            f"{monitor.window!r} s keeps {blocks:.4g} residuals of {monitor.horizon!r} s, more than the "
            f"limit of {lim.max_steps} ({ENVIRONMENT['max_steps']})",
        )
