"""Benchmark of the closed loop and the paper controller's step.  A script, not a test.

    python benchmarks/bench_loop.py [--reps 5] [--steps 3000] [--out results/bench]
                                    [--before-tree DIR --before-label "commit abc"]

Two measurements, each in a fresh child process per repetition:

* **paper step**: ``PaperController.step`` on the closed loop ``benchmarks/bench_mpc.py``
  times it on (the in-contact x-model, the paper's initial-error task, dt = 1 ms,
  ``--steps`` steps, nothing else timed inside the step), the median step.  Twice:
  with the measurement handed as numpy scalars (``x[0]``, as ``bench_mpc.py`` does) and as
  floats (what :func:`~mpc_push.sim.simulate` hands a controller).
* **closed loop**: :func:`~mpc_push.experiments.runner.simulate_scenario` of a shipped
  scenario with one of its controllers, on the rigid plant (:data:`CASES`).  Runs with
  nothing timed inside give the loop's wall time per control step; runs of the same case
  with timers accumulate the time spent in ``Controller.step``, ``plant.observe`` and
  ``plant.advance`` (each the fastest of :data:`RUNS` runs: the least preempted).  The
  loop's own cost per step is the untimed wall time minus the controller's; the loop
  body (measuring, logging, the delay line) is the timed run's wall time minus the three
  timed parts, and carries the timers' own cost (six ``perf_counter`` calls per step).
* **stepper**: :class:`~mpc_push.sim.loop.ClosedLoop` of the first case's scenario stepped
  by hand with commands recorded from its controller (no controller, no log in the timed
  loop): what an environment built on the stepper pays per ``step`` besides its policy
  (the fastest of :data:`RUNS` runs).  A package without ``ClosedLoop`` has no row.

``--before-tree DIR`` names a folder holding another ``mpc_push`` package (e.g. a copy of
the package at an earlier commit): its children run interleaved with this checkout's, one
of each per repetition, so both see the same load.  The children run with one BLAS thread
unless the environment says otherwise, as the CLI and the sweep workers do
(``cli/__init__.py``).  Each figure is the median over the repetitions; the load average
is recorded.  Writes ``<out>/loop_bench.json`` and
``<out>/loop_bench.md`` and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: (scenario file, controller): contact throughout; the task's mass-error case (separates 0.15 s
#: of 4 s); the same with the desired planner (separated most of the run); the MPC's loop
CASES = (
    ("configs/paper_nominal.yaml", "paper-desired"),
    ("configs/mass_error_adaptive.yaml", "paper-actual"),
    ("configs/mass_error_adaptive.yaml", "paper-desired"),
    ("configs/paper_nominal.yaml", "mpc"),
)
#: runs of each kind per case and repetition; the fastest counts
RUNS = 3


# -- the child: one repetition of every measurement, in this process --------------------


def paper_step(steps: int, floats: bool) -> float:
    """Median ``PaperController.step`` [us] on ``bench_mpc.py``'s closed loop."""
    import numpy as np

    from mpc_push.controllers.base import Measurement
    from mpc_push.controllers.paper import PaperController
    from mpc_push.core import model
    from mpc_push.core.model import Params
    from mpc_push.core.task import Task
    from mpc_push.core.trajectories import SineTrajectory

    p, dt = Params(), 1e-3
    task = Task(SineTrajectory(amplitude=1.0, frequency=0.5), 5.0)
    Ad, Bd = model.discrete_x_model(p, dt)
    ref = task.reference(0.0)
    x0, v0 = float(ref.x) - 0.1, float(ref.v) - 0.5  # bench_mpc.py's start
    tau0 = model.rest_actuator_forces(x0, v0, p)
    x = np.array([x0, v0, *tau0])
    ctrl = PaperController(p, task, dt)
    ctrl.reset(0.0, Measurement(x0, v0), tau0)
    clock = time.perf_counter
    us = []
    for k in range(steps):
        meas = Measurement(*x[:2].tolist()) if floats else Measurement(x[0], x[1])
        t0 = clock()
        cmd = ctrl.step(k * dt, meas)
        us.append((clock() - t0) * 1e6)
        x = Ad @ x + Bd @ cmd.u
    return statistics.median(us)


def _scenario(path: str, controller: str):
    """The scenario of ``path`` with only ``controller`` (so an older package reads newer files)."""
    import yaml

    from mpc_push.config.scenario import parse_scenario

    doc = yaml.safe_load((ROOT / path).read_text())
    doc["controllers"] = {controller: doc["controllers"][controller]}
    return parse_scenario(yaml.safe_dump(doc, sort_keys=False), source=path)


