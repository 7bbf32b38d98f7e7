"""Hostile paths and streams: devices, symlinks, long names, pipes, a full stdout, a bad TMPDIR.

Each test runs the real command (click's runner, or a subprocess where a real
file descriptor matters) and checks the promise: a refusal is one line naming
the path or the option, exit 2 (exit 1 for the machine: a full stdout, an
unusable ``TMPDIR``), nothing written, nothing outside ``--out`` touched.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from mpc_push_cli.main import main

from mpc_push.config.scenario import load_scenario
from mpc_push.errors import ConfigError, clip_quotes

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "configs" / "paper_nominal.yaml"
CLI = [sys.executable, "-c", "from mpc_push_cli.main import main; main()"]
SHORT = ["--set", "duration=0.05"]


def invoke(*args: str, env: dict[str, str] | None = None):
    return CliRunner().invoke(main, list(args), catch_exceptions=False, env=env)


def one_line(text: str) -> str:
    lines = [line for line in text.splitlines() if line.strip()]
    assert len(lines) == 1, text
    assert "Traceback" not in text
    return lines[0]


def tree(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")) if folder.exists() else []


# ---------------------------------------------------------------------------
# Quoted input is clipped: at most 80 characters of any value, whatever the key
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("length", [81, 97, 300, 4099])
@pytest.mark.parametrize(
    "template",
    [
        "name={v}",
        "controllers.mpc.horizon={v}",
        "duration={v}",
        "plant.type={v}",
        "{v}=1",
        "controllers.{v}.horizon=3",
        "task.trajectory.kind={v}",
    ],
)
def test_an_error_quotes_at_most_80_characters_of_any_value(template: str, length: int) -> None:
    value = ("q7" * length)[:length]
    with pytest.raises(ConfigError) as err:
        load_scenario(NOMINAL, [template.format(v=value)])
    message = str(err.value)
    assert value not in message, message  # never the whole value
    assert len(message) < 80 + 600, message  # the excerpt, the key and the explanation
    for run in message.split("'")[1::2]:  # every quoted stretch
        assert len(run) <= 80, run


@pytest.mark.parametrize(
    ("message", "kept"),
    [
        ("got 'short'", "got 'short'"),
        ("the controller's horizon can't be 'x'", "the controller's horizon can't be 'x'"),
        ('a "' + "b" * 81 + '" c', 'a "' + "b" * 80 + '"... (81 characters) c'),
        ("k: got '" + "\u00e9" * 200 + "'", "k: got '" + "\u00e9" * 80 + "'... (200 characters)"),
    ],
)
def test_clip_quotes_cuts_only_long_quoted_values(message: str, kept: str) -> None:
    assert clip_quotes(message) == kept


def test_a_controller_name_given_on_the_command_line_is_clipped_too(tmp_path: Path) -> None:
    name = "z" * 333
    res = invoke("run", str(NOMINAL), "--controller", name, "--out", str(tmp_path / "o"))
    assert res.exit_code == 2
    line = one_line(res.output)
    assert name not in line and "(333 characters)" in line
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------------
# A file that is not a scenario at all; a file that can be read only once
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [
        "root:$6$abc:19000:0:99999:7:::\ndaemon:*:19000:0:99999:7:::\nbin:*:19000:0:99999:7:::\n",
        "[section]\nkey = value\nother = 3\n",
        "".join(f"line{i}: {i}\n" for i in range(40)),
    ],
    ids=["shadow-like", "ini", "many-keys"],
)
def test_another_programs_file_is_one_line_that_does_not_print_it(tmp_path: Path, text: str) -> None:
    path = tmp_path / "not-ours.conf"
    path.write_text(text)
    for command in (["validate", str(path)], ["run", str(path), "--out", str(tmp_path / "o")]):
        res = invoke(*command)
        assert res.exit_code == 2, res.output
        line = one_line(res.output)
        assert str(path) in line
        assert all(chunk not in line for chunk in ("daemon", "key = value", "line39"))
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_validate_reads_a_pipe_once(tmp_path: Path) -> None:
    """``cat ok.yaml | mpc-push validate /dev/stdin``: the text arrives once and is checked."""
    proc = subprocess.run(
        [*CLI, "validate", "/dev/stdin"],
        input=NOMINAL.read_text(),
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    assert "OK (paper_nominal" in proc.stdout


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes")
@pytest.mark.slow
def test_validate_reads_a_fifo_once(tmp_path: Path) -> None:
    fifo = tmp_path / "scenario.fifo"
    os.mkfifo(fifo)
    proc = subprocess.Popen(
        [*CLI, "validate", str(fifo)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    with fifo.open("w") as fh:  # a FIFO gives its text to one reader, once
        fh.write(NOMINAL.read_text())
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "OK (paper_nominal" in out


# ---------------------------------------------------------------------------
# --out FILE: never a device, a pipe, a symlink or a folder
# ---------------------------------------------------------------------------


def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


def _symlink(path: Path) -> Path:
    outside = path.parent / "outside.txt"
    outside.write_text("keep me\n")
    path.symlink_to(outside)
    return path


def _char_device(path: Path, minor: int) -> Path:
    """A character device node in the test's folder (``/dev/null`` is 1,3, ``/dev/full`` 1,7).

    Never the system's own nodes: a regression would replace them for the whole machine.
    """
    try:
        os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, minor))
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here: {exc}")
    return path


def _socket(path: Path) -> Path:
    """A Unix socket file at ``path`` (bound in a short folder, then moved: AF_UNIX paths are short)."""
    import socket
    import tempfile

    short = Path(tempfile.mkdtemp(prefix="s", dir="/tmp"))
    sock = socket.socket(socket.AF_UNIX)
    try:
        sock.bind(str(short / "s"))
        os.replace(short / "s", path)
    except OSError as exc:
        pytest.skip(f"cannot make a socket file there: {exc}")
    finally:
        sock.close()
        short.rmdir() if short.exists() and not any(short.iterdir()) else None
    return path


@pytest.mark.parametrize(
    "make",
    [
        pytest.param(lambda p: _char_device(p / "null", 3), id="null-device"),
        pytest.param(lambda p: _char_device(p / "full", 7), id="full-device"),
        pytest.param(lambda p: _fifo(p / "pipe"), id="fifo"),
        pytest.param(lambda p: _socket(p / "sock"), id="socket"),
        pytest.param(lambda p: _symlink(p / "link.json"), id="symlink"),
    ],
)
def test_schema_out_never_replaces_what_is_not_a_regular_file(tmp_path: Path, make) -> None:
    target = make(tmp_path)
    before = os.lstat(target)
    res = invoke("schema", "--out", str(target))
    assert res.exit_code == 2
    assert str(target) in one_line(res.output)
    after = os.lstat(target)
    assert stat.S_IFMT(after.st_mode) == stat.S_IFMT(before.st_mode) and after.st_ino == before.st_ino
    if target.is_symlink():
        assert (tmp_path / "outside.txt").read_text() == "keep me\n"


def test_schema_out_replaces_a_regular_file(tmp_path: Path) -> None:
    target = tmp_path / "schema.json"
    target.write_text("old")
    assert invoke("schema", "--out", str(target)).exit_code == 0
    assert target.read_text().startswith("{")


# ---------------------------------------------------------------------------
# Names longer than the file system allows: refused before any simulation
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("extra", [1, 17, 300])
@pytest.mark.parametrize("command", ["run", "compare", "schema"])
def test_an_out_name_too_long_for_the_file_system_is_exit_2_before_any_work(
    tmp_path: Path, command: str, extra: int
) -> None:
    limit = os.pathconf(tmp_path, "PC_NAME_MAX")
    long = tmp_path / ("n" * (limit + extra))
    if command == "schema":
        args = ["schema", "--out", str(long / "s.json")]
    else:
        args = [command, str(NOMINAL), *SHORT, "--out", str(long / "o")]
    res = invoke(*args)
    assert res.exit_code == 2, res.output
    line = one_line(res.output)
    assert f"limit of {limit}" in line and len(line) < 300
    assert tree(tmp_path) == []


@pytest.mark.parametrize("depth", [17, 40])
def test_an_out_path_too_long_for_its_results_is_exit_2_before_any_work(tmp_path: Path, depth: int) -> None:
    deep = tmp_path.joinpath(*(["d" * 250] * depth))
    res = invoke("run", str(NOMINAL), *SHORT, "--out", str(deep))
    assert res.exit_code == 2, res.output
    assert "path is too long" in one_line(res.output)
    assert tree(tmp_path) == []


# ---------------------------------------------------------------------------
# Symlinks below --out: refused before anything is simulated or written
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["run", "compare"])
@pytest.mark.parametrize(
    "where", [("paper_nominal",), ("paper_nominal", "mpc"), ("paper_nominal", "paper-actual")]
)
@pytest.mark.parametrize("points_outside", [True, False])
def test_a_symlink_where_results_go_is_refused_before_any_work(
    tmp_path: Path, command: str, where: tuple[str, ...], points_outside: bool
) -> None:
    out = tmp_path / "out"
    outside = tmp_path / "outside"
    outside.mkdir()
    link = out.joinpath(*where)
    link.parent.mkdir(parents=True, exist_ok=True)
    inner = out / "elsewhere"
    inner.mkdir()
    link.symlink_to(outside if points_outside else inner)
    before = tree(out)
    res = invoke(command, str(NOMINAL), *SHORT, "--out", str(out))
    assert res.exit_code == 2, res.output
    line = one_line(res.output)
    assert "symlink" in line or "outside the output folder" in line
    assert tree(out) == before  # no other controller's folder written first
    assert tree(outside) == []


# ---------------------------------------------------------------------------
# Controllers named twice; a TMPDIR that cannot take the run's log
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "args",
    [
        ["compare", "--controllers", "mpc,mpc"],
        ["compare", "--controllers", "paper-actual,mpc,paper-actual"],
        ["run", "--controller", "paper-desired", "--controller", "paper-desired"],
    ],
)
def test_a_controller_named_twice_is_a_user_error_before_any_work(tmp_path: Path, args: list[str]) -> None:
    command, *options = args
    res = invoke(command, str(NOMINAL), *SHORT, *options, "--out", str(tmp_path / "o"))
    assert res.exit_code == 2, res.output
    assert "named twice" in one_line(res.output)
    assert not (tmp_path / "o").exists()


def _missing(p: Path) -> str:
    return str(p / "missing")


def _a_file(p: Path) -> str:
    (p / "f").write_text("")
    return str(p / "f")


def _read_only(p: Path) -> str:
    folder = p / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    return str(folder)


@pytest.mark.parametrize("make", [_missing, _a_file, _read_only], ids=["missing", "a-file", "read-only"])
@pytest.mark.slow
def test_an_unusable_tmpdir_is_one_line_naming_it_exit_1_before_any_work(tmp_path: Path, make) -> None:
    tmpdir = make(tmp_path)
    if make is _read_only and os.geteuid() == 0:
        pytest.skip("root writes into a read-only folder")
    env = {**os.environ, "TMPDIR": tmpdir}
    proc = subprocess.run(
        [*CLI, "run", str(NOMINAL), *SHORT, "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 1, proc.stderr
    line = one_line(proc.stderr)
    assert f"TMPDIR={tmpdir}" in line
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------------
# A stdout that fails (not a closed pipe): the work is done, one line, exit 1
# ---------------------------------------------------------------------------


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.slow
def test_a_full_stdout_is_named_and_every_controller_is_still_written(tmp_path: Path) -> None:
    with open("/dev/full", "w") as full:
        proc = subprocess.run(
            [*CLI, "run", str(NOMINAL), *SHORT, "--out", "o"],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
            cwd=tmp_path,
        )
    assert proc.returncode == 1
    line = one_line(proc.stderr)
    assert "standard output" in line and "ENOSPC" in line
    for name in ("paper-desired", "paper-actual", "mpc"):
        assert (tmp_path / "o" / "paper_nominal" / name / "metrics.json").is_file()


# ---------------------------------------------------------------------------
# A dependency's log file: never in the current folder
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("override", ["plant.params.mo=1e300", "plant.params.b1=1e250"])
@pytest.mark.slow
def test_a_mujoco_warning_writes_no_log_file_outside_out(tmp_path: Path, override: str) -> None:
    pytest.importorskip("mujoco")
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    proc = subprocess.run(
        [
            *CLI,
            "run",
            str(ROOT / "configs" / "paper_nominal_mujoco.yaml"),
            "--controller",
            "paper-desired",
            *SHORT,
            "--set",
            override,
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )
    assert "Traceback" not in proc.stderr
    assert list(cwd.iterdir()) == []
    assert "WARNING" not in proc.stdout


# ---------------------------------------------------------------------------
# plot: an input larger than any run is refused; a huge run draws in bounded memory
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("steps", [3, 50, 777])
def test_plot_refuses_a_trajectory_larger_than_any_run_writes(tmp_path: Path, steps: int) -> None:
    from mpc_push.reporting.run_plots import REQUIRED_COLUMNS

    folder = tmp_path / "s" / "c"
    folder.mkdir(parents=True)
    header = list(dict.fromkeys(["t", *REQUIRED_COLUMNS]))
    row = ",".join(["-1.2345678901234567e-300"] * len(header))
    (folder / "trajectory.csv").write_text(",".join(header) + "\n" + (row + "\n") * (steps + 3))
    env = {**os.environ, "MPC_PUSH_MAX_STEPS": str(steps)}
    res = invoke("plot", str(folder), "--out", str(tmp_path / "figs"), env=env)
    assert res.exit_code == 2, res.output
    assert "than any trajectory.csv mpc-push writes" in one_line(res.output)
    assert not (tmp_path / "figs").exists()


@pytest.mark.parametrize("n", [10, 4_001, 123_457])
@pytest.mark.parametrize("buckets", [7, 100, 2000])
def test_the_plotted_envelope_keeps_every_extreme_and_is_bounded(n: int, buckets: int) -> None:
    from mpc_push.reporting.run_plots import envelope

    rng = np.random.default_rng(n + buckets)
    cols = {"t": np.arange(n) * 1e-3, "a": rng.standard_normal(n), "b": np.cumsum(rng.standard_normal(n))}
    cols["a"][rng.integers(n)] = 50.0  # a one-sample spike
    kept = envelope(cols, buckets)
    per_bucket = 2 * len(cols) + 1  # the first row, and each column's minimum and maximum
    if n <= buckets * per_bucket:
        assert len(kept["t"]) == n
    else:  # and the tail of fewer than ``buckets`` rows after the last whole bucket
        assert len(kept["t"]) <= buckets * per_bucket + buckets
    assert np.all(np.diff(kept["t"]) > 0)  # rows in time order, aligned across columns
    for name in ("a", "b"):
        assert kept[name].max() == cols[name].max() and kept[name].min() == cols[name].min()
    assert kept["t"][0] == cols["t"][0] and kept["t"][-1] == cols["t"][-1]


@pytest.mark.parametrize("n", [50, 9_999, 200_000])
def test_separation_spans_cover_every_separated_sample_in_few_spans(n: int) -> None:
    from mpc_push.reporting.run_plots import separation_spans

    rng = np.random.default_rng(n)
    t = np.arange(n) * 1e-3
    sep = rng.random(n) < 0.5  # chatter: a span per sample without merging
    spans = separation_spans(t, sep, buckets=300)
    assert len(spans) <= 300 + 1
    starts, ends = np.array(spans).T
    inside = ((t[:, None] >= starts) & (t[:, None] < ends + 1e-12)).any(axis=1) if n <= 10_000 else None
    if inside is not None:
        assert inside[sep].all()


# ---------------------------------------------------------------------------
# Files a command writes by name: a symlink or a device there is refused, before any work
# ---------------------------------------------------------------------------


def _plant(kind: str, path: Path, victim: Path) -> None:
    if kind == "symlink":
        path.symlink_to(victim)
    elif kind == "fifo":
        os.mkfifo(path)
    else:
        _socket(path)


@pytest.mark.parametrize("kind", ["symlink", "fifo", "socket"])
@pytest.mark.parametrize("index", [0, 3, 7])
@pytest.mark.slow
def test_compare_refuses_a_non_regular_file_at_a_name_it_writes(
    tmp_path: Path, kind: str, index: int
) -> None:
    from mpc_push.reporting.compare import comparison_files

    victim = tmp_path / "victim.txt"
    victim.write_text("keep\n")
    folder = tmp_path / "out" / "paper_nominal"
    folder.mkdir(parents=True)
    names = comparison_files(["paper-desired", "mpc"])
    _plant(kind, folder / names[index % len(names)], victim)
    before = tree(tmp_path / "out")
    res = invoke(
        "compare", str(NOMINAL), *SHORT, "--controllers", "paper-desired,mpc", "--out", str(tmp_path / "out")
    )
    assert res.exit_code == 2, res.output
    assert "refusing to replace it" in one_line(res.output)
    assert tree(tmp_path / "out") == before and victim.read_text() == "keep\n"


@pytest.mark.slow
def test_comparison_files_are_the_files_compare_writes(tmp_path: Path) -> None:
    from mpc_push.reporting.compare import comparison_files

    names = ["paper-actual", "mpc"]
    res = invoke("compare", str(NOMINAL), *SHORT, "--controllers", ",".join(names), "--out", str(tmp_path))
    assert res.exit_code == 0, res.output
    files = {p.name for p in (tmp_path / "paper_nominal").iterdir() if p.is_file()}
    assert files == set(comparison_files(names))


@pytest.mark.parametrize("kind", ["symlink", "fifo", "socket"])
@pytest.mark.parametrize("command", ["plot", "animate"])
def test_plot_and_animate_refuse_a_non_regular_file_at_their_default_names(
    tmp_path: Path, kind: str, command: str
) -> None:
    from mpc_push.reporting.run_plots import PLOT_FILES

    assert (
        invoke(
            "run", str(NOMINAL), *SHORT, "--controller", "paper-desired", "--out", str(tmp_path / "o")
        ).exit_code
        == 0
    )
    run_dir = tmp_path / "o" / "paper_nominal" / "paper-desired"
    victim = tmp_path / "victim.txt"
    victim.write_text("keep\n")
    name = "animation.gif" if command == "animate" else PLOT_FILES[len(kind) % len(PLOT_FILES)]
    _plant(kind, run_dir / name, victim)
    before = tree(run_dir)
    res = invoke(command, str(run_dir))
    assert res.exit_code == 2, res.output
    assert "refusing to replace it" in one_line(res.output)
    assert tree(run_dir) == before and victim.read_text() == "keep\n"


@pytest.mark.parametrize("value", [",", "mpc,,paper-actual", " , mpc"])
def test_an_empty_controller_name_is_refused(tmp_path: Path, value: str) -> None:
    res = invoke("compare", str(NOMINAL), *SHORT, "--controllers", value, "--out", str(tmp_path / "o"))
    assert res.exit_code == 2 and "empty name" in one_line(res.output)
    assert not (tmp_path / "o").exists()


def test_click_usage_errors_are_one_line_naming_the_help() -> None:
    for args in (["run", str(NOMINAL), "--bogus"], ["sweep", "x.yaml", "--workers", "0"], ["nosuch"]):
        res = invoke(*args)
        assert res.exit_code == 2
        assert "--help" in one_line(res.output)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.parametrize("args", [["--version"], ["run", "--help"], ["schema"]])
@pytest.mark.slow
def test_a_full_stdout_is_named_for_every_command(tmp_path: Path, args: list[str]) -> None:
    with open("/dev/full", "w") as full:
        proc = subprocess.run([*CLI, *args], stdout=full, stderr=subprocess.PIPE, text=True, timeout=60)
    assert proc.returncode == 1
    assert "standard output" in one_line(proc.stderr)


@pytest.mark.parametrize(
    "exc",
    [
        MemoryError("Unable to allocate 85.4 MiB"),
        MemoryError(),
        OSError(28, "No space left on device", "/tmp"),
    ],
)
def test_a_machine_failure_in_a_sweep_run_is_lost_not_stored(monkeypatch, exc: BaseException) -> None:
    """Out of memory (or a full TMPDIR) is the machine's, not the run's: not stored, rerun next time."""
    from mpc_push.experiments import executors, runner

    def fail(*args, **kwargs):
        raise exc

    monkeypatch.setattr(runner, "run_controller", fail)
    out = executors.execute_run(NOMINAL.read_text(), "mpc")
    assert out.get("lost") is True and "rerun the sweep to retry" in out["error"]


@pytest.mark.parametrize("command", ["run", "compare"])
def test_out_of_memory_is_one_line_exit_1(tmp_path: Path, monkeypatch, command: str) -> None:
    from mpc_push.experiments import runner

    def fail(*args, **kwargs):
        raise MemoryError("Unable to allocate 85.4 MiB for an array with shape (4000, 2800)")

    monkeypatch.setattr(runner, "run_controller", fail)
    res = invoke(command, str(NOMINAL), *SHORT, "--out", str(tmp_path / "o"))
    assert res.exit_code == 1
    errors = [line for line in res.output.splitlines() if line.startswith("Error")]  # compare: progress too
    assert len(errors) == 1 and "out of memory" in errors[0] and "Traceback" not in res.output


@pytest.mark.parametrize("name", ["bad\nname", "tab\there", "cr\rx", "nl\n\nnl"])
def test_a_path_with_control_characters_is_shown_on_one_line(tmp_path: Path, name: str) -> None:
    for args in (
        ["validate", str(tmp_path / f"{name}.yaml")],
        ["run", str(NOMINAL), *SHORT, "--out", str(tmp_path / name / "x")],
        ["sweep-diff", str(tmp_path / name), str(tmp_path)],
        ["run", str(tmp_path / f"{name}.yaml"), "--out", str(tmp_path / "o")],
    ):
        res = invoke(*args)
        assert res.exit_code == 2, res.output
        assert res.output.count("\n") == 1 and "\r" not in res.output, repr(res.output)
    assert tree(tmp_path) == []


@pytest.mark.parametrize(
    "args",
    [
        ["run", str(NOMINAL), "--out", ""],
        ["compare", str(NOMINAL), "--out", ""],
        ["validate", ""],
        ["schema", "--out", ""],
        ["sweep-diff", "", "x"],
        ["plot", ""],
    ],
)
def test_an_empty_path_is_refused_not_read_as_the_current_folder(tmp_path: Path, args: list[str]) -> None:
    res = CliRunner().invoke(main, args, catch_exceptions=False)
    assert res.exit_code == 2
    assert "an empty path" in one_line(res.output)
