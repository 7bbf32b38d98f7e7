"""The run store of a sweep: one SQLite file, ``OUT/<name>/runs.sqlite``.

One row per run, keyed by the run id
(:func:`~mpc_push.experiments.sweep_definition.run_hash`): storing a run again
replaces its row, so a run is never present twice.  Rows are appended in
batches, each one transaction (all of the batch or none of it, also when the
process is killed); the file is in WAL mode, so a reader (pandas, polars,
the ``sqlite3`` shell) may query it while a sweep writes.

Several writers (processes or connections) may share one store: the tables
are created in one transaction (``IF NOT EXISTS``), and each batch re-reads
the metric columns and metric sets under the write lock before it adds to
them.  A writer that finds the store locked by another process for more than
a second says so once (``notify``), waits up to :func:`lock_timeout` seconds
in all, then raises :class:`StoreLockedError` with nothing of its own written.
The file and its ``-wal``/``-shm``/``-journal`` companions are never followed
through a symlink: a symlink at any of those names is refused, the file is
opened with ``O_NOFOLLOW`` before SQLite opens it, and checked again after.

Tables (``docs/sweeps.md`` shows how to read them):

``runs``
    ``run_id`` (primary key), ``code_id`` (the code that computed it,
    :mod:`mpc_push.experiments.identity`), ``sweep``, ``controller``, ``seed``,
    ``point`` (JSON object: axis key -> value), ``status`` (``ok``/``error``),
    ``error``, ``executor``, ``created_utc``, ``git_commit``, ``metric_set`` (which metrics
    the run has), ``scenario`` (the resolved scenario YAML, zlib-compressed
    against the dictionary ``scenario_dict``; :meth:`RunStore.scenario`).
``metrics``
    ``run_id`` and one ``REAL`` column per metric name (added as new names
    appear); ``NULL`` is a missing or non-finite value.
``runs_table``
    A view: ``runs`` without the compressed scenario, joined with ``metrics``.
``code``
    One row per code identity: ``code_id``, version, source hash, git commit,
    dirty flag, package versions (JSON).
``metric_sets``, ``scenario_dicts``, ``meta``
    Bookkeeping: the metric names of each run shape (so a metric that is
    present but ``None`` stays distinct from an absent one), the compression
    dictionaries, the schema version.
"""

from __future__ import annotations

import errno
import itertools
import json
import math
import os
import sqlite3
import stat
import time
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from hashlib import sha256
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar

from mpc_push.errors import ConfigError, OutputError

__all__ = [
    "STORE_FILE",
    "STORE_LOCK_TIMEOUT",
    "STORE_LOCK_TIMEOUT_ENV",
    "RunRecord",
    "RunStore",
    "StoreLockedError",
    "StoredResult",
    "env_seconds",
    "lock_timeout",
    "refuse_symlink",
]

STORE_FILE = "runs.sqlite"
"""The store's file name inside ``OUT/<name>/``."""

STORE_COMPANIONS = ("-wal", "-shm", "-journal")
"""Suffixes of the files SQLite keeps next to the store (``runs.sqlite-wal`` ...)."""

STORE_LOCK_TIMEOUT = 60.0
"""Seconds a writer waits for a store another process holds locked (default of :func:`lock_timeout`)."""

STORE_LOCK_TIMEOUT_ENV = "MPC_PUSH_STORE_LOCK_TIMEOUT"
"""Environment variable: seconds to wait for a locked store (default :data:`STORE_LOCK_TIMEOUT`)."""

_BUSY_STEP = 1.0  # SQLite's own busy wait per attempt [s]: a shorter lock is waited for silently


def env_seconds(var: str, default: float) -> float:
    """A positive number of seconds from the environment variable ``var``, else ``default``.

    Raises
    ------
    ConfigError
        The variable is set to anything but a finite number > 0 (one line naming it).
    """
    text = os.environ.get(var)
    if text is None or not text.strip():
        return default
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(
            f"expected a positive number of seconds, got {text[:40]!r}", source=f"environment variable {var}"
        )
    return value


def lock_timeout() -> float:
    """Seconds to wait for a locked store: ``MPC_PUSH_STORE_LOCK_TIMEOUT`` or :data:`STORE_LOCK_TIMEOUT`."""
    return env_seconds(STORE_LOCK_TIMEOUT_ENV, STORE_LOCK_TIMEOUT)


