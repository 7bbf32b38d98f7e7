"""Bounded resources: pre-flight limits, sweep sizes by arithmetic, a log streamed to disk.

The cases: values that validate but would take the machine
(a horizon of 5000 would grow to 22 GB; durations of 2e4 s and 1e7 s; plant steps
of 1e-12 s and 1e-9 s; a linspace count of 1e7; ``repetitions: 1e9``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import textwrap
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from mpc_push_cli.main import main

from mpc_push.config.limits import ENVIRONMENT, Limits, qp_variables
from mpc_push.config.scenario import load_scenario, parse_scenario
from mpc_push.config.sweep import MAX_RUNS
from mpc_push.errors import ConfigError, SimulationError
from mpc_push.experiments import runner
from mpc_push.experiments import sweep_definition as sd
from mpc_push.sim.disturbances import mean_external_force
from mpc_push.sim.log import CHUNK_STEPS, COLUMNS

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "configs" / "paper_nominal.yaml"


def scenario_file(tmp_path: Path, *lines: str) -> Path:
    """``name: big`` then ``lines`` (so the culprit's line number is known), then an MPC if no controllers."""
    if not any(ln.startswith("controllers:") for ln in lines):
        lines = (*lines, "controllers:", "  mpc: {type: mpc}")
    text = "name: big\n" + "".join(f"{ln}\n" for ln in lines)
    path = tmp_path / "big.yaml"
    path.write_text(text)
    return path


def invoke(args, cwd: Path, env: dict[str, str] | None = None):
    runner_ = CliRunner()
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(cwd)
        for k, v in (env or {}).items():
            mp.setenv(k, v)
        return runner_.invoke(main, [str(a) for a in args], catch_exceptions=False)


# The cases: (lines of the file, the line of the culprit, its key, words of the estimate).
PREFLIGHT_CASES = {
    "horizon 5000 on a 0.1 s run": (
        ["duration: 0.1", "controllers:", "  mpc: {type: mpc, horizon: 5000}"],
        4,
        "controllers.mpc.horizon",
        "a QP of 35000 variables",
    ),
    "horizon 100000": (
        ["duration: 1.0", "controllers:", "  mpc: {type: mpc, horizon: 100000}"],
        4,
        "controllers.mpc.horizon",
        "a QP of 700000 variables",
    ),
    "duration 2e4": (["duration: 2.0e+4"], 2, "duration", "2e+07 control steps"),
    "duration 1e7": (["duration: 1.0e+7"], 2, "duration", "1e+10 control steps"),
    "rigid plant.timestep 1e-12": (
        ["duration: 1.0", "plant: {type: rigid, timestep: 1.0e-12}"],
        3,
        "plant.timestep",
        "1e+12 plant steps",
    ),
    "mujoco plant.timestep 1e-9": (
        ["duration: 1.0", "plant: {type: mujoco, timestep: 1.0e-9}"],
        3,
        "plant.timestep",
        "1e+09 plant steps",
    ),
}


@pytest.mark.parametrize("case", list(PREFLIGHT_CASES))
@pytest.mark.parametrize("command", ["validate", "run", "compare"])
def test_preflight_refuses_in_one_line_naming_file_line_key_and_estimate(
    tmp_path: Path, case: str, command: str
) -> None:
    lines, line, key, estimate = PREFLIGHT_CASES[case]
    path = scenario_file(tmp_path, *lines)
    out = tmp_path / "out"
    args = [command, path] + (["--out", out] if command != "validate" else [])
    res = invoke(args, tmp_path)
    assert res.exit_code == 2, res.output
    message = res.output.strip().removeprefix("Error: ")  # run and compare say "Error: "
    assert "\n" not in message and "Traceback" not in message
    assert message.startswith(f"{path}:{line} {key}: "), message
    assert estimate in message and "more than the limit" in message
    assert not out.exists()  # nothing written


def test_a_limit_is_raised_from_the_environment(tmp_path: Path) -> None:
    path = scenario_file(tmp_path, "duration: 2000.0")  # 2e6 steps: over the default 1e6
    assert invoke(["validate", path], tmp_path).exit_code == 2
    res = invoke(["validate", path], tmp_path, env={ENVIRONMENT["max_steps"]: "3000000"})
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize("value", ["abc", "0", "-5", "1.5"])
def test_a_bad_limit_in_the_environment_is_one_line_naming_the_variable(tmp_path: Path, value: str) -> None:
    res = invoke(["validate", NOMINAL], tmp_path, env={"MPC_PUSH_MAX_PLANT_STEPS": value})
    assert res.exit_code == 2
    assert res.output.strip() == (
        f"environment variable MPC_PUSH_MAX_PLANT_STEPS: expected a positive integer, got {value!r}"
    )


def test_limits_from_env_reads_each_variable() -> None:
    env = {"MPC_PUSH_MAX_STEPS": "10", "MPC_PUSH_MAX_PLANT_STEPS": "2_000", "MPC_PUSH_MAX_QP_VARIABLES": " "}
    assert Limits.from_env(env) == Limits(max_steps=10, max_plant_steps=2000)
    with pytest.raises(ConfigError, match="MPC_PUSH_MAX_STEPS"):
        Limits.from_env({"MPC_PUSH_MAX_STEPS": "many"})


def test_the_limits_sit_at_their_documented_edges() -> None:
    lim = Limits()
    paper = "controllers:\n  p: {type: paper}\n"
    ok = parse_scenario(f"name: a\nduration: {lim.max_steps * 1e-3!r}\n{paper}")
    assert round(ok.duration / ok.control.timestep) == lim.max_steps
    with pytest.raises(ConfigError, match="duration"):
        parse_scenario(f"name: a\nduration: {(lim.max_steps + 1) * 1e-3!r}\n{paper}")
    most = lim.max_qp_variables // 7
    parse_scenario(f"name: a\nduration: 0.01\ncontrollers:\n  m: {{type: mpc, horizon: {most}}}\n")
    with pytest.raises(ConfigError, match="horizon"):
        parse_scenario(f"name: a\nduration: 0.01\ncontrollers:\n  m: {{type: mpc, horizon: {most + 1}}}\n")


@pytest.mark.parametrize("horizon", [1, 20, 137])
def test_the_qp_size_estimate_is_the_mpc_decision_vector(horizon: int) -> None:
    from mpc_push.controllers.mpc.layout import DecisionLayout

    assert qp_variables(horizon) == DecisionLayout(horizon).n


def test_every_shipped_config_is_within_the_limits() -> None:
    for path in sorted((ROOT / "configs").glob("*.yaml")):
        load_scenario(path)  # raises if over a limit


# ---------------------------------------------------------------------------
# Sweep sizes, arithmetically
# ---------------------------------------------------------------------------


def sweep_file(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(f"name: big\nbase: {NOMINAL}\n" + textwrap.dedent(body))
    return path


def no_values(*args, **kwargs):
    raise AssertionError("an axis's values were made before the run count was checked")


@pytest.mark.parametrize(
    ("body", "line", "key", "runs"),
    [
        (
            "axes:\n  - key: plant.params.mo\n    linspace: [0.5, 2.0, 10000000]\n",
            5,
            "axes[0].linspace[2]",
            "10000000 runs",
        ),
        (
            "axes:\n  - key: plant.params.mo\n    random: {uniform: [0.5, 2.0]}\n    count: 100001\n",
            6,
            "axes[0].count",
            "100001 runs",
        ),
        ("repetitions: 1000000000\n", 3, "repetitions", "1000000000 runs"),
        (  # each count alone is fine; with the base's 3 controllers the grid is not
            "axes:\n  - key: plant.params.mo\n    linspace: [0.5, 2.0, 300]\n"
            "  - key: initial.position_error\n    linspace: [-0.3, 0.3, 200]\n",
            4,
            "axes",
            "180000 runs (300 values of plant.params.mo x 200 values of initial.position_error"
            " x 3 controllers)",
        ),
    ],
)
def test_a_sweep_too_large_is_refused_before_any_value_is_made(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, body: str, line: int, key: str, runs: str
) -> None:
    path = sweep_file(tmp_path, body)
    monkeypatch.setattr(sd, "axis_values", no_values)
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError) as err:
            sd.load_sweep(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert str(err.value).startswith(f"{path}:{line} {key}: the sweep expands to {runs}"), str(err.value)
    assert f"more than {MAX_RUNS}" in str(err.value)
    assert peak < 20e6  # bytes: the base scenario's parse, not 1e9 seeds (~36 GB before)


def test_validate_refuses_a_huge_sweep_in_one_line(tmp_path: Path) -> None:
    path = sweep_file(tmp_path, "repetitions: 1000000000\n")
    res = invoke(["validate", path], tmp_path)
    assert res.exit_code == 2
    assert res.output.strip().startswith(f"{path}:3 repetitions: the sweep expands to 1000000000 runs")


def test_a_sweep_at_the_limit_counts_its_runs_without_expanding_twice(tmp_path: Path) -> None:
    from mpc_push.config.sweep import load_sweep_file

    path = sweep_file(tmp_path, "repetitions: 7\ncontrollers: [mpc, paper-actual]\n")
    spec, _ = load_sweep_file(path)
    assert spec.run_count(2) == 14 == len(sd.load_sweep(path).runs)


# ---------------------------------------------------------------------------
# The log, streamed in chunks
# ---------------------------------------------------------------------------


def nominal(duration: float, *sets: str):
    return load_scenario(NOMINAL, [f"duration={duration!r}", *sets])


def test_a_log_over_several_chunks_is_one_run_drawn_as_a_whole(tmp_path: Path) -> None:
    """Chunked reference, disturbances and noise equal the whole-run ones bit for bit."""
    steps = 2 * CHUNK_STEPS + 123
    sc = nominal(
        steps * 1e-3,
        "sensors.position_noise=1.0e-4",
        "disturbances=[{type: sine, amplitude: 0.5, frequency: 3.0}, {type: step, time: 9.0, force: 0.2}]",
    )
    log = runner.run_controller(sc, "paper-actual").log
    c = log.columns
    assert len(log) == steps and list(c) == list(COLUMNS)
    t = np.arange(steps) * 1e-3
    np.testing.assert_array_equal(c["t"], t)
    ref = sc.task_object().reference(t)
    np.testing.assert_array_equal(c["x_d"], ref.x)
    np.testing.assert_array_equal(c["a_d"], ref.a)
    np.testing.assert_array_equal(c["f_ext"], mean_external_force(sc.disturbances, steps, 1e-3))
    draws = np.random.default_rng(sc.seed).standard_normal((steps, 4))
    np.testing.assert_array_equal(c["x_meas"][1:], c["x_o"][1:] + draws[1:, 0] * 1e-4)
    np.testing.assert_array_equal(c["F_I"], np.minimum(c["F1"], -c["F2"]))
    np.testing.assert_array_equal(c["tau1_applied"], c["tau1"])
    assert np.isfinite(c["u1"]).all()


def test_a_run_that_fails_in_a_later_chunk_keeps_its_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    sc = nominal(3 * CHUNK_STEPS * 1e-3)
    real = runner.build_controller
    at = CHUNK_STEPS + 17

    def failing(scenario, name):
        ctrl = real(scenario, name)
        step, count = ctrl.step, [0]

        def step_or_fail(t, meas):
            count[0] += 1
            if count[0] > at:
                raise SimulationError("injected")
            return step(t, meas)

        ctrl.step = step_or_fail
        return ctrl

    monkeypatch.setattr(runner, "build_controller", failing)
    log = runner.run_controller(sc, "paper-actual").log
    assert log.failure is not None and log.failure.startswith(f"step {at}, ") and "injected" in log.failure
    assert len(log) == at + 1  # the failing step's observation is logged, its command is not
    assert np.isfinite(log.columns["x_o"]).all()
    assert np.isfinite(log.columns["u1"][:at]).all() and np.isnan(log.columns["u1"][at])


def test_the_log_leaves_no_file_and_is_read_only(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    log = runner.run_controller(nominal(0.05), "paper-actual").log
    assert list(tmp_path.iterdir()) == []  # the temporary file has no name
    with pytest.raises(ValueError, match="read-only"):
        log.columns["x_o"][0] = 1.0
    assert float(log.columns["x_o"].sum()) == pytest.approx(float(np.asarray(log.columns["x_o"]).sum()))


MEMORY_SCRIPT = """
import sys
from pathlib import Path
import numpy as np
from mpc_push.config.scenario import load_scenario
from mpc_push.experiments.runner import build_controller, build_plant, initial_state
from mpc_push.sim import simulate

def status(key):
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
sc = load_scenario(sys.argv[1], ["duration=" + sys.argv[2]])
plant, ctrl = build_plant(sc), build_controller(sc, "paper-actual")
x0, v0, tau0 = initial_state(sc)
Path("/proc/self/clear_refs").write_text("5")  # VmHWM := VmRSS
before = status("VmRSS")
log = simulate(plant, ctrl, sc.task_object(), duration=sc.duration, dt=sc.control.timestep, x0=x0, v0=v0,
               tau0=tau0, noise=sc.sensors, rng=np.random.default_rng(sc.seed))
print(len(log), status("VmHWM") - before)
"""


@pytest.mark.slow
def test_a_long_run_s_memory_does_not_grow_with_its_duration() -> None:
    """200 s at 1 kHz: a whole-run log would be 200,000 rows x 33 columns x 8 B = 53 MB at least."""
    if not Path("/proc/self/clear_refs").exists():
        pytest.skip("needs Linux /proc/self/clear_refs to reset the peak RSS")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    out = subprocess.run(
        [sys.executable, "-c", MEMORY_SCRIPT, str(NOMINAL), "200.0"],
        capture_output=True,
        text=True,
        env=env,
        check=True,
        timeout=300,
    ).stdout.split()
    rows, growth = int(out[0]), int(out[1])
    assert rows == 200_000
    whole_log = rows * len(COLUMNS) * 8
    assert growth < 10e6 < whole_log / 5, f"peak RSS grew by {growth / 1e6:.1f} MB"


def test_a_sweep_value_over_a_limit_is_refused_on_its_line(tmp_path: Path) -> None:
    path = sweep_file(tmp_path, "axes:\n  - key: controllers.mpc.horizon\n    values: [20, 5000]\n")
    with pytest.raises(ConfigError) as err:
        sd.load_sweep(path)
    assert str(err.value).startswith(f"{path}:5 axes[0].values[1]: controllers.mpc.horizon: 5000 gives a QP")


def test_a_full_temporary_folder_is_one_line_naming_it_and_nothing_is_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.setattr(os, "pwrite", full)
    out = tmp_path / "out"
    args = ["run", NOMINAL, "--controller", "paper-actual", "--set", "duration=0.05", "--out", out]
    res = invoke(args, tmp_path)
    assert res.exit_code == 1
    assert res.output.strip().removeprefix("Error: ") == (
        f"{tmp_path} (the run's temporary log): No space left on device"
    )
    assert not out.exists()


@pytest.mark.parametrize(("horizons", "budget"), [((5, 9, 13), 100), ((25, 6, 6, 22), 181), ((7,) * 6, 99)])
def test_controllers_kept_from_the_check_fit_one_largest_qp(monkeypatch, horizons, budget) -> None:
    """Memory does not grow with the number of controllers: the check keeps at most one QP's worth."""
    import yaml

    monkeypatch.setenv(ENVIRONMENT["max_qp_variables"], str(budget))
    tree = yaml.safe_load((ROOT / "configs" / "paper_nominal.yaml").read_text())
    mpc = tree["controllers"]["mpc"]
    tree["controllers"] = {f"m{i}": {**mpc, "horizon": h} for i, h in enumerate(horizons)}
    tree["duration"] = 0.01
    sc = parse_scenario(yaml.safe_dump(tree), "many.yaml")
    kept = runner.check_buildable(sc, list(sc.controllers))
    assert sum(qp_variables(horizons[int(n[1:])]) for n in kept) <= budget
    held = 0  # greedy in order: a controller is dropped only when it does not fit next to the kept ones
    for i, h in enumerate(horizons):
        fits = held + qp_variables(h) <= budget
        assert (f"m{i}" in kept) == fits
        held += qp_variables(h) if fits else 0
    assert len(kept) < len(horizons)  # the case really drops some
    for name in sc.controllers:  # the dropped ones are built again for their run
        assert runner.run_controller(sc, name, kept.pop(name, None)).log.failure is None
