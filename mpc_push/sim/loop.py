"""The closed loop: sample, measure, command, integrate, log.

One log row per control step ``t_k = k dt``.  At each step the simulator

1. reads the plant's :class:`~mpc_push.plants.base.Observation` with the
   actuators at their applied force and the external force of the period,
2. turns it into a :class:`~mpc_push.controllers.base.Measurement` (object
   position and velocity, plus contact forces if the robot has force sensors,
   each with seeded Gaussian noise drawn in step order, four numbers per
   step whatever the controller does, so every controller of a scenario sees
   the same noise sequence); with a measurement delay of ``d``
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

Faults: a non-finite value (observation, command, plant state), any other
:class:`~mpc_push.errors.SimulationError`, or a step whose arithmetic fails
(``LinAlgError``, ``ArithmeticError``) ends the run at that step;
:attr:`RunLog.failure` names the step and time, the rows logged so far stay,
and no exception leaves :func:`simulate`.

Divergence: with :class:`DivergenceBounds`, a step whose logged state is beyond
them (``|x_o - x_d|`` or a palm-object gap beyond ``position``; ``|F1|``,
``|F2|`` or the controller's ``|tau_i|`` beyond ``force``) ends the run the same
way, after that step's observation is logged (its command columns stay NaN):
:attr:`RunLog.failure` reads ``diverged: <what> = <value> > <bound> at t = <t> s
(step <k>)`` (it starts with :data:`DIVERGED`).  A diverged state takes the
numbers to overflow within seconds; stopping at the bound keeps the log's
numbers those of the run's first departure, not of its arithmetic's limits.
"""

from __future__ import annotations

import math
import operator
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mpc_push.controllers.base import Controller
from mpc_push.core import model
from mpc_push.core.numbers import finite_number, whole_steps
from mpc_push.core.task import Task
from mpc_push.errors import ParameterError, SimulationError
from mpc_push.plants.base import Observation, Plant, accepts_external_force
from mpc_push.sim.actuators import clip_pair, ramp
from mpc_push.sim.disturbances import Disturbance, mean_external_force
from mpc_push.sim.log import CHUNK_STEPS, COLUMNS, LogFile, RunLog
from mpc_push.sim.sensors import NO_NOISE, SensorNoise, measure

#: The failure text of a run stopped on a state beyond its :class:`DivergenceBounds` starts with this.
DIVERGED = "diverged: "


@dataclass(frozen=True)
class DivergenceBounds:
    """Bounds on the logged state beyond which the closed loop has diverged and stops.

    Attributes
    ----------
    position : float
        Bound [m] on ``|x_o - x_d|`` and on each palm-object gap (``gap1``, ``gap2``).
    force : float
        Bound [N] on ``|F1|``, ``|F2|`` and the controller's ``|tau1|``, ``|tau2|``.
    """

    position: float
    force: float

    def __post_init__(self) -> None:
        for name in ("position", "force"):
            value = finite_number(getattr(self, name), name)
            if value <= 0.0:
                raise ParameterError(f"{name}: must be > 0, got {value!r}")
            object.__setattr__(self, name, value)


