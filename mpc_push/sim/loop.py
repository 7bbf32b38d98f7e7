"""The closed loop: sample, measure, command, integrate, log.

One log row per control step ``t_k = k dt``.  At each step the simulator

1. reads the plant's :class:`~mpc_push.plants.base.Observation` with the
   actuators at their applied force and the external force of the period,
2. turns it into a :class:`~mpc_push.controllers.base.Measurement` (object
   position and velocity, plus contact forces if the robot has force sensors,
   each with seeded Gaussian noise drawn up front, so every controller of a
   scenario sees the same noise sequence); with a measurement delay of ``d``
   control periods the controller is handed the measurement of step
   ``k - d`` (the initial one before that),
3. asks the controller for a command and integrates the plant over the
   period with ``tau`` ramping at the held rate ``u`` -- clipped to the
   actuator limit, if there is one -- and the period's mean external force.

The controller never sees the plant, the disturbances or the saturation: its
``tau`` is its own integrator state (eq. 7).  Rows hold SI units.

A controller with an estimator (:attr:`~mpc_push.controllers.base.Controller.estimator`)
adds the estimate it acted on at each step to the log, as the columns
:data:`~mpc_push.estimation.estimator.ESTIMATE_COLUMNS` after
:data:`~mpc_push.sim.log.COLUMNS`; the log of a controller without one has
exactly :data:`~mpc_push.sim.log.COLUMNS`.

Faults: a non-finite value (observation, command, plant state) or any other
:class:`~mpc_push.errors.SimulationError` ends the run at that step;
:attr:`RunLog.failure` names the step and time, the rows logged so far stay,
and no exception leaves :func:`simulate`.
"""

from __future__ import annotations

import math
import operator
import time
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from mpc_push.controllers.base import Controller
from mpc_push.core import model
from mpc_push.core.numbers import finite_number, whole_steps
from mpc_push.core.task import Task
from mpc_push.errors import ParameterError, SimulationError
from mpc_push.plants.base import Plant, accepts_external_force
from mpc_push.sim.actuators import clip_pair, ramp
from mpc_push.sim.disturbances import Disturbance, mean_external_force
from mpc_push.sim.log import COLUMNS, RunLog
from mpc_push.sim.sensors import NO_NOISE, SensorNoise, measure


