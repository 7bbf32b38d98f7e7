"""Output folders are replaced with no window, concurrent writers serialise, stale temp folders go.

At every instant a reader sees either the whole old or the
whole new result, two writers of one folder never fail or mix, and hidden
folders left by killed writers are cleaned by the next write.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mpc_push.experiments.outputs import atomic_dir, write_text_atomic


def write_version(target: Path, version: int) -> None:
    with atomic_dir(target) as tmp:
        write_text_atomic(tmp / "a.txt", f"{version}\n")
        write_text_atomic(tmp / "b.txt", f"{version}\n")


def _read_at(dfd: int, name: str) -> str:
    fd = os.open(name, os.O_RDONLY, dir_fd=dfd)
    with os.fdopen(fd) as fh:
        return fh.read()


def writer(target: str, first: int, count: int) -> None:
    for v in range(first, first + count):
        write_version(Path(target), v)


@pytest.mark.slow
def test_replacement_leaves_no_window_and_concurrent_writers_serialise(tmp_path: Path) -> None:
    target = tmp_path / "out" / "run"
    write_version(target, 0)
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=writer, args=(str(target), 1000 * (i + 1), 60)) for i in range(2)]
    for p in procs:
        p.start()
    seen_missing = seen_mixed = checks = 0
    while any(p.is_alive() for p in procs) or checks < 50:
        checks += 1
        try:  # by path: the folder and its files are always there
            (target / "a.txt").read_text()
        except FileNotFoundError:
            seen_missing += 1
            continue
        try:  # through one folder handle: both files of one version, never a mix
            dfd = os.open(target, os.O_RDONLY)
        except FileNotFoundError:
            seen_missing += 1
            continue
        try:
            a, b = (_read_at(dfd, n) for n in ("a.txt", "b.txt"))
        except FileNotFoundError:
            continue  # this version was already replaced and removed while we read it
        finally:
            os.close(dfd)
        if a != b:
            seen_mixed += 1
    for p in procs:
        p.join()
        assert p.exitcode == 0  # neither writer failed (no "Directory not empty" from a lost race)
    assert seen_missing == 0 and seen_mixed == 0, (seen_missing, seen_mixed, checks)
    assert (target / "a.txt").read_text() in {"1059\n", "2059\n"}
    assert sorted(p.name for p in target.parent.iterdir()) == ["run"]  # no hidden leftovers


def test_stale_temp_folders_of_dead_writers_are_removed_live_ones_kept(tmp_path: Path) -> None:
    target = tmp_path / "run"
    write_version(target, 0)
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    dead_pid = int(dead.stdout)
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        stale = [
            tmp_path / f".run.tmp-{dead_pid}-x1",
            tmp_path / f".run.old-{dead_pid}-x2",
            tmp_path / ".run.old-abc",
        ]
        kept = tmp_path / f".run.tmp-{live.pid}-x3"
        for d in (*stale, kept):
            d.mkdir()
            (d / "f").write_text("half-written")
        write_version(target, 1)
        assert not any(d.exists() for d in stale)
        assert kept.exists()  # a concurrent writer's folder in progress is never touched
        assert (target / "a.txt").read_text() == "1\n"
    finally:
        live.kill()
        live.wait()


def test_a_failing_writer_leaves_the_old_result(tmp_path: Path) -> None:
    target = tmp_path / "run"
    write_version(target, 0)
    with pytest.raises(RuntimeError), atomic_dir(target) as tmp:
        write_text_atomic(tmp / "a.txt", "new\n")
        raise RuntimeError("simulated crash")
    assert (target / "a.txt").read_text() == "0\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses SIGKILL and Linux renameat2")
def test_sigkill_of_a_writer_at_random_points_never_hides_the_result(tmp_path: Path) -> None:
    """Writers killed at random instants: the folder is always whole, and the next write cleans up."""
    target = tmp_path / "run"
    write_version(target, 0)
    code = f"""
from pathlib import Path
from mpc_push.experiments.outputs import atomic_dir, write_text_atomic
target = Path({str(target)!r})
for v in range(1, 10**6):
    with atomic_dir(target) as tmp:
        write_text_atomic(tmp / "a.txt", f"{{v}}\\n")
        write_text_atomic(tmp / "b.txt", f"{{v}}\\n")
"""
    versions = set()
    for delay in (0.0, 0.013, 0.05, 0.11, 0.2):  # once the child is inside its write loop
        before = (target / "a.txt").read_text()
        p = subprocess.Popen([sys.executable, "-c", code])
        deadline = time.monotonic() + 120  # a loaded machine may take long to import
        while (target / "a.txt").read_text() == before and time.monotonic() < deadline:
            time.sleep(0.005)
        time.sleep(delay)
        p.kill()
        p.wait()
        a, b = (target / "a.txt").read_text(), (target / "b.txt").read_text()
        assert a == b
        versions.add(a)
    assert len(versions) > 1  # the writers really were killed mid-loop, at different versions
    write_version(target, 7)
    assert (target / "a.txt").read_text() == "7\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_before_swap_runs_under_the_lock_a_child_writer_takes(tmp_path: Path) -> None:
    """What compare reads of its folder (to carry it over) cannot change before its swap."""
    import fcntl

    target = tmp_path / "scenario"
    write_version(target, 0)
    seen = []

    def hook(tmp: Path) -> None:
        for folder in (target, tmp_path):  # a child's writer locks ``target``; a sibling's, the parent
            fd = os.open(folder, os.O_RDONLY)
            try:
                with pytest.raises(BlockingIOError):
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            finally:
                os.close(fd)
        seen.append(sorted(p.name for p in tmp.iterdir()))

    with atomic_dir(target, hook) as tmp:
        write_text_atomic(tmp / "a.txt", "1\n")
    assert seen == [["a.txt"]]
    assert (target / "a.txt").read_text() == "1\n"


@pytest.mark.slow
def test_compare_keeps_a_run_written_while_it_ran_and_names_one_it_replaces(tmp_path: Path) -> None:
    import time as _time

    from mpc_push.config.scenario import load_scenario
    from mpc_push.experiments.runner import run_controller, write_run
    from mpc_push.reporting.compare import write_comparison

    root = Path(__file__).resolve().parents[1]
    sc = load_scenario(root / "configs" / "paper_nominal.yaml", ["duration=0.07"])
    started = _time.time()
    ours = [run_controller(sc, name) for name in ("paper-desired", "mpc")]  # the comparison's runs
    other = load_scenario(root / "configs" / "paper_nominal.yaml", ["duration=0.05", "seed=9"])
    _time.sleep(0.01)
    write_run(run_controller(other, "paper-actual"), tmp_path)  # another command, meanwhile
    write_run(run_controller(other, "mpc"), tmp_path)
    notes: list[str] = []
    folder, _ = write_comparison(ours, tmp_path, started=started, notify=notes.append)
    assert "seed: 9" in (folder / "paper-actual" / "scenario.yaml").read_text()  # kept, not lost
    assert "seed: 9" not in (folder / "mpc" / "scenario.yaml").read_text()  # compare's own run
    assert len(notes) == 1 and str(folder / "mpc") in notes[0]
