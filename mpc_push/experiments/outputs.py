"""Safe, atomic output: nothing half-written, nothing outside ``--out``.

A run directory is assembled in a hidden temporary sibling and moved into
place with ``os.replace``; an existing directory of the same name is replaced
whole (never mixed with new files).  Every path component follows the name
rule of :mod:`mpc_push.config.names` (``[A-Za-z0-9_-]+``, at most 64
characters), and every path is checked to stay inside the output root after
resolving symlinks.

Output locations are checked before any work (:func:`check_output_root`): a
folder that cannot be made or written is an :class:`~mpc_push.errors.OutputError`
(a user error).  A write that fails afterwards (a full disk, an I/O error) is a
:class:`WriteError`: one message naming the path and the system's reason,
exit code 1 in the CLI, and the previous result left as it was.
"""

from __future__ import annotations

import datetime as _dt
import errno as _errno
import functools
import json
import math
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from mpc_push.config.names import NAME_RULE, is_name
from mpc_push.errors import OutputError


class WriteError(OutputError):
    """Writing results failed after the work was done (e.g. ``ENOSPC``); the old result is intact.

    Not the user's input but the machine: the CLI exits 1 (:attr:`exit_code`),
    where a refused input exits 2.
    """

    exit_code = 1
    reason: str
    """The system's text and the errno's name, e.g. ``No space left on device (ENOSPC)``."""

    def __init__(self, path: Path, exc: OSError | WriteError) -> None:
        self.path = path
        self.errno: int | None = exc.errno
        self.reason = exc.reason if isinstance(exc, WriteError) else _reason(exc)
        super().__init__(f"cannot write {path}: {self.reason}; the previous result there is unchanged")


def _reason(exc: OSError) -> str:
    """``No space left on device (ENOSPC)``: the system's text and the errno's name."""
    text = exc.strerror or str(exc) or type(exc).__name__
    name = _errno.errorcode.get(exc.errno) if exc.errno else None
    return f"{text} ({name})" if name else text


def check_output_root(out: Path, *, create_parents: bool = False, what: str = "--out") -> Path:
    """Check, before any work, that results can be written under ``out``; return it.

    ``out`` may not exist yet (it is created when the first result is
    written), but its parent must, unless ``create_parents`` (the commands'
    default folders); every existing part must be a folder, and the nearest
    existing folder must accept a new entry.  The last is tried for real: a
    hidden folder is made and removed at once, so it holds for every reason a
    write can be refused (permissions, a read-only mount, root or not).
    Nothing else is created.

    Raises
    ------
    OutputError
        Naming ``what`` (the option), the path and the reason.
    """
    out = Path(out)
    _check_lengths(out, what)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{what} {out}: exists and is not a folder")
    existing = out
    while not existing.exists():
        if existing.is_symlink():
            raise OutputError(f"{what} {out}: {existing} is a broken symlink")
        existing = existing.parent
    if not existing.is_dir():
        raise OutputError(f"{what} {out}: {existing} is a file, not a folder")
    if existing != out and existing != out.parent and not create_parents:
        raise OutputError(f"{what} {out}: its parent folder {out.parent} does not exist (create it first)")
    try:
        probe = tempfile.mkdtemp(prefix=".mpc-push-probe-", dir=existing)
        os.rmdir(probe)
    except OSError as exc:
        raise OutputError(f"{what} {out}: cannot write in {existing}: {_reason(exc)}") from None
    return out


#: Characters the commands may add below an output root: ``<scenario>/<controller>/`` (names of
#: at most 64 characters), a hidden ``.<name>.tmp-<pid>-<random>`` sibling and a file name.
WRITTEN_BELOW_ROOT = 2 * (64 + 1) + 96


def _limit(folder: Path, name: str, fallback: int) -> int:
    """``os.pathconf`` of the nearest existing folder, or ``fallback`` where it has no answer."""
    while not os.path.exists(folder) and folder != folder.parent:
        folder = folder.parent
    try:
        return int(os.pathconf(folder, name))
    except (OSError, ValueError):
        return fallback


