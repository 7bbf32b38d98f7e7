"""The closed loop: sensors, actuators, disturbances, the stepper and its driver, and the log."""

from mpc_push.sim.disturbances import Disturbance, Impulse, SineForce, StepForce, mean_external_force
from mpc_push.sim.log import COLUMNS, RunLog
from mpc_push.sim.loop import (
    ClosedLoop,
    CommandError,
    LoopObservation,
    LoopStateError,
    StepInfo,
    Truth,
    simulate,
)
from mpc_push.sim.sensors import SensorNoise

__all__ = [
    "COLUMNS",
    "ClosedLoop",
    "CommandError",
    "LoopObservation",
    "LoopStateError",
    "StepInfo",
    "Truth",
    "Disturbance",
    "Impulse",
    "RunLog",
    "SensorNoise",
    "SineForce",
    "StepForce",
    "mean_external_force",
    "simulate",
]
