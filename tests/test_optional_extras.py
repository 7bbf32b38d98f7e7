"""Optional parts stay optional: without an extra, a feature that needs it is one line.

An absent package is emulated the way Python itself reports one: ``sys.modules[name] = None``
makes ``import name`` raise ImportError, exactly as on a machine where it is not installed.
"""

import random
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from mpc_push_cli.main import main

from mpc_push.errors import EXTRAS, MissingExtraError, install_hint, missing_extra, require_extra

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
MUJOCO_CONFIGS = [c for c in CONFIGS if "type: mujoco" in c.read_text()]
RIGID = ROOT / "configs" / "paper_nominal.yaml"


def invoke(args, cwd: Path):
    runner = CliRunner()
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(cwd)
        result = runner.invoke(main, [str(a) for a in args], catch_exceptions=False)
    return result


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def files_under(path: Path) -> list[Path]:
    return sorted(p for p in path.rglob("*")) if path.exists() else []


@pytest.fixture
def without(monkeypatch):
    """Hide an optional package from this process, as if it were not installed."""

    def hide(module: str) -> None:
        monkeypatch.setitem(sys.modules, module, None)

    return hide


def test_every_extra_names_a_module_and_an_install_command() -> None:
    for extra, (module, feature) in EXTRAS.items():
        assert module and feature
        assert install_hint(extra) == f'pip install "mpc-push[{extra}]"'


@pytest.mark.parametrize("extra", sorted(EXTRAS))
def test_a_hidden_extra_is_missing_with_its_reason_and_a_present_one_is_not(extra, without) -> None:
    module, feature = EXTRAS[extra]
    if missing_extra(extra) is not None:
        pytest.skip(f"{module} is not installed here")
    without(module)
    reason = missing_extra(extra)
    assert reason is not None and module in reason
    with pytest.raises(MissingExtraError, match=r"needs the '.*' extra: pip install \"mpc-push\[") as exc:
        require_extra(extra)
    assert feature in str(exc.value) and "\n" not in str(exc.value)


def test_mujoco_configs_are_shipped() -> None:
    assert MUJOCO_CONFIGS, "no shipped MuJoCo scenario: the cases below would test nothing"


@pytest.mark.parametrize("config", MUJOCO_CONFIGS, ids=[c.stem for c in MUJOCO_CONFIGS])
@pytest.mark.parametrize("command", ["validate", "run", "compare"])
def test_a_mujoco_scenario_without_the_extra_is_one_line(config, command, tmp_path, without) -> None:
    without("mujoco")
    out = tmp_path / "out"
    args = [command, config] if command == "validate" else [command, config, "--out", out]
    res = invoke(args, tmp_path)
    want = (
        f"{config}:{line_of(config.read_text(), 'type: mujoco')} plant.type: 'mujoco' needs the "
        f'MuJoCo extra: pip install "mpc-push[mujoco]"'
    )
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert lines == [f"Error: {want}"] or lines == [want], res.output
    assert "Traceback" not in res.output
    assert files_under(tmp_path) == [], "nothing is written"


def test_validate_goes_on_to_the_next_file_after_a_missing_extra(tmp_path, without) -> None:
    without("mujoco")
    rng = random.Random(20261225)
    files = [*MUJOCO_CONFIGS, RIGID, *rng.sample([c for c in CONFIGS if c not in MUJOCO_CONFIGS], 3)]
    rng.shuffle(files)
    res = invoke(["validate", *files], tmp_path)
    assert res.exit_code == 2
    for f in files:
        if f in MUJOCO_CONFIGS:
            assert f"{f}:" in res.output and "needs the MuJoCo extra" in res.output
        else:
            assert f"{f}: OK" in res.output, f"{f} was not checked after the missing extra"


@pytest.mark.parametrize("padding", [0, 1, 7, 40])
def test_the_line_is_that_of_the_plant_type_wherever_it_stands(padding, tmp_path, without) -> None:
    """A scenario written by a user: comments above move the key; the message follows it."""
    without("mujoco")
    base = (ROOT / "configs" / "paper_nominal_mujoco.yaml").read_text()
    text = "# a user's note\n" * padding + base
    path = tmp_path / "mine.yaml"
    path.write_text(text)
    res = invoke(["validate", path], tmp_path)
    assert res.exit_code == 2
    assert f"{path}:{line_of(text, 'type: mujoco')} plant.type: 'mujoco' needs the MuJoCo extra" in res.output


def test_a_sweep_over_a_mujoco_base_without_the_extra_is_one_line(tmp_path, without) -> None:
    without("mujoco")
    base = ROOT / "configs" / "paper_nominal_mujoco.yaml"
    sweep = tmp_path / "s.yaml"
    sweep.write_text(f"name: s\nbase: {base}\naxes:\n  - key: duration\n    values: [0.1, 0.2]\nseeds: [0]\n")
    out = tmp_path / "out"
    for command in (["validate", sweep], ["sweep", sweep, "--out", out, "--workers", "1"]):
        res = invoke(command, tmp_path)
        assert res.exit_code == 2, res.output
        assert "plant.type: 'mujoco' needs the MuJoCo extra" in res.output
        assert "Traceback" not in res.output
    assert not out.exists()


def test_a_scheduler_without_the_dask_extra_is_one_line_and_nothing_is_written(tmp_path, without) -> None:
    without("distributed")
    out = tmp_path / "out"
    sweep = ROOT / "configs" / "sweeps" / "region_of_attraction.yaml"
    res = invoke(["sweep", sweep, "--scheduler", "tcp://127.0.0.1:8786", "--out", out], tmp_path)
    assert res.exit_code == 2, res.output
    assert res.output.strip().endswith(f"--scheduler needs the 'dask' extra: {install_hint('dask')}")
    assert len(res.output.strip().splitlines()) == 1
    assert not out.exists()
