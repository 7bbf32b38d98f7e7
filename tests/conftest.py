"""Shared fixtures.

``shipped_run`` runs a shipped config's controller once per test session:
several test files check the same runs (the committed results, the paper's
findings, the MuJoCo agreement), and each shipped run is a full-length
simulation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import pytest

from mpc_push.config.scenario import load_scenario
from mpc_push.experiments.runner import RunResult, run_controller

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