def _check_lengths(out: Path, what: str) -> None:
    """Refuse, before any work, a path the file system will refuse (``ENAMETOOLONG``) later."""
    from mpc_push.config.safe_yaml import excerpt

    name_max = _limit(out, "PC_NAME_MAX", 255)
    for part in out.parts:
        size = len(os.fsencode(part))
        if size > name_max:
            raise OutputError(
                f"{what}: the name {excerpt(part, 40)} is {size} bytes, more than this file system's "
                f"limit of {name_max}"
            )
    path_max = _limit(out, "PC_PATH_MAX", 4096)
    size = len(os.fsencode(os.path.abspath(out))) + WRITTEN_BELOW_ROOT
    if size > path_max:
        raise OutputError(
            f"{what}: the path is too long: its results would need paths of up to {size} bytes, "
            f"more than this file system's limit of {path_max}"
        )


def check_output_file(path: Path, *, what: str = "--out") -> Path:
    """Check, before any work, that a file can be written at ``path``; return it.

    Its folder must exist and accept a new entry (as :func:`check_output_root`
    checks it); ``path`` is new or a regular file (it is replaced): a folder, a
    symlink, a device, a pipe or a socket is refused, never replaced.
    """
    import stat

    path = Path(path)
    _check_lengths(path, what)
    try:
        mode = os.lstat(path).st_mode
    except (FileNotFoundError, NotADirectoryError):
        mode = None  # the folder checks below name the part that is missing or a file
    except OSError as exc:
        raise OutputError(f"{what} {path}: {_reason(exc)}") from None
    if mode is not None and stat.S_ISLNK(mode):
        raise OutputError(f"{what} {path}: is a symlink; refusing to replace it")
    if mode is not None and stat.S_ISDIR(mode):
        raise OutputError(f"{what} {path}: is a folder, not a file")
    if mode is not None and not stat.S_ISREG(mode):
        raise OutputError(f"{what} {path}: is a device, pipe or socket, not a file; refusing to replace it")
    parent = path.parent
    if not parent.exists():
        raise OutputError(f"{what} {path}: its folder {parent} does not exist (create it first)")
    check_output_root(parent, what=f"{what} {path}:")
    return path


def check_name(name: str, what: str = "name") -> str:
    """Return ``name`` if it follows the name rule (a safe path component), else raise OutputError."""
    if not is_name(name):
        raise OutputError(f"{what} must match {NAME_RULE}, got {name!r}")
    return name


def inside(root: Path, *parts: str) -> Path:
    """``root/parts...``, refusing anything that resolves outside ``root``."""
    for p in parts:
        check_name(p, "output path component")
    root_r = root.resolve()
    target = root_r.joinpath(*parts)
    resolved = target.resolve()
    if resolved != root_r and root_r not in resolved.parents:
        raise OutputError(f"{target} resolves outside the output folder {root_r}")
    return target


def check_targets(root: Path, scenario: str, controllers: Sequence[str], files: Sequence[str] = ()) -> None:
    """Before any work: every folder a run or a comparison will replace can be replaced.

    ``root/<scenario>`` and ``root/<scenario>/<controller>`` for each controller must
    stay inside ``root`` after resolving symlinks and must not be symlinks themselves
    (:func:`atomic_dir` refuses to replace a symlink at write time too), so a refusal
    comes before anything is simulated or written, not after some results are.
    ``files``: names the command writes into ``root/<scenario>`` (a comparison's
    report and figures); each that exists must be a regular file.
    """
    import stat

    paths = [(scenario,), *((scenario, c) for c in controllers)]
    for parts in paths:
        target = inside(root, *parts)
        if target.is_symlink():
            raise OutputError(f"{Path(root).joinpath(*parts)} is a symlink; refusing to write through it")
    for name in files:  # the files written into root/<scenario>: replaced only if regular ones
        path = Path(root) / scenario / name
        try:
            mode = os.lstat(path).st_mode
        except OSError:
            continue
        if not stat.S_ISREG(mode):
            kind = "a symlink" if stat.S_ISLNK(mode) else "not a regular file"
            raise OutputError(f"{path} is {kind}; refusing to replace it")