def loop_case(path: str, controller: str) -> dict[str, float]:
    """Per control step [us]: the loop's wall time and its parts (see the module docstring)."""
    from mpc_push.experiments.runner import build_controller, build_plant, simulate_scenario

    sc = _scenario(path, controller)
    simulate_scenario(sc, build_plant(sc), build_controller(sc, controller))  # warm (imports, maps)
    clock = time.perf_counter

    def timed_run() -> tuple[float, dict[str, float], int]:
        plant, ctrl = build_plant(sc), build_controller(sc, controller)
        spent = {"step": 0.0, "observe": 0.0, "advance": 0.0}

        def timed(obj, name: str, key: str) -> None:
            inner = getattr(obj, name)

            def wrapper(*args, **kwargs):
                t0 = clock()
                r = inner(*args, **kwargs)
                spent[key] += clock() - t0
                return r

            setattr(obj, name, wrapper)

        timed(ctrl, "step", "step")
        timed(plant, "observe", "observe")
        timed(plant, "advance", "advance")
        log = simulate_scenario(sc, plant, ctrl)
        return log.wall_time, spent, len(log)

    # the least disturbed of RUNS runs of each kind (a shared machine preempts the others)
    logs = [simulate_scenario(sc, build_plant(sc), build_controller(sc, controller)) for _ in range(RUNS)]
    steps = len(logs[0])
    wall = min(log.wall_time for log in logs) / steps * 1e6
    timed_wall, spent, _ = min((timed_run() for _ in range(RUNS)), key=lambda r: r[0])
    parts = {k: v / steps * 1e6 for k, v in spent.items()}
    return {
        "steps": steps,
        "wall_per_step": wall,
        "controller_step": parts["step"],
        "loop_overhead": wall - parts["step"],
        "observe": parts["observe"],
        "advance": parts["advance"],
        "loop_body": timed_wall / steps * 1e6 - sum(parts.values()),
    }


def stepper_case(path: str, controller: str) -> float | None:
    """``ClosedLoop.step`` per step [us], replaying a controller's commands (``None``: no stepper)."""
    try:
        from mpc_push.sim import ClosedLoop  # type: ignore[attr-defined]
    except ImportError:
        return None
    from mpc_push.experiments.runner import build_controller, build_plant, initial_state, simulate_scenario

    sc = _scenario(path, controller)
    log = simulate_scenario(sc, build_plant(sc), build_controller(sc, controller))
    commands = list(zip(log.columns["u1"].tolist(), log.columns["u2"].tolist(), strict=True))
    x0, v0, tau0 = initial_state(sc)
    clock = time.perf_counter

    def run() -> float:
        loop = ClosedLoop(
            build_plant(sc), sc.task_object(), duration=sc.duration, dt=sc.control.timestep,
            x0=x0, v0=v0, tau0=tau0, noise=sc.sensors, disturbances=sc.disturbances,
            delay_steps=sc.sensors.delay_steps, actuator_limit=sc.plant.actuator_limit,
            bounds=sc.divergence_bounds(),
        )  # fmt: skip
        loop.reset(sc.seed)
        step = loop.step
        t0 = clock()
        for u in commands:
            step(u)
        return (clock() - t0) / len(commands) * 1e6

    return min(run() for _ in range(RUNS))


def child(steps: int) -> dict:
    import mpc_push

    out = {
        "package": str(Path(mpc_push.__file__).parent),
        "paper_step_numpy_scalars": paper_step(steps, floats=False),
        "paper_step_floats": paper_step(steps, floats=True),
        "loops": {f"{Path(p).stem}/{c}": loop_case(p, c) for p, c in CASES},
    }
    stepper = stepper_case(*CASES[0])
    if stepper is not None:
        out["stepper_step"] = stepper
    return out


# -- the parent: interleaved children, medians, the table --------------------------------