def refuse_symlink(path: Path) -> None:
    """Raise OutputError if ``path`` is a symlink (a write there would go wherever it points)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise OutputError(f"cannot check {path}: {exc.strerror or exc}") from None
    if stat.S_ISLNK(st.st_mode):
        try:
            target = os.readlink(path)
        except OSError:
            target = "?"
        raise OutputError(
            f"{path} is a symlink (to {target}); refusing to write through it: remove it, "
            "or choose another --out"
        )


SCHEMA_VERSION = "1"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS code (
    code_id TEXT PRIMARY KEY, version TEXT, source_hash TEXT, git_commit TEXT, dirty INTEGER,
    details TEXT);
CREATE TABLE IF NOT EXISTS metric_sets (id INTEGER PRIMARY KEY, names TEXT NOT NULL UNIQUE);
CREATE TABLE IF NOT EXISTS scenario_dicts (id TEXT PRIMARY KEY, data BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    run_id TEXT PRIMARY KEY,
    code_id TEXT NOT NULL REFERENCES code(code_id),
    sweep TEXT NOT NULL,
    controller TEXT NOT NULL,
    seed INTEGER NOT NULL,
    point TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('ok', 'error')),
    error TEXT NOT NULL,
    executor TEXT,
    created_utc TEXT,
    git_commit TEXT,
    metric_set INTEGER NOT NULL REFERENCES metric_sets(id),
    scenario_dict TEXT REFERENCES scenario_dicts(id),
    scenario BLOB NOT NULL);
CREATE INDEX IF NOT EXISTS runs_code ON runs(code_id);
CREATE TABLE IF NOT EXISTS metrics (run_id TEXT PRIMARY KEY);
"""

_RUN_COLUMNS: tuple[str, ...] = ("run_id", "sweep", "controller", "seed", "point", "status", "error")
_RUN_COLUMNS += ("code_id", "executor", "created_utc", "git_commit")


@dataclass(frozen=True)
class RunRecord:
    """One finished run as stored: labels, outcome, the scenario and where it ran."""

    run_id: str
    code_id: str
    sweep: str
    controller: str
    seed: int
    point: dict[str, Any]
    status: str
    error: str
    metrics: dict[str, float | None]
    scenario_yaml: str
    executor: str
    created_utc: str
    git_commit: str | None  # with "-dirty" for uncommitted changes


@dataclass(frozen=True)
class StoredResult:
    """What a summary needs of a stored run."""

    status: str
    error: str
    metrics: dict[str, float | None]
    code_id: str
    git_commit: str | None


#: SQLite's codes for the machine failing, not the file being wrong: the stored runs are
#: fine, the disk (or its permissions) is not.
_MACHINE_ERRORS = frozenset({"SQLITE_FULL", "SQLITE_IOERR", "SQLITE_READONLY", "SQLITE_CANTOPEN"})


class StoreWriteError(OutputError):
    """The run store could not be written (a full disk, an I/O error): exit 1, the stored runs kept."""

    exit_code = 1


class StoreLockedError(OutputError):
    """Another process held the store locked for longer than the wait: exit 1, nothing of this
    writer's half-written (the batch it was storing is not stored; the runs stored before are)."""

    exit_code = 1


def _busy(exc: sqlite3.Error) -> bool:
    name = getattr(exc, "sqlite_errorname", "")
    return name.startswith(("SQLITE_BUSY", "SQLITE_LOCKED")) or "database is locked" in str(exc)


_T = TypeVar("_T")

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


def _open_regular(path: Path, *, required: bool) -> tuple[int, int] | None:
    """Open (create) ``path`` without following a symlink; ``(st_dev, st_ino)`` of the regular file.

    A file that cannot be opened for writing is opened read-only (a store on a read-only
    mount is read); one that cannot be opened at all is an OutputError when ``required``,
    else ``None``.
    """
    fd = None
    for flags in (os.O_RDWR | os.O_CREAT, os.O_RDONLY):
        try:  # the umask applies; O_NONBLOCK: a FIFO there does not block the open
            fd = os.open(path, flags | _NOFOLLOW | os.O_NONBLOCK, 0o666)
            break
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                refuse_symlink(path)  # a symlink made since the first check
            error = exc
    if fd is None:
        if not required:
            return None
        raise OutputError(f"cannot open the run store {path}: {_os_reason(error)}") from None
    try:
        st = os.fstat(fd)
    finally:
        os.close(fd)
    if not stat.S_ISREG(st.st_mode):
        raise OutputError(f"{path} is not a regular file; delete it or choose another --out")
    return st.st_dev, st.st_ino