def _diverged(what: str, value: float, bound: float, unit: str, k: int, t: float) -> str:
    """The failure text of a step beyond its bound (see the module docstring)."""
    return f"{DIVERGED}{what} = {value:.4g} {unit} > {bound:.4g} {unit} at t = {t:.9g} s (step {k})"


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
    bounds: DivergenceBounds | None = None,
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
        caller; ``None`` means a generator seeded with 0).  Four draws per
        step, made a chunk of steps ahead of the loop, so the sequence does not
        depend on the controller (and equals one draw of every row up front).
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
        remain.  Its columns are read-only memory maps of the log file the
        loop wrote a chunk at a time (:class:`~mpc_push.sim.log.LogFile`).
    """
    if bounds is not None and not isinstance(bounds, DivergenceBounds):
        raise ParameterError(f"bounds: expected DivergenceBounds or None, got {type(bounds).__name__}")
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
    mean_external_force(disturbances, 1, dt)  # checks each disturbance before any work
    external = bool(disturbances)
    if external and not accepts_external_force(plant):
        raise ParameterError(
            f"the {getattr(plant, 'type', type(plant).__name__)} plant does not take external "
            "forces (f_ext): it cannot run a scenario with disturbances"
        )
    nan = math.nan
    rng = rng if rng is not None else np.random.default_rng(0)
    # Drawn a chunk at a time in step order: the same sequence whatever the controller does
    # (and the same numbers as one draw of every row up front).
    scale = np.array([noise.position, noise.velocity, noise.force or 0.0, noise.force or 0.0])
    has_force = noise.force is not None

    # The estimate the controller acted on (only for a controller with an estimator).
    est_names: tuple[str, ...] = ()
    if getattr(controller, "estimator", None) is not None:
        from mpc_push.estimation.estimator import ESTIMATE_COLUMNS  # scipy: only when estimating

        est_names = ESTIMATE_COLUMNS
        est_of = operator.attrgetter(*(c.removeprefix("est_") for c in est_names))
    names = COLUMNS + est_names
    index = {c: i for i, c in enumerate(names)}
    chunk = min(n, CHUNK_STEPS)
    buf = np.full((len(names), chunk), nan)  # one row per column, one column per step of the chunk
    est_block = slice(len(COLUMNS), len(names))
    log_file = LogFile(names, n)

    def fill(k0: int) -> int:
        """Start the chunk at step ``k0``: NaN rows, then what is known before the loop runs."""
        m = min(chunk, n - k0)
        buf.fill(nan)
        t_grid = np.arange(k0, k0 + m) * dt
        ref = task.reference(t_grid)
        buf[index["t"], :m] = t_grid
        buf[index["x_d"], :m], buf[index["v_d"], :m], buf[index["a_d"], :m] = ref.x, ref.v, ref.a
        buf[index["F_I_d"], :m] = task.force_reference(t_grid)[0]
        buf[index["f_ext"], :m] = mean_external_force(disturbances, m, dt, k0)
        draws = rng.standard_normal((m, 4))
        draws *= scale
        chunk_noise[:] = draws.tolist()
        return m

    def flush(k0: int, m: int) -> None:
        """Write the chunk's first ``m`` rows, with the columns derived from the others."""
        if limit is None:
            buf[index["tau1_applied"], :m] = buf[index["tau1"], :m]
            buf[index["tau2_applied"], :m] = buf[index["tau2"], :m]
        buf[index["F_I"], :m] = model.interaction_force(buf[index["F1"], :m], buf[index["F2"], :m])
        log_file.write(k0, buf[:, :m])

    # From here on the log file is open: any error closes it.  Every float operation runs
    # under np.errstate(all='ignore'): a value that overflows ends the run at the finiteness
    # checks below (a failure naming the step), not in numpy's warnings on the terminal.
    try:
        with np.errstate(all="ignore"):
            chunk_noise: list[list[float]] = []
            m = fill(0)
            c_t, c_f = buf[index["t"]], buf[index["f_ext"]]

            # the controller's actuator forces (for the log) and the plant's, as floats
            tau = tuple(np.asarray(tau0, dtype=float).reshape(2).tolist())
            applied = clip_pair(tau[0], tau[1], limit) if limit is not None else tau
            obs = plant.reset(0.0, x0, v0, applied)
            if external:
                obs = plant.observe(applied, f_ext=float(c_f[0]))
            first = measure(obs, chunk_noise[0], has_force)
            controller.reset(0.0, first, tau)

            # Delay line: slot k % (d + 1) holds the measurement of step k; the slot
            # read at step k, (k + 1) % (d + 1), holds step k - d (or ``first``).
            size = delay_steps + 1
            delayed = [first] * size
    except BaseException:
        log_file.close()
        raise

    # The loop writes into the chunk's rows through local names.
    c_xo, c_vo, c_ao = buf[index["x_o"]], buf[index["v_o"]], buf[index["a_o"]]
    c_xm, c_vm = buf[index["x_meas"]], buf[index["v_meas"]]
    c_F1, c_F2 = buf[index["F1"]], buf[index["F2"]]
    c_F1d, c_pull = buf[index["F1_d"]], buf[index["pull_demand"]]
    c_pull_raw = buf[index["pull_demand_unprojected"]]
    c_tau1, c_tau2, c_u1, c_u2 = buf[index["tau1"]], buf[index["tau2"]], buf[index["u1"]], buf[index["u2"]]
    c_ta1, c_ta2 = buf[index["tau1_applied"]], buf[index["tau2_applied"]]
    c_x1, c_x2, c_g1, c_g2 = buf[index["x1"]], buf[index["x2"]], buf[index["gap1"]], buf[index["gap2"]]
    c_sep, c_gap, c_mF1, c_mF2 = (
        buf[index["separated_time"]],
        buf[index["max_gap_step"]],
        buf[index["min_F1_step"]],
        buf[index["max_F2_step"]],
    )
    c_imp, c_zo = buf[index["impacts"]], buf[index["z_o"]]
    observe, advance, step = plant.observe, plant.advance, controller.step
    isfinite = math.isfinite
    # beyond these the run has diverged; inf never trips (and NaN compares False: the
    # finiteness checks name it)
    x_bound = bounds.position if bounds is not None else math.inf
    f_bound = bounds.force if bounds is not None else math.inf
    c_xd = buf[index["x_d"]]

    failure: str | None = None
    drop_time: float | None = None
    start = time.perf_counter()
    rows = 0
    k = 0
    k0 = 0
    with np.errstate(all="ignore"):  # as above
        try:
            while k0 < n:
                if k0:
                    m = fill(k0)
                times = c_t[:m].tolist()
                forces = c_f[:m].tolist()
                desired = c_xd[:m].tolist()
                for j in range(m):
                    k = k0 + j
                    t = times[j]
                    f = forces[j]
                    obs = observe(applied, f_ext=f) if external else observe(applied)
                    if not isfinite(obs.x_o + obs.v_o + obs.a_o + obs.F1 + obs.F2 + obs.x1 + obs.x2):
                        raise SimulationError(f"non-finite plant observation {obs}")
                    if k:
                        delayed[k % size] = measure(obs, chunk_noise[j], has_force)
                    meas = delayed[(k + 1) % size]
                    c_xo[j], c_vo[j], c_ao[j] = obs.x_o, obs.v_o, obs.a_o
                    c_xm[j], c_vm[j] = meas.x_o, meas.v_o
                    c_F1[j], c_F2[j] = obs.F1, obs.F2
                    c_x1[j], c_x2[j], c_g1[j], c_g2[j] = obs.x1, obs.x2, obs.gap1, obs.gap2
                    c_zo[j] = obs.z_o
                    c_tau1[j], c_tau2[j] = tau[0], tau[1]
                    if limit is not None:
                        c_ta1[j], c_ta2[j] = applied
                    rows = k + 1
                    if (
                        abs(obs.x_o - desired[j]) > x_bound
                        or obs.gap1 > x_bound
                        or obs.gap2 > x_bound
                        or abs(obs.F1) > f_bound
                        or abs(obs.F2) > f_bound
                        or abs(tau[0]) > f_bound
                        or abs(tau[1]) > f_bound
                    ):
                        failure = _divergence(obs, desired[j], tau, x_bound, f_bound, k, t)
                        break

                    cmd = step(t, meas)
                    if est_names:
                        e = controller.estimate
                        if e is not None:
                            buf[est_block, j] = est_of(e)
                    u = cmd.u
                    # the period's end in floats: the same numbers as cmd.tau + u * dt, elementwise
                    (k1, k2), (u1, u2) = cmd.tau.tolist(), u.tolist()
                    tau = (k1 + u1 * dt, k2 + u2 * dt)
                    if limit is None:
                        rep = advance(cmd.tau, u, dt, f_ext=f) if external else advance(cmd.tau, u, dt)
                        applied = tau
                    else:
                        if not isfinite(tau[0] + tau[1]):
                            raise SimulationError(f"non-finite actuator force {list(tau)}")
                        s1, r1, e1 = ramp(k1, u1, tau[0], limit, dt)
                        s2, r2, e2 = ramp(k2, u2, tau[1], limit, dt)
                        applied = (e1, e2)
                        if external:
                            rep = advance((s1, s2), (r1, r2), dt, f_ext=f)
                        else:
                            rep = advance((s1, s2), (r1, r2), dt)
                    c_u1[j], c_u2[j] = u1, u2
                    info = cmd.info
                    c_F1d[j] = info.get("F1_d", nan)
                    c_pull[j] = pull = info.get("pull_demand", nan)
                    c_pull_raw[j] = info.get("pull_demand_unprojected", pull)
                    c_sep[j], c_gap[j] = rep.separated_time, rep.max_gap
                    c_mF1[j], c_mF2[j], c_imp[j] = rep.min_F1, rep.max_F2, rep.impacts
                    if rep.dropped:
                        drop_time = t + dt
                        break
                if drop_time is not None or failure is not None:
                    break
                flush(k0, m)
                k0 += m
        except SimulationError as exc:
            failure = f"step {k}, t = {k * dt:.9g} s: {exc}"
        except (np.linalg.LinAlgError, ArithmeticError) as exc:
            # the numbers of a step failed (an estimator's innovation covariance singular, a
            # float overflowing in Python arithmetic): the run ends there, as on a non-finite value
            why = f"{type(exc).__name__}: {exc}"
            failure = f"step {k}, t = {k * dt:.9g} s: the step's arithmetic failed ({why})"
        except BaseException:
            log_file.close()
            raise
        wall = time.perf_counter() - start
        if k0 < rows:  # the run ended inside a chunk: its rows so far
            flush(k0, rows - k0)
        cols = log_file.columns(rows)
        metrics = controller.metrics()
    return RunLog(cols, dt, metrics, wall, failure, drop_time)


def _divergence(
    obs: Observation, x_d: float, tau: tuple[float, float], x_bound: float, f_bound: float, k: int, t: float
) -> str:
    """The failure text naming the first quantity of step ``k`` beyond its bound."""
    checks = (
        ("|x_o - x_d|", abs(obs.x_o - x_d), x_bound, "m"),
        ("gap1", obs.gap1, x_bound, "m"),
        ("gap2", obs.gap2, x_bound, "m"),
        ("|F1|", abs(obs.F1), f_bound, "N"),
        ("|F2|", abs(obs.F2), f_bound, "N"),
        ("|tau1|", abs(tau[0]), f_bound, "N"),
        ("|tau2|", abs(tau[1]), f_bound, "N"),
    )
    what, value, bound, unit = next(c for c in checks if c[1] > c[2])
    return _diverged(what, value, bound, unit, k, t)
