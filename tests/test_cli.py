"""The command line as a user drives it: CliRunner in a temporary folder."""

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from mpc_push_cli.main import main

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "configs" / "paper_nominal.yaml"


def invoke(args, cwd: Path):
    """Run the command in ``cwd`` (Click 9 has no isolated_filesystem; chdir is undone after)."""
    runner = CliRunner()
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(cwd)
        result = runner.invoke(main, [str(a) for a in args], catch_exceptions=False)
        files = sorted(str(p) for p in Path(".").rglob("*") if p.is_file())
    return result, files


def test_run_writes_every_output_and_a_summary(tmp_path: Path) -> None:
    out = tmp_path / "out"
    res, _ = invoke(
        ["run", NOMINAL, "--out", out, "--controller", "paper-desired", "--set", "duration=0.2"], tmp_path
    )
    assert res.exit_code == 0, res.output
    run_dir = out / "paper_nominal" / "paper-desired"
    assert sorted(p.name for p in run_dir.iterdir()) == [
        "manifest.json",
        "metrics.json",
        "scenario.yaml",
        "trajectory.csv",
    ]
    header = (run_dir / "trajectory.csv").read_text().splitlines()[0].split(",")
    for col in (
        "t",
        "x_d",
        "v_d",
        "a_d",
        "x_o",
        "v_o",
        "a_o",
        "F1",
        "F2",
        "F_I",
        "F_I_d",
        "F1_d",
        "tau1",
        "tau2",
        "u1",
        "u2",
        "gap1",
        "gap2",
    ):
        assert col in header
    data = np.loadtxt(run_dir / "trajectory.csv", delimiter=",", skiprows=1)
    assert data.shape[0] == 200  # one row per control step
    metrics = json.loads((run_dir / "metrics.json").read_text())["metrics"]
    for key in (
        "max_abs_position_error",
        "rms_position_error",
        "max_abs_velocity_error",
        "max_abs_interaction_force_error",
        "rms_interaction_force_error",
        "separation_time",
        "max_gap",
        "min_F1",
        "max_F2",
        "max_pull_demand",
    ):
        assert key in metrics and metrics[key] is not None
    man = json.loads((run_dir / "manifest.json").read_text())
    assert man["seed"] == 0 and "numpy" in man["versions"]
    assert "duration: 0.2" in (run_dir / "scenario.yaml").read_text()
    assert "max |e_x|" in res.output


def test_bad_input_exits_2_with_file_line_and_key_and_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    text = NOMINAL.read_text().replace("timestep: 1.0e-3", "timestep: -1.0e-3")
    bad.write_text(text)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "timestep: -1.0e-3" in s)
    out = tmp_path / "out"
    res, _ = invoke(["run", bad, "--out", out], tmp_path)
    assert res.exit_code == 2
    assert f"bad.yaml:{line}" in res.output and "control.timestep" in res.output
    assert "Traceback" not in res.output
    assert not out.exists()


def test_unknown_controller_and_bad_set(tmp_path: Path) -> None:
    res, _ = invoke(["run", NOMINAL, "--controller", "nope", "--out", tmp_path / "o"], tmp_path)
    assert res.exit_code == 2 and "no controller named 'nope'" in res.output
    res, _ = invoke(["run", NOMINAL, "--set", "plant.params.mx=2", "--out", tmp_path / "o"], tmp_path)
    assert res.exit_code == 2 and "--set" in res.output and "mo" in res.output
    assert not (tmp_path / "o").exists()


def test_validate_reports_ok_and_errors(tmp_path: Path) -> None:
    res, _ = invoke(["validate", NOMINAL, ROOT / "configs" / "paper_initial_error.yaml"], tmp_path)
    assert res.exit_code == 0 and res.output.count("OK") == 2
    bad = tmp_path / "dup.yaml"
    bad.write_text("name: a\nseed: 1\nseed: 2\nduration: 1.0\ncontrollers: {p: {type: paper}}\n")
    res, _ = invoke(["validate", bad], tmp_path)
    assert res.exit_code == 2 and "duplicate key 'seed'" in res.output and "dup.yaml:3" in res.output


@pytest.mark.parametrize("name", ["paper_nominal", "paper_initial_error"])
def test_shipped_configs_validate(name: str, tmp_path: Path) -> None:
    res, _ = invoke(["validate", ROOT / "configs" / f"{name}.yaml"], tmp_path)
    assert res.exit_code == 0, res.output


def _mutations():
    from hypothesis import strategies as st

    text = NOMINAL.read_text()
    lines = text.splitlines()
    junk = st.sampled_from(
        [
            "",
            ":",
            "- ",
            "{",
            "]",
            "no",
            "1e3",
            "!!python/object:os.system",
            "&a",
            "*a",
            "  x: 1",
            "\t",
            "'",
            '"',
            "nan",
            "~",
            "0o17",
            "1:30",
            "-1",
            "1e999",
            "é",
        ]
    )
    return st.tuples(st.integers(0, len(lines) - 1), st.integers(0, 60), junk).map(
        lambda m: (
            "\n".join(lines[: m[0]] + [lines[m[0]][: m[1]] + m[2] + lines[m[0]][m[1] :]] + lines[m[0] + 1 :])
            + "\n"
        )
    )