@contextmanager
def atomic_dir(target: Path, before_swap: Callable[[Path], None] | None = None) -> Iterator[Path]:
    """Yield a temporary folder; on success it replaces ``target`` whole, with no window.

    * The new folder is assembled in a hidden sibling ``.<name>.tmp-<pid>-*``.
    * On success it takes ``target``'s place in one step: an atomic exchange of
      the two folders (Linux ``renameat2(RENAME_EXCHANGE)``), so at every instant
      ``target`` is either the whole old or the whole new result; the old one,
      now in the hidden sibling, is removed afterwards.  Where the exchange is
      not available (another OS or file system) the old folder is first moved
      aside, which leaves a short window in which ``target`` is absent.
    * The swap runs under an exclusive lock on the parent folder, so two
      writers of one folder never interleave: the last to finish wins and
      neither fails.
    * Hidden ``.tmp-``/``.old-`` siblings left by interrupted writers (their
      process is gone) are removed at the next swap.

    * ``before_swap(tmp)``, if given, runs just before the swap with the
      parent's lock held and ``target``'s own lock too (the lock a writer of
      ``target/<child>`` takes): what it reads of ``target`` (``compare``
      carries over the folders of other commands) cannot change until the
      swap, so a child folder written meanwhile is either carried over or
      written after the swap, never lost.

    On an exception the temporary folder is removed and ``target`` is left as
    it was; an ``OSError`` of the writes (a full disk) becomes a
    :class:`WriteError` naming ``target``.
    """
    made = [p for p in reversed(target.parents) if not p.exists()]  # removed again on a failure
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-{os.getpid()}-", dir=target.parent))
    except OSError as exc:
        _remove_empty(made)
        raise WriteError(target, exc) from None
    try:
        yield tmp
    except (OSError, WriteError) as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(made)
        raise WriteError(target, exc) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    try:
        with _locked(target.parent), _locked_if_folder(target if before_swap is not None else None):
            if target.is_symlink():
                raise OutputError(f"{target} is a symlink; refusing to replace it")
            if before_swap is not None:
                before_swap(tmp)
            _chmod_public(tmp, 0o777)
            if not target.exists():
                os.replace(tmp, target)
            elif not _exchange(tmp, target):
                old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-{os.getpid()}-", dir=target.parent))
                os.replace(target, old / "x")
                os.replace(tmp, target)
                shutil.rmtree(old, ignore_errors=True)
            # after an exchange ``tmp`` holds the old result
            shutil.rmtree(tmp, ignore_errors=True)
            _remove_stale(target)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise WriteError(target, exc) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders a failed write created, innermost first, where they are still empty."""
    for folder in reversed(folders):
        try:
            folder.rmdir()
        except OSError:
            return


@contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """An exclusive ``flock`` on ``folder`` itself (no lock file left behind); a no-op without fcntl."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


@contextmanager
def _locked_if_folder(folder: Path | None) -> Iterator[None]:
    """:func:`_locked` on ``folder`` if it is an existing folder (not a symlink); else nothing."""
    if folder is None or folder.is_symlink() or not folder.is_dir():
        yield
        return
    with _locked(folder):
        yield


_RENAME_EXCHANGE = 2  # linux/fs.h
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two existing paths (Linux >= 3.15, glibc >= 2.28); ``False`` if unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes
    import errno

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    rc = renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _remove_stale(target: Path) -> None:
    """Remove ``.<name>.tmp-<pid>-*`` / ``.<name>.old-<pid>-*`` siblings whose writer process is gone."""
    for kind in ("tmp", "old"):
        for path in target.parent.glob(f".{target.name}.{kind}-*"):
            pid_text = path.name[len(f".{target.name}.{kind}-") :].split("-", 1)[0]
            if not pid_text.isdigit() or not _alive(int(pid_text)):
                shutil.rmtree(path, ignore_errors=True)


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        return True
    return True


def write_text_atomic(path: Path, text: str | Iterable[str]) -> None:
    """Write ``text`` (a string, or its pieces in order) to ``path`` via a temporary file and a rename.

    Raises :class:`WriteError` (``path`` unchanged) when the system refuses a write.
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    except OSError as exc:
        raise WriteError(path, exc) from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            if isinstance(text, str):
                fh.write(text)
            else:
                for piece in text:
                    fh.write(piece)
        _chmod_public(Path(tmp), 0o666)
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise WriteError(path, exc) from None
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _chmod_public(path: Path, mode: int) -> None:
    """tempfile creates 0600 files and 0700 folders; give results the usual umask modes."""
    os.chmod(path, mode & ~_umask())


def _json_default(obj: Any) -> Any:
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _clean(value: Any) -> Any:
    """NaN/inf are not JSON: write them as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def dumps_json(data: Any) -> str:
    return json.dumps(_clean(data), indent=2, sort_keys=True, default=_json_default) + "\n"


#: Rows of ``trajectory.csv`` formatted at a time (:func:`iter_csv`): about 1.7 MB of text at the
#: 60 columns of an estimating run, whatever the run's length.
CSV_CHUNK_ROWS = 1024


