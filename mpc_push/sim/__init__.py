"""The closed loop: sensors, actuators, disturbances, the loop itself and its log."""

from mpc_push.sim.disturbances import Disturbance, Impulse, SineForce, StepForce, mean_external_force
from mpc_push.sim.log import COLUMNS, RunLog
from mpc_push.sim.loop import simulate
from mpc_push.sim.sensors import SensorNoise

__all__ = [
    "COLUMNS",
    "Disturbance",
    "Impulse",
    "RunLog",
    "SensorNoise",
    "SineForce",
    "StepForce",
    "mean_external_force",
    "simulate",
]