@pytest.mark.slow
def test_validate_never_tracebacks_on_mutated_configs(tmp_path: Path) -> None:
    from hypothesis import HealthCheck, given, settings

    runner = CliRunner()
    path = tmp_path / "m.yaml"

    @settings(
        derandomize=True,
        max_examples=120,
        deadline=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture],
    )
    @given(_mutations())
    def check(text: str) -> None:
        path.write_text(text, encoding="utf-8")
        res = runner.invoke(main, ["validate", str(path)])
        assert res.exit_code in (0, 2), res.output
        assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
        if res.exit_code == 2:
            assert "m.yaml" in res.output  # the file is named
            assert "Traceback" not in res.output

    check()


@pytest.mark.slow
def test_compare_writes_a_self_contained_report(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    cfg = ROOT / "configs" / "paper_initial_error.yaml"
    res, _ = invoke(["compare", cfg, "--out", out, "--set", "duration=0.3"], tmp_path)
    assert res.exit_code == 0, res.output
    d = out / "paper_initial_error"
    names = sorted(p.name for p in d.iterdir())
    for ctrl in ("paper-desired", "paper-actual", "mpc"):
        assert f"forces_{ctrl}.png" in names and f"errors_{ctrl}.png" in names
    assert {
        "overlay.png",
        "report.md",
        "report.html",
        "metrics.csv",
        "scenario.yaml",
        "manifest.json",
    } <= set(names)
    for png in d.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    html = (d / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 7 and 'src="forces' not in html  # figures embedded
    for png in d.glob("*.png"):
        assert png.with_suffix(".svg").is_file()
    rows = (d / "metrics.csv").read_text().splitlines()
    assert rows[0] == "scenario,controller,metric,value"
    assert any(r.startswith("paper_initial_error,mpc,separation_time,") for r in rows)
    md = (d / "report.md").read_text()
    assert "## What this shows" in md and "`paper-desired` lost contact" in md
    assert "separation time" in res.output and "*" in res.output  # the terminal table marks the best
    assert "paper-desired: paper, the paper's decoupling" in res.output  # what each column is
    assert "n/a: the metric does not apply" in res.output and "metric [unit]" in res.output
    assert "not longer than metrics.transient" in " ".join(res.output.split())  # explained, not nan
    assert "nan" not in res.output


def test_compare_refuses_unknown_controllers_before_running(tmp_path: Path) -> None:
    out = tmp_path / "cmp"
    res, _ = invoke(["compare", NOMINAL, "--out", out, "--controllers", "mpc,nope"], tmp_path)
    assert res.exit_code == 2 and "no controller named 'nope'" in res.output
    assert not out.exists()


@pytest.mark.slow
def test_validate_recognises_a_sweep_file_and_prints_its_run_count(tmp_path: Path) -> None:
    res, _ = invoke(["validate", ROOT / "configs" / "sweeps" / "mass_mismatch.yaml"], tmp_path)
    assert res.exit_code == 0, res.output
    assert "OK (sweep mass_mismatch: 1092 runs = 91 points x 4 controllers x 3 seeds)" in res.output
    bad = tmp_path / "s.yaml"
    bad.write_text(f"name: s\nbase: {ROOT / 'configs' / 'paper_nominal.yaml'}\nmetrics: [max_gapp]\n")
    res, _ = invoke(["validate", bad], tmp_path)
    assert res.exit_code == 2
    assert "s.yaml:3 metrics[0]: unknown metric 'max_gapp', did you mean 'max_gap'?" in res.output
    assert res.output.count("\n") == 1  # one line, not a scenario's errors


def test_a_run_shorter_than_its_transient_is_explained_not_nan(tmp_path: Path) -> None:
    res, _ = invoke(
        ["run", NOMINAL, "--out", tmp_path / "o", "--controller", "mpc", "--set", "duration=0.3"], tmp_path
    )
    assert res.exit_code == 0, res.output
    assert "nan" not in res.output and "n/a" in res.output
    assert "The run (0.3 s) is not longer than metrics.transient (0.5 s)" in " ".join(res.output.split())
    assert "max |e_x| after transient [m]" in res.output  # not the initial error
    res, _ = invoke(["validate", NOMINAL, "--set", "duration=0.3"], tmp_path)
    assert res.exit_code == 0 and "note:" in res.output


@pytest.mark.slow
def test_compare_over_several_files_shows_progress(tmp_path: Path) -> None:
    res, _ = invoke(
        [
            "compare",
            NOMINAL,
            ROOT / "configs" / "transport_min_jerk.yaml",
            "--out",
            tmp_path / "c",
            "--controllers",
            "paper-actual",
            "--set",
            "duration=0.05",
        ],
        tmp_path,
    )
    assert res.exit_code == 0, res.output
    assert "[file 1/2] paper_nominal: running paper-actual (1/1)" in res.output
    assert "[file 2/2] transport_min_jerk: writing report" in res.output


@pytest.mark.parametrize("command", ["run", "compare"])
def test_a_scenario_whose_controllers_all_fail_exits_1(tmp_path: Path, command: str) -> None:
    """A table of n/a with exit 0 read as success; now exit 1 with one line saying so."""
    args = [command, str(NOMINAL), "--out", str(tmp_path / "out"), "--set", "duration=0.05"]
    args += ["--set", "controllers={a: {type: paper, force_pole: -1.0e300}}"]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 1, res.output
    assert "every controller of paper_nominal failed" in res.output
    assert "Traceback" not in res.output
