"""A controller in your own loop: the example of docs/library.md, made runnable.

The controller sees only measurements and its own actuator state; here the
"robot" is the rigid truth plant (three bodies with unilateral contacts, so a
palm really can separate). Replace ``plant.observe`` / ``plant.advance`` by your
sensors and actuators.

    python examples/own_loop.py                         # the paper's controller
    python examples/own_loop.py --controller mpc        # the OSQP MPC
    python examples/own_loop.py --position-error 0.1    # start 0.1 m off the reference
"""

from __future__ import annotations

import argparse

import numpy as np

from mpc_push import Params
from mpc_push.controllers import (
    Controller,
    Measurement,
    MpcController,
    MpcSettings,
    PaperController,
    PaperSettings,
)
from mpc_push.core.model import interaction_force, rest_actuator_forces
from mpc_push.core.task import Task
from mpc_push.core.trajectories import SineTrajectory
from mpc_push.plants.rigid import RigidPlant


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", choices=["paper", "mpc"], default="paper")
    ap.add_argument("--duration", type=float, default=1.0, help="seconds (default 1.0)")
    ap.add_argument("--position-error", type=float, default=0.0, help="initial object offset [m]")
    args = ap.parse_args()

    dt = 1e-3  # control period [s]
    params = Params(m1=1.0, m2=1.0, mo=1.0, b1=1.0, b2=1.0, c1=1.0, c2=1.0)
    task = Task(SineTrajectory(amplitude=1.0, frequency=0.5), interaction_force=5.0)
    ctrl: Controller
    if args.controller == "paper":
        ctrl = PaperController(params, task, dt=dt, settings=PaperSettings(planner="actual"))
    else:
        ctrl = MpcController(params, task, dt=dt, settings=MpcSettings(horizon=20))

    # The paper's start: palms touching the object, zero contact force.
    x_d0, v_d0, _, _ = task.reference_at(0.0)
    x0, v0 = x_d0 + args.position_error, v_d0
    tau = rest_actuator_forces(x0, v0, params)
    plant = RigidPlant(params, timestep=1e-4)
    obs = plant.reset(0.0, x0, v0, tau)
    ctrl.reset(0.0, Measurement(x_o=obs.x_o, v_o=obs.v_o), tau0=tau)

    steps = round(args.duration / dt)
    settled = 0.05  # s: the force loop's time constant is 20 ms; the start has F1 = F2 = 0
    min_F1, max_F2, max_pull, separated = np.inf, -np.inf, 0.0, 0.0
    for k in range(steps):
        t = k * dt
        obs = plant.observe(tau)  # your sensors: object position and velocity
        cmd = ctrl.step(t, Measurement(x_o=obs.x_o, v_o=obs.v_o))
        report = plant.advance(cmd.tau, cmd.u, dt)  # your actuators: tau ramps at rate u over the period
        tau = cmd.tau + cmd.u * dt
        max_pull = max(max_pull, cmd.info["pull_demand"])  # the pull the controller's model predicts
        separated += report.separated_time
        if t >= settled:
            min_F1, max_F2 = min(min_F1, report.min_F1), max(max_F2, report.max_F2)

    obs = plant.observe(tau)
    t_end = steps * dt
    print(f"controller: {args.controller}, {steps} steps of {dt * 1e3:g} ms")
    print(f"final |e_x|: {abs(task.reference_at(t_end)[0] - obs.x_o):.3e} m")
    print(f"final F_I: {interaction_force(obs.F1, obs.F2):.3f} N (desired {task.interaction_force:g} N)")
    print(f"min F1 after {settled:g} s: {min_F1:.3f} N (push-only: >= 0)")
    print(f"max F2 after {settled:g} s: {max_F2:.3f} N (push-only: <= 0)")
    print(f"max pull demand: {max_pull:.3f} N")
    print(f"separated: {separated:.3f} s")


if __name__ == "__main__":
    main()