def _os_reason(exc: OSError) -> str:
    name = errno.errorcode.get(exc.errno or 0)
    return f"{exc.strerror or exc} ({name})" if name else str(exc.strerror or exc)


def _machine_error(path: Path, exc: sqlite3.Error) -> StoreWriteError | None:
    """A :class:`StoreWriteError` when ``exc`` is the machine's fault, else ``None``."""
    name = getattr(exc, "sqlite_errorname", "")
    if not (name in _MACHINE_ERRORS or name.startswith("SQLITE_IOERR")):
        return None
    return StoreWriteError(
        f"cannot write the run store {path}: {exc} ({name}); the runs stored before are kept: "
        "free the space (or fix the permissions) and rerun the same command to resume"
    )


def _quote(name: str) -> str:
    return '"' + name.replace('"', '""') + '"'


class RunStore:
    """A sweep's SQLite run store (see the module docstring); a context manager.

    Parameters
    ----------
    path : Path
        The file; created with its tables when missing.  Neither it nor its
        ``-wal``/``-shm``/``-journal`` companions may be a symlink.
    lock_timeout : float, optional
        Seconds to wait for a store another process holds locked (default
        :func:`lock_timeout`).
    notify : callable, optional
        ``notify(line)`` is told once per wait that the store is locked.

    Raises
    ------
    OutputError
        The file is not a run store of this schema, cannot be opened, or is a
        symlink; :class:`StoreLockedError` when it stayed locked.
    """

    def __init__(
        self,
        path: Path,
        *,
        lock_timeout: float | None = None,
        notify: Callable[[str], None] | None = None,
    ) -> None:
        self.path = Path(path)
        self.lock_timeout = (
            env_seconds(STORE_LOCK_TIMEOUT_ENV, STORE_LOCK_TIMEOUT)
            if lock_timeout is None
            else float(lock_timeout)
        )
        self._notify = notify
        self._sets: dict[str, int] = {}
        self._metric_columns: set[str] = set()
        self._dicts: dict[str, bytes] = {}
        identity = self._open_nofollow()
        try:
            self._db = sqlite3.connect(
                self.path, timeout=min(_BUSY_STEP, self.lock_timeout), isolation_level=None
            )
        except sqlite3.DatabaseError as exc:
            raise self._unreadable(exc) from None
        try:
            self._check_same_file(identity)
            self._setup()
        except BaseException:
            self._db.close()
            raise

    def _open_nofollow(self) -> tuple[int, int]:
        """Refuse symlinks at the store's names; open (create) the file, then the WAL's
        companions, with ``O_NOFOLLOW``, so SQLite finds regular files there; return the
        file's ``(st_dev, st_ino)``."""
        companions = [self.path.with_name(self.path.name + s) for s in STORE_COMPANIONS]
        for name in (self.path, *companions):
            refuse_symlink(name)
        identity = _open_regular(self.path, required=True)
        for name in companions[:2]:  # -wal, -shm: SQLite creates them at its first write
            _open_regular(name, required=False)
        assert identity is not None
        return identity

    def _check_same_file(self, identity: tuple[int, int]) -> None:
        """The file SQLite opened is the one checked: not swapped for a symlink in between."""
        refuse_symlink(self.path)
        st = os.lstat(self.path)
        if (st.st_dev, st.st_ino) != identity:
            raise OutputError(f"{self.path} was replaced while it was being opened; rerun the command")

    def _unreadable(self, exc: BaseException) -> OutputError:
        if isinstance(exc, sqlite3.Error):
            machine = _machine_error(self.path, exc)
            if machine is not None:
                return machine
        return OutputError(
            f"{self.path} is not a readable run store ({exc}); delete it or choose another --out"
        )

    def _setup(self) -> None:
        """WAL mode, the tables (created once, in one transaction), the caches, the view."""
        try:
            self._retry(lambda: self._db.execute("PRAGMA journal_mode=WAL"), "open")
            self._db.execute("PRAGMA synchronous=NORMAL")  # WAL: never corrupt; a power cut may lose a batch
            version = self._retry(self._schema_version, "open")
            if version is None:
                self._retry(self._create_schema, "create")
                version = self._retry(self._schema_version, "open")
            if version != SCHEMA_VERSION:
                raise OutputError(
                    f"{self.path} is a run store of schema {version}, this mpc-push reads {SCHEMA_VERSION}: "
                    "delete it to recompute, or choose another --out"
                )
            self._retry(self._reload, "open")
            if self._retry(self._view_sql, "open") != self._wanted_view():
                self._retry(self._replace_view, "create")
        except sqlite3.DatabaseError as exc:
            raise self._unreadable(exc) from None

    def _schema_version(self) -> str | None:
        try:
            row = self._db.execute("SELECT value FROM meta WHERE key = 'schema'").fetchone()
        except sqlite3.OperationalError as exc:
            if _busy(exc) or "no such table" not in str(exc):
                raise
            return None
        return None if row is None else str(row[0])

    def _create_schema(self) -> None:
        db = self._db
        try:
            db.executescript(
                f"BEGIN IMMEDIATE;{_SCHEMA}"
                f"INSERT OR IGNORE INTO meta VALUES ('schema', '{SCHEMA_VERSION}');COMMIT;"
            )
        except BaseException:
            if db.in_transaction:
                db.execute("ROLLBACK")
            raise

    def _retry(self, op: Callable[[], _T], what: str) -> _T:
        """``op()``, again while the store is locked by another process, up to ``lock_timeout`` s."""
        deadline: float | None = None
        while True:
            try:
                return op()
            except sqlite3.OperationalError as exc:
                if not _busy(exc):
                    raise
                if self._db.in_transaction:
                    self._db.execute("ROLLBACK")
                now = time.monotonic()
                if deadline is None:
                    deadline = now + max(0.0, self.lock_timeout - _BUSY_STEP)
                    if self._notify is not None:
                        self._notify(
                            f"{self.path} is locked by another process; waiting up to {self.lock_timeout:g} s"
                        )
                if now >= deadline:
                    raise self._locked(what) from None
                time.sleep(min(0.05, max(0.0, deadline - now)))

    def _locked(self, what: str) -> StoreLockedError:
        kept = {
            "open": "nothing was written",
            "create": "nothing was written",
            "code": "nothing was written",
            "append": "this batch of runs is not stored, the runs stored before are kept",
        }[what]
        return StoreLockedError(
            f"{self.path} stayed locked by another process for {self.lock_timeout:g} s; {kept}: rerun "
            f"the same command when it is released ({STORE_LOCK_TIMEOUT_ENV} sets the wait)"
        )

    # -- lifetime -----------------------------------------------------------

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> RunStore:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # -- writing ------------------------------------------------------------

    def register_code(self, identity: dict[str, Any], details: dict[str, Any]) -> None:
        """Record a code identity (``CodeIdentity.as_dict()``) and, e.g., package versions."""
        row = (
            identity["code_id"],
            identity["version"],
            identity["source_hash"],
            identity["git_commit"],
            None if identity["dirty"] is None else int(identity["dirty"]),
            json.dumps(details, sort_keys=True),
        )
        self._write(
            lambda: self._db.execute("INSERT OR REPLACE INTO code VALUES (?, ?, ?, ?, ?, ?)", row), "code"
        )

    def scenario_dictionary(self, text: str) -> str:
        """Register ``text`` (a typical scenario of the sweep) as a compression dictionary; its id."""
        data = text.encode()
        key = sha256(data).hexdigest()[:16]
        self._write(
            lambda: self._db.execute("INSERT OR IGNORE INTO scenario_dicts VALUES (?, ?)", (key, data)),
            "code",
        )
        self._dicts[key] = data
        return key

    def append(self, records: Sequence[RunRecord], scenario_dict: str | None = None) -> None:
        """Store ``records`` in one transaction, replacing stored rows of the same run ids."""
        if not records:
            return
        zdict = self._dictionary(scenario_dict)
        self._write(lambda: self._append_once(records, scenario_dict, zdict), "append")

    def _write(self, op: Callable[[], _T], what: str) -> _T:
        """``op()`` with :meth:`_retry`; a machine's failure as :class:`StoreWriteError`."""
        try:
            return self._retry(op, what)
        except sqlite3.Error as exc:
            machine = _machine_error(self.path, exc)
            if machine is not None:
                raise machine from None
            raise

    def _append_once(
        self, records: Sequence[RunRecord], scenario_dict: str | None, zdict: bytes | None
    ) -> None:
        db = self._db
        db.execute("BEGIN IMMEDIATE")
        try:
            self._reload()  # what other writers committed: their columns and metric sets
            new = sorted({k for r in records for k in r.metrics} - self._metric_columns)
            for name in new:
                db.execute(f"ALTER TABLE metrics ADD COLUMN {_quote(name)} REAL")
            self._metric_columns.update(new)
            run_rows = []
            by_set: dict[tuple[str, ...], list[tuple[str | float | None, ...]]] = {}
            for r in records:
                names = tuple(sorted(r.metrics))
                set_id = self._metric_set(json.dumps(names))
                comp = zlib.compressobj(9, zdict=zdict) if zdict else zlib.compressobj(9)
                blob = comp.compress(r.scenario_yaml.encode()) + comp.flush()
                run_rows.append(
                    (
                        r.run_id,
                        r.sweep,
                        r.controller,
                        r.seed,
                        json.dumps(r.point),
                        r.status,
                        r.error,
                        r.code_id,
                        r.executor,
                        r.created_utc,
                        r.git_commit,
                        set_id,
                        scenario_dict,
                        blob,
                    )
                )
                by_set.setdefault(names, []).append((r.run_id, *(r.metrics[n] for n in names)))
            cols = ", ".join((*_RUN_COLUMNS, "metric_set", "scenario_dict", "scenario"))
            db.executemany(
                f"INSERT OR REPLACE INTO runs ({cols}) VALUES ({', '.join('?' * (len(_RUN_COLUMNS) + 3))})",
                run_rows,
            )
            for names, rows in by_set.items():
                mcols = ", ".join(("run_id", *(_quote(n) for n in names)))
                db.executemany(
                    f"INSERT OR REPLACE INTO metrics ({mcols}) VALUES ({', '.join('?' * (len(names) + 1))})",
                    rows,
                )
            if new:
                self._create_view()
            db.execute("COMMIT")
        except BaseException:
            if db.in_transaction:
                db.execute("ROLLBACK")
            try:
                self._reload()  # forget the ids and columns of the rolled-back transaction
            except sqlite3.Error:
                self._sets, self._metric_columns = {}, set()
            raise

    # -- reading ------------------------------------------------------------

    def stored_codes(self) -> dict[str, str]:
        """Every stored run id and the code id that computed it."""
        return dict(self._db.execute("SELECT run_id, code_id FROM runs"))

    def codes_of(self, run_ids: Sequence[str]) -> dict[str, str]:
        """The code id that computed each of ``run_ids`` that is stored (at most 500 ids a call)."""
        if len(run_ids) > 500:
            raise ValueError(f"at most 500 run ids a call, got {len(run_ids)}")
        marks = ", ".join("?" * len(run_ids))
        return dict(self._db.execute(f"SELECT run_id, code_id FROM runs WHERE run_id IN ({marks})", run_ids))

    def count(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def results(self, code_id: str | None = None) -> Iterator[tuple[str, StoredResult]]:
        """``(run_id, StoredResult)`` of every stored run (of ``code_id`` only, if given)."""
        sets = self._set_names()
        where = "WHERE r.code_id = ?" if code_id is not None else ""
        cur = self._db.execute(
            f"SELECT r.run_id, r.status, r.error, r.code_id, r.git_commit, r.metric_set, m.* FROM runs r "
            f"LEFT JOIN metrics m ON m.run_id = r.run_id {where}",
            () if code_id is None else (code_id,),
        )
        names = [d[0] for d in cur.description][6:]
        index = {n: i for i, n in enumerate(names)}
        for run_id, status, error, code, commit, set_id, *values in cur:
            metrics = {n: values[index[n]] for n in sets[set_id]}
            yield run_id, StoredResult(status, error, metrics, code, commit)

    def results_of(
        self, run_ids: Iterable[str], code_id: str, chunk: int = 500
    ) -> Iterator[tuple[str, StoredResult | None]]:
        """``(run_id, StoredResult or None)`` for each of ``run_ids`` in their order: the run as
        ``code_id`` stored it, None when it is not stored by that code.  Reads ``chunk`` ids
        at a time, so memory does not grow with the number of runs."""
        sets = self._set_names()
        it = iter(run_ids)
        while True:
            ids = list(itertools.islice(it, chunk))
            if not ids:
                return
            cur = self._db.execute(
                "SELECT r.run_id, r.status, r.error, r.code_id, r.git_commit, r.metric_set, m.* FROM runs r "
                f"LEFT JOIN metrics m ON m.run_id = r.run_id WHERE r.code_id = ? "
                f"AND r.run_id IN ({', '.join('?' * len(ids))})",
                (code_id, *ids),
            )
            names = [d[0] for d in cur.description][6:]
            index = {n: i for i, n in enumerate(names)}
            found = {}
            for run_id, status, error, code, commit, set_id, *values in cur:
                metrics = {n: values[index[n]] for n in sets[set_id]}
                found[run_id] = StoredResult(status, error, metrics, code, commit)
            for run_id in ids:
                yield run_id, found.get(run_id)

    def codes(self) -> dict[str, dict[str, Any]]:
        """Every recorded code identity: ``code_id -> {version, source_hash, git_commit, dirty}``."""
        cur = self._db.execute("SELECT code_id, version, source_hash, git_commit, dirty FROM code")
        return {
            c: {"version": v, "source_hash": h, "git_commit": g, "dirty": None if d is None else bool(d)}
            for c, v, h, g, d in cur
        }

    def scenario(self, run_id: str) -> str:
        """The resolved scenario YAML a stored run was computed from."""
        row = self._db.execute(
            "SELECT scenario_dict, scenario FROM runs WHERE run_id = ?", (run_id,)
        ).fetchone()
        if row is None:
            raise KeyError(run_id)
        zdict = self._dictionary(row[0])
        dec = zlib.decompressobj(zdict=zdict) if zdict else zlib.decompressobj()
        return (dec.decompress(row[1]) + dec.flush()).decode()

    # -- internals ----------------------------------------------------------

    def _dictionary(self, key: str | None) -> bytes | None:
        if key is None:
            return None
        if key not in self._dicts:
            row = self._db.execute("SELECT data FROM scenario_dicts WHERE id = ?", (key,)).fetchone()
            if row is None:
                raise OutputError(f"{self.path}: compression dictionary {key} is missing")
            self._dicts[key] = bytes(row[0])
        return self._dicts[key]

    def _metric_set(self, names: str) -> int:
        """The id of a metric set (inside a write transaction, after :meth:`_reload`)."""
        if names not in self._sets:
            cur = self._db.execute("INSERT INTO metric_sets (names) VALUES (?)", (names,))
            self._sets[names] = int(cur.lastrowid or 0)
        return self._sets[names]

    def _reload(self) -> None:
        """The metric columns and metric sets as stored (other writers may have added some)."""
        self._metric_columns = {r[1] for r in self._db.execute("PRAGMA table_info(metrics)")} - {"run_id"}
        self._sets = {names: i for i, names in self._db.execute("SELECT id, names FROM metric_sets")}

    def _set_names(self) -> _SetNames:
        """Metric set id -> names, for a reader (a set another writer added is read when met)."""
        return _SetNames(self._db, {i: json.loads(names) for names, i in self._sets.items()})

    def _wanted_view(self) -> str:
        metric_cols = ", ".join(f"m.{_quote(n)}" for n in sorted(self._metric_columns))
        cols = ", ".join(f"r.{c}" for c in _RUN_COLUMNS)
        return (
            f"CREATE VIEW runs_table AS SELECT {cols}{', ' if metric_cols else ''}{metric_cols} "
            "FROM runs r LEFT JOIN metrics m ON m.run_id = r.run_id"
        )

    def _view_sql(self) -> str | None:
        row = self._db.execute(
            "SELECT sql FROM sqlite_master WHERE type = 'view' AND name = 'runs_table'"
        ).fetchone()
        return None if row is None else str(row[0])

    def _create_view(self) -> None:
        """(Re)create the view ``runs_table`` over every metric column (inside a transaction)."""
        self._db.execute("DROP VIEW IF EXISTS runs_table")
        self._db.execute(self._wanted_view())

    def _replace_view(self) -> None:
        """:meth:`_create_view` in its own transaction, over the columns stored now."""
        db = self._db
        db.execute("BEGIN IMMEDIATE")
        try:
            self._reload()
            self._create_view()
            db.execute("COMMIT")
        except BaseException:
            if db.in_transaction:
                db.execute("ROLLBACK")
            raise


class _SetNames(dict[int, list[str]]):
    """``{metric set id: names}`` that reads a set it does not know from the store."""

    def __init__(self, db: sqlite3.Connection, known: dict[int, list[str]]) -> None:
        super().__init__(known)
        self._db = db

    def __missing__(self, key: int) -> list[str]:
        row = self._db.execute("SELECT names FROM metric_sets WHERE id = ?", (key,)).fetchone()
        if row is None:
            raise KeyError(key)
        self[key] = names = json.loads(row[0])
        return names
