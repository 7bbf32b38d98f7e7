"""Output safety: names, containment, atomic replacement."""

import os
from pathlib import Path

import numpy as np
import pytest

from mpc_push.errors import OutputError
from mpc_push.experiments.outputs import atomic_dir, check_name, dumps_json, format_csv, inside


@pytest.mark.parametrize("bad", ["..", "a/b", "", "x y", "/abs", "a\\b", "é"])
def test_unsafe_names_are_refused(bad: str) -> None:
    with pytest.raises(OutputError, match=r"must match \[A-Za-z0-9_-\]\+"):
        check_name(bad)


def test_symlink_escape_is_refused(tmp_path: Path) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    root = tmp_path / "root"
    root.mkdir()
    (root / "evil").symlink_to(outside)
    with pytest.raises(OutputError, match="resolves outside the output folder"):
        inside(root, "evil", "run")
    assert inside(root, "good", "run") == root.resolve() / "good" / "run"


def test_atomic_dir_replaces_whole_and_keeps_old_on_failure(tmp_path: Path) -> None:
    target = tmp_path / "run"
    with atomic_dir(target) as d:
        (d / "a.csv").write_text("old")
        (d / "stale.txt").write_text("x")
    with pytest.raises(RuntimeError), atomic_dir(target) as d:
        (d / "a.csv").write_text("half")
        raise RuntimeError("interrupted")
    assert (target / "a.csv").read_text() == "old"  # untouched by the failed run
    with atomic_dir(target) as d:
        (d / "a.csv").write_text("new")
    assert sorted(os.listdir(target)) == ["a.csv"]  # replaced whole: no stale file mixed in
    assert (target / "a.csv").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no temporary leftovers


def test_csv_round_trips_exactly_and_json_has_no_nan() -> None:
    cols = {"t": np.array([0.0, 0.1, 1 / 3]), "F": np.array([np.pi, -1e-300, 2.5e10])}
    text = format_csv(cols)
    back = np.loadtxt(text.splitlines()[1:], delimiter=",")
    assert text.splitlines()[0] == "t,F"
    np.testing.assert_array_equal(back, np.column_stack([cols["t"], cols["F"]]))
    assert "NaN" not in dumps_json({"a": float("nan"), "b": [float("inf"), 1.0]})


def test_outputs_get_ordinary_permissions(tmp_path: Path) -> None:
    from mpc_push.experiments.outputs import write_text_atomic

    old = os.umask(0o022)
    try:
        with atomic_dir(tmp_path / "run") as d:
            write_text_atomic(d / "a.csv", "x\n")
    finally:
        os.umask(old)
    assert (tmp_path / "run").stat().st_mode & 0o777 == 0o755
    assert (tmp_path / "run" / "a.csv").stat().st_mode & 0o777 == 0o644
