"""Shared fixtures.

``shipped_run`` runs a shipped config's controller once per test session:
several test files check the same runs (the committed results, the paper's
findings, the MuJoCo agreement), and each shipped run is a full-length
simulation.
"""

from __future__ import annotations

import os

# One BLAS thread, as the CLI and the sweep workers use (cli/__init__.py): the tests' matrices are
# small and two xdist workers with OpenBLAS threads each oversubscribe two cores (measured on a busy
# 2-core machine: tests/test_mpc_adaptive.py + tests/test_estimation.py 26.6 s -> 16.7 s). Before
# numpy is imported; a value the user set is kept.
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import dataclasses  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from mpc_push.config.scenario import load_scenario  # noqa: E402
from mpc_push.experiments.runner import RunResult, run_controller  # noqa: E402

ShippedRun = Callable[[Path, str], RunResult]


@pytest.fixture(scope="session")
def shipped_run() -> ShippedRun:
    """``shipped_run(config_path, controller) -> RunResult``, cached for the session.

    Equal to ``run_controller(load_scenario(config_path), controller)``, run
    once per ``(resolved path, controller)``.  The log's columns are
    read-only (a test cannot change what the next one sees), and each call
    returns its own copies of the ``RunResult``, the log and the metrics dict.
    """
    cache: dict[tuple[Path, str], RunResult] = {}

    def run(config_path: Path, controller: str) -> RunResult:
        key = (Path(config_path).resolve(), controller)
        result = cache.get(key)
        if result is None:
            result = run_controller(load_scenario(key[0]), controller)
            for column in result.log.columns.values():
                column.setflags(write=False)
            cache[key] = result
        log = dataclasses.replace(
            result.log,
            columns=dict(result.log.columns),
            controller_metrics=dict(result.log.controller_metrics),
        )
        return dataclasses.replace(result, log=log, metrics=dict(result.metrics))

    return run


INFEASIBLE_MPC = """\
name: infeasible_mpc
description: an MPC whose limits make every QP infeasible (F_min 2 N with |tau| <= 1 N)
duration: 0.2
seed: 0
plant:
  type: rigid
  timestep: 1.0e-4
  params: {m1: 1.0, m2: 1.0, mo: 1.0, b1: 1.0, b2: 1.0, c1: 1.0, c2: 1.0}
task: {trajectory: {type: sine, amplitude: 1.0, frequency: 0.5}, interaction_force: 5.0}
initial: {position_error: 0.0, velocity_error: 0.0}
control: {timestep: 1.0e-3}
sensors: {position_noise: 0.0, velocity_noise: 0.0}
metrics: {transient: 0.1}
controllers:
  paper-actual: {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50}
  mpc: {type: mpc, constraints: {F_min: 2.0, tau_max: 1.0}}
"""


@pytest.fixture
def infeasible_mpc(tmp_path: Path) -> Path:
    """A scenario file (0.2 s) whose MPC's limits make every QP infeasible: it runs the paper fallback
    in all 200 steps (a degraded run); its other controller, paper-actual, has no fallback."""
    path = tmp_path / "infeasible_mpc.yaml"
    path.write_text(INFEASIBLE_MPC, encoding="utf-8")
    return path