def run_child(tree: Path, steps: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(name, "1")  # one BLAS thread, as the CLI and the sweep workers run
    out = subprocess.run(
        [sys.executable, __file__, "--child", "--steps", str(steps)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    )
    return json.loads(out.stdout)


def medians(reps: list[dict]) -> dict:
    def med(values):
        return statistics.median(values)

    out = {
        "paper_step_numpy_scalars": med([r["paper_step_numpy_scalars"] for r in reps]),
        "paper_step_floats": med([r["paper_step_floats"] for r in reps]),
        "loops": {},
    }
    if all("stepper_step" in r for r in reps):
        out["stepper_step"] = med([r["stepper_step"] for r in reps])
    for case in reps[0]["loops"]:
        out["loops"][case] = {k: med([r["loops"][case][k] for r in reps]) for k in reps[0]["loops"][case]}
    return out


def markdown(doc: dict) -> str:
    env, now, before = doc["environment"], doc["after"], doc.get("before")
    label = doc.get("before_label", "before")
    lines = [
        "# Closed-loop benchmark (benchmarks/bench_loop.py)",
        "",
        f"{env['reps']} repetitions, each a fresh process per package"
        + (", interleaved" if before else "")
        + f"; median over them. {env['cpu_count']} CPUs, load average "
        f"{env['loadavg_before'][0]:.2f} -> {env['loadavg_after'][0]:.2f}; commit {env['git_commit'][:10]}.",
        "",
    ]
    cols = f"| what | {label} µs | now µs | now / {label} |" if before else "| what | µs |"
    lines += [cols, "|---|---:|---:|---:|" if before else "|---|---:|"]

    def row(what: str, key_path: tuple[str, ...]) -> None:
        def get(d):
            for k in key_path:
                d = d[k]
            return d

        n = get(now)
        if before:
            b = get(before)
            lines.append(f"| {what} | {b:.2f} | {n:.2f} | {n / b:.2f} |")
        else:
            lines.append(f"| {what} | {n:.2f} |")

    row(
        "paper controller step, numpy-scalar measurement (bench_mpc.py's loop)", ("paper_step_numpy_scalars",)
    )
    row("paper controller step, float measurement", ("paper_step_floats",))
    for case in now["loops"]:
        row(f"{case}: loop wall time per step", ("loops", case, "wall_per_step"))
        row(f"{case}: of it the controller's step", ("loops", case, "controller_step"))
        row(f"{case}: loop overhead per step (wall - controller)", ("loops", case, "loop_overhead"))
        row(f"{case}: of it plant.observe (timed run)", ("loops", case, "observe"))
        row(f"{case}: of it plant.advance (timed run)", ("loops", case, "advance"))
        row(f"{case}: of it the loop body (timed run, with the timers)", ("loops", case, "loop_body"))
    if "stepper_step" in now:
        what = f"{next(iter(now['loops']))}: ClosedLoop.step alone, the commands replayed"
        if before and "stepper_step" in before:
            row(what, ("stepper_step",))
        else:
            n = now["stepper_step"]
            lines.append(f"| {what} | — | {n:.2f} | — |" if before else f"| {what} | {n:.2f} |")
    return "\n".join(lines) + "\n"


def git_commit() -> str:
    try:
        return subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=False
        ).stdout.strip()
    except OSError:
        return ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=5, help="repetitions (fresh processes) per package")
    ap.add_argument("--steps", type=int, default=3000, help="steps of the paper-step loop")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bench")
    ap.add_argument("--before-tree", type=Path, default=None, help="folder holding another mpc_push package")
    ap.add_argument("--before-label", default="before", help="what --before-tree is (e.g. a commit)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.steps)))
        return 0
    if args.reps < 1 or args.steps < 100:
        ap.error("--reps must be >= 1 and --steps >= 100")
    if args.before_tree is not None and not (args.before_tree / "mpc_push" / "__init__.py").is_file():
        ap.error(f"--before-tree: no mpc_push package in {args.before_tree}")
    load_before = os.getloadavg()
    started = time.perf_counter()
    now_reps, before_reps = [], []
    for _ in range(args.reps):
        if args.before_tree is not None:
            before_reps.append(run_child(args.before_tree, args.steps))
        now_reps.append(run_child(ROOT, args.steps))
    doc = {
        "after": medians(now_reps),
        "environment": {
            "cpu_count": os.cpu_count(),
            "loadavg_before": list(load_before),
            "loadavg_after": list(os.getloadavg()),
            "git_commit": git_commit(),
            "reps": args.reps,
            "steps": args.steps,
            "python": sys.version.split()[0],
            "elapsed_s": time.perf_counter() - started,
        },
        "reps_after": now_reps,
    }
    if before_reps:
        doc["before"] = medians(before_reps)
        doc["before_label"] = args.before_label
        doc["reps_before"] = before_reps
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "loop_bench.json").write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    md = markdown(doc)
    (args.out / "loop_bench.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