def simulate(
    plant: Plant,
    controller: Controller,
    task: Task,
    *,
    duration: float,
    dt: float,
    x0: float,
    v0: float,
    tau0: NDArray[np.float64],
    noise: SensorNoise = NO_NOISE,
    rng: np.random.Generator | None = None,
    disturbances: Sequence[Disturbance] = (),
    delay_steps: int = 0,
    actuator_limit: float | None = None,
) -> RunLog:
    """Run the closed loop for ``duration`` seconds at control period ``dt``.

    Parameters
    ----------
    plant, controller
        Built and not yet reset; both are reset here.
    task
        Reference motion and desired interaction force (for the log).
    x0, v0 : float
        Initial object position [m] and velocity [m/s]; both palms touch it.
    tau0 : array, shape (2,)
        Initial actuator forces [N].
    noise, rng
        Measurement noise and the generator it is drawn from (seeded by the
        caller; ``None`` means a generator seeded with 0).  All draws are made
        up front, one row per step, so the sequence does not depend on the
        controller.
    disturbances : sequence of Impulse, StepForce, SineForce
        External forces on the object, summed.  Each control period the plant
        gets their mean over the period, constant (see
        :func:`mean_external_force`).  The plant must accept ``f_ext``
        (:func:`~mpc_push.plants.base.accepts_external_force`); without
        disturbances it is never passed.
    delay_steps : int
        Measurement delay ``d`` in control periods: the controller at step
        ``k`` is handed the measurement taken at step ``k - d``, before that
        the initial one.
    actuator_limit : float or None
        ``|tau_i| <= actuator_limit`` [N] in the plant; ``None`` = no limit.
        Over a period the plant applies the ramp from ``clip(tau_k)`` to
        ``clip(tau_k + u_k dt)``: exact unless the limit is crossed inside the
        period, where it is the secant of the clipped ramp.  The controller is
        not told; its ``tau`` is its own integrator state.

    Returns
    -------
    RunLog
        If a non-finite value appears (or the plant or controller raises a
        :class:`~mpc_push.errors.SimulationError`), the run ends at that step
        with ``failure`` naming the step and time; the rows logged so far
        remain.
    """
    steps = whole_steps(duration, dt)
    if steps is None:
        raise ParameterError(f"duration {duration!r} s is not a whole number of control periods {dt!r} s")
    n = steps
    if isinstance(delay_steps, bool) or not isinstance(delay_steps, (int, np.integer)) or delay_steps < 0:
        raise ParameterError(f"delay_steps: expected an integer >= 0, got {delay_steps!r}")
    limit: float | None = None
    if actuator_limit is not None:
        limit = finite_number(actuator_limit, "actuator_limit")
        if limit <= 0.0:
            raise ParameterError(f"actuator_limit: must be > 0 N, got {actuator_limit!r}")
    disturbances = tuple(disturbances)
    f_mean = mean_external_force(disturbances, n, dt)
    external = bool(disturbances)
    if external and not accepts_external_force(plant):
        raise ParameterError(
            f"the {getattr(plant, 'type', type(plant).__name__)} plant does not take external "
            "forces (f_ext): it cannot run a scenario with disturbances"
        )
    rng = rng if rng is not None else np.random.default_rng(0)
    # Drawn up front: the same sequence whatever the controller does.
    draws = rng.standard_normal((n, 4))
    sigma_F = noise.force if noise.force is not None else 0.0
    draws *= np.array([noise.position, noise.velocity, sigma_F, sigma_F])
    has_force = noise.force is not None

    t_grid = np.arange(n) * dt
    ref = task.reference(t_grid)
    F_I_d, _ = task.force_reference(t_grid)
    cols = {c: np.full(n, np.nan) for c in COLUMNS}
    cols["t"][:] = t_grid
    cols["x_d"][:], cols["v_d"][:], cols["a_d"][:] = ref.x, ref.v, ref.a
    cols["F_I_d"][:] = F_I_d
    cols["f_ext"][:] = f_mean

    tau = np.asarray(tau0, dtype=float).reshape(2).copy()  # the controller's, for the log
    applied = clip_pair(tau[0], tau[1], limit) if limit is not None else tau
    obs = plant.reset(0.0, x0, v0, applied)
    if external:
        obs = plant.observe(applied, f_ext=float(f_mean[0]))
    first = measure(obs, draws[0], has_force)
    controller.reset(0.0, first, tau)
    # The estimate the controller acted on, one row per step (only for a controller with an estimator).
    est_names: tuple[str, ...] = ()
    est_rows = np.empty((0, 0))
    if getattr(controller, "estimator", None) is not None:
        from mpc_push.estimation.estimator import ESTIMATE_COLUMNS  # scipy: only when estimating

        est_names = ESTIMATE_COLUMNS
        est_rows = np.full((n, len(est_names)), np.nan)
        est_of = operator.attrgetter(*(c.removeprefix("est_") for c in est_names))

    # Delay line: slot k % (d + 1) holds the measurement of step k; the slot
    # read at step k, (k + 1) % (d + 1), holds step k - d (or ``first``).
    size = delay_steps + 1
    delayed = [first] * size

    # The loop writes into preallocated columns through local names.
    c_xo, c_vo, c_ao = cols["x_o"], cols["v_o"], cols["a_o"]
    c_xm, c_vm = cols["x_meas"], cols["v_meas"]
    c_F1, c_F2, c_F1d, c_pull = cols["F1"], cols["F2"], cols["F1_d"], cols["pull_demand"]
    c_tau1, c_tau2, c_u1, c_u2 = cols["tau1"], cols["tau2"], cols["u1"], cols["u2"]
    c_ta1, c_ta2 = cols["tau1_applied"], cols["tau2_applied"]
    c_x1, c_x2, c_g1, c_g2 = cols["x1"], cols["x2"], cols["gap1"], cols["gap2"]
    c_sep, c_gap, c_mF1, c_mF2 = (
        cols["separated_time"],
        cols["max_gap_step"],
        cols["min_F1_step"],
        cols["max_F2_step"],
    )
    c_imp, c_zo = cols["impacts"], cols["z_o"]
    times = t_grid.tolist()
    noise_rows = draws.tolist()
    forces = f_mean.tolist()
    observe, advance, step = plant.observe, plant.advance, controller.step
    isfinite, nan = math.isfinite, math.nan

    failure: str | None = None
    drop_time: float | None = None
    start = time.perf_counter()
    rows = 0
    k = 0
    try:
        for k in range(n):
            t = times[k]
            f = forces[k]
            obs = observe(applied, f_ext=f) if external else observe(applied)
            if not isfinite(obs.x_o + obs.v_o + obs.a_o + obs.F1 + obs.F2 + obs.x1 + obs.x2):
                raise SimulationError(f"non-finite plant observation {obs}")
            if k:
                delayed[k % size] = measure(obs, noise_rows[k], has_force)
            meas = delayed[(k + 1) % size]
            c_xo[k], c_vo[k], c_ao[k] = obs.x_o, obs.v_o, obs.a_o
            c_xm[k], c_vm[k] = meas.x_o, meas.v_o
            c_F1[k], c_F2[k] = obs.F1, obs.F2
            c_x1[k], c_x2[k], c_g1[k], c_g2[k] = obs.x1, obs.x2, obs.gap1, obs.gap2
            c_zo[k] = obs.z_o
            c_tau1[k], c_tau2[k] = tau[0], tau[1]
            if limit is not None:
                c_ta1[k], c_ta2[k] = applied
            rows = k + 1

            cmd = step(t, meas)
            if est_names:
                e = controller.estimate
                if e is not None:
                    est_rows[k] = est_of(e)
            u = cmd.u
            if limit is None:
                rep = advance(cmd.tau, u, dt, f_ext=f) if external else advance(cmd.tau, u, dt)
                tau = applied = cmd.tau + u * dt
            else:
                tau = cmd.tau + u * dt
                if not isfinite(tau[0] + tau[1]):
                    raise SimulationError(f"non-finite actuator force {tau.tolist()}")
                s1, r1, e1 = ramp(cmd.tau[0], u[0], tau[0], limit, dt)
                s2, r2, e2 = ramp(cmd.tau[1], u[1], tau[1], limit, dt)
                applied = (e1, e2)
                if external:
                    rep = advance((s1, s2), (r1, r2), dt, f_ext=f)
                else:
                    rep = advance((s1, s2), (r1, r2), dt)
            c_u1[k], c_u2[k] = u[0], u[1]
            info = cmd.info
            c_F1d[k] = info.get("F1_d", nan)
            c_pull[k] = info.get("pull_demand", nan)
            c_sep[k], c_gap[k] = rep.separated_time, rep.max_gap
            c_mF1[k], c_mF2[k], c_imp[k] = rep.min_F1, rep.max_F2, rep.impacts
            if rep.dropped:
                drop_time = t + dt
                break
    except SimulationError as exc:
        failure = f"step {k}, t = {k * dt:.9g} s: {exc}"
    wall = time.perf_counter() - start
    if limit is None:
        cols["tau1_applied"][:rows] = cols["tau1"][:rows]
        cols["tau2_applied"][:rows] = cols["tau2"][:rows]
    for i, name in enumerate(est_names):
        cols[name] = np.ascontiguousarray(est_rows[:, i])
    if rows < n:
        cols = {c: v[:rows] for c, v in cols.items()}
    cols["F_I"][:] = model.interaction_force(cols["F1"], cols["F2"])
    return RunLog(cols, dt, controller.metrics(), wall, failure, drop_time)