def iter_csv(columns: Mapping[str, np.ndarray], chunk: int = CSV_CHUNK_ROWS) -> Iterator[str]:
    """:func:`format_csv`'s text in pieces: the header line, then ``chunk`` rows at a time.

    Only one chunk of rows is held as text, so a long run's CSV is written
    in bounded memory (:func:`write_text_atomic` takes the pieces).
    """
    if chunk < 1:
        raise ValueError(f"chunk: expected >= 1 rows, got {chunk!r}")
    names = list(columns)
    yield ",".join(names) + "\n"
    rows = len(columns[names[0]]) if names else 0
    for start in range(0, rows, chunk):
        block = np.column_stack([np.asarray(columns[c][start : start + chunk], dtype=float) for c in names])
        # tolist() gives Python floats: repr() of each is the shortest round-trip text
        yield "".join([",".join(map(repr, row)) + "\n" for row in block.tolist()])


def format_csv(columns: Mapping[str, np.ndarray]) -> str:
    """CSV text with a header; floats in ``repr`` precision (round-trip exact)."""
    return "".join(iter_csv(columns))


def git_commit(path: Path | None = None) -> str | None:
    """The git commit of the source tree (with ``-dirty``), or ``None``.

    Asked of git once per folder and process (a ``compare`` writes a manifest
    per run, each naming the commit): the code a process runs is the code it
    imported, whatever is committed meanwhile.
    """
    return _git_commit((path or Path(__file__).resolve().parent).resolve())


@functools.lru_cache(maxsize=8)
def _git_commit(here: Path) -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return out + ("-dirty" if dirty else "") if out else None


#: Every installed distribution that can move a number in a result or that renders one:
#: the interpreter is recorded as ``python``. An optional one that is absent is
#: recorded as ``"not installed"``, so a manifest always names the same keys.
VERSIONED_PACKAGES: tuple[str, ...] = (
    "mpc-push",
    "numpy",
    "scipy",
    "osqp",
    "daqp",
    "cvxpy",
    "mujoco",
    "dask",
    "distributed",
    "pydantic",
    "PyYAML",
    "click",
    "matplotlib",
    "rich",
)


def package_versions() -> dict[str, str]:
    """The Python version and the version of every package in :data:`VERSIONED_PACKAGES`."""
    out = {"python": platform.python_version()}
    for pkg in VERSIONED_PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


@functools.lru_cache(maxsize=1)
def cpu_model() -> str:
    """The CPU's model and the machine's architecture, e.g. ``AMD EPYC (x86_64)``; no host name, no path.

    The model is ``/proc/cpuinfo``'s first ``model name`` on Linux, the
    ``machdep.cpu.brand_string`` sysctl on macOS, else what
    :func:`platform.processor` says; ``unknown`` when none says anything.
    Results that run an MPC whose QP solves stop at the iteration limit
    reproduce only within a tolerance on another CPU (docs/reproducibility.md).
    """
    name = ""
    if sys.platform.startswith("linux"):
        try:
            with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
                for line in fh:
                    key, _, value = line.partition(":")
                    if key.strip() == "model name":
                        name = value.strip()
                        break
        except OSError:
            pass
    elif sys.platform == "darwin":
        try:
            name = subprocess.run(
                ["sysctl", "-n", "machdep.cpu.brand_string"], capture_output=True, text=True, timeout=5
            ).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            pass
    name = " ".join((name or platform.processor() or "unknown").split())
    machine = platform.machine()
    return f"{name} ({machine})" if machine and machine not in name else name


def typed_command(argv: Sequence[str] | None = None) -> str:
    """The command line as the user typed it, with no path of this machine.

    The program is named by its base name (``mpc-push``), or as
    ``python -m mpc_push`` when it ran as a module; the arguments are kept as
    given (relative paths stay relative) and quoted for a POSIX shell.
    """
    argv = list(sys.argv if argv is None else argv)
    if not argv:
        return ""
    prog = Path(argv[0]).name
    if prog in ("__main__.py", "-m", "-c") or prog.startswith("python"):
        prog = "python -m mpc_push"
    return " ".join([prog, *(shlex.quote(a) for a in argv[1:])])


def manifest(seed: int, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """What is needed to reproduce a run: versions, commit, seed, platform, CPU, command line."""
    data: dict[str, Any] = {
        "seed": seed,
        "git_commit": git_commit(),
        "versions": package_versions(),
        "platform": platform.platform(),
        "cpu": cpu_model(),
        "command": typed_command(),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    if extra:
        data.update(extra)
    return data
