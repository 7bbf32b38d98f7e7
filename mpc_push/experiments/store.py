"""The run store of a sweep: one SQLite file, ``OUT/<name>/runs.sqlite``.

One row per run, keyed by the run id
(:func:`~mpc_push.experiments.sweep_definition.run_hash`): storing a run again
replaces its row, so a run is never present twice.  Rows are appended in
batches, each one transaction (all of the batch or none of it, also when the
process is killed); the file is in WAL mode, so a reader (pandas, polars,
the ``sqlite3`` shell) may query it while a sweep writes.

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

import itertools
import json
import sqlite3
import zlib
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from hashlib import sha256
from pathlib import Path
from types import TracebackType
from typing import Any

from mpc_push.errors import OutputError

__all__ = ["STORE_FILE", "RunRecord", "RunStore", "StoredResult"]

STORE_FILE = "runs.sqlite"
"""The store's file name inside ``OUT/<name>/``."""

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
        The file; created with its tables when missing.

    Raises
    ------
    OutputError
        The file is not a run store of this schema, or cannot be opened.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        try:
            self._db = sqlite3.connect(self.path, timeout=60, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")  # WAL: never corrupt; a power cut may lose a batch
            self._db.executescript(_SCHEMA)
            row = self._db.execute("SELECT value FROM meta WHERE key = 'schema'").fetchone()
            if row is None:
                self._db.execute("INSERT INTO meta VALUES ('schema', ?)", (SCHEMA_VERSION,))
            elif row[0] != SCHEMA_VERSION:
                raise OutputError(
                    f"{self.path} is a run store of schema {row[0]}, this mpc-push reads {SCHEMA_VERSION}: "
                    "delete it to recompute, or choose another --out"
                )
        except sqlite3.DatabaseError as exc:
            machine = _machine_error(self.path, exc)
            if machine is not None:
                raise machine from None
            raise OutputError(
                f"{self.path} is not a readable run store ({exc}); delete it or choose another --out"
            ) from None
        self._metric_columns = {r[1] for r in self._db.execute("PRAGMA table_info(metrics)")} - {"run_id"}
        self._sets = {names: i for i, names in self._db.execute("SELECT id, names FROM metric_sets")}
        self._dicts: dict[str, bytes] = {}
        self._create_view()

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
        self._db.execute(
            "INSERT OR REPLACE INTO code VALUES (?, ?, ?, ?, ?, ?)",
            (
                identity["code_id"],
                identity["version"],
                identity["source_hash"],
                identity["git_commit"],
                None if identity["dirty"] is None else int(identity["dirty"]),
                json.dumps(details, sort_keys=True),
            ),
        )

    def scenario_dictionary(self, text: str) -> str:
        """Register ``text`` (a typical scenario of the sweep) as a compression dictionary; its id."""
        data = text.encode()
        key = sha256(data).hexdigest()[:16]
        self._db.execute("INSERT OR IGNORE INTO scenario_dicts VALUES (?, ?)", (key, data))
        self._dicts[key] = data
        return key

    def append(self, records: Sequence[RunRecord], scenario_dict: str | None = None) -> None:
        """Store ``records`` in one transaction, replacing stored rows of the same run ids."""
        if not records:
            return
        zdict = self._dictionary(scenario_dict)
        db = self._db
        db.execute("BEGIN IMMEDIATE")
        try:
            new = sorted({k for r in records for k in r.metrics} - self._metric_columns)
            for name in new:
                db.execute(f"ALTER TABLE metrics ADD COLUMN {_quote(name)} REAL")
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
            db.execute("COMMIT")
        except BaseException as exc:
            db.execute("ROLLBACK")
            self._metric_columns = {r[1] for r in db.execute("PRAGMA table_info(metrics)")} - {"run_id"}
            self._sets = {names: i for i, names in db.execute("SELECT id, names FROM metric_sets")}
            machine = _machine_error(self.path, exc) if isinstance(exc, sqlite3.Error) else None
            if machine is not None:
                raise machine from None
            raise
        if new:
            self._metric_columns.update(new)
            self._create_view()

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
        sets = {i: json.loads(names) for names, i in self._sets.items()}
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
        sets = {i: json.loads(names) for names, i in self._sets.items()}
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
        if names not in self._sets:
            cur = self._db.execute("INSERT INTO metric_sets (names) VALUES (?)", (names,))
            self._sets[names] = int(cur.lastrowid or 0)
        return self._sets[names]

    def _create_view(self) -> None:
        metric_cols = ", ".join(f"m.{_quote(n)}" for n in sorted(self._metric_columns))
        cols = ", ".join(f"r.{c}" for c in _RUN_COLUMNS)
        self._db.execute("DROP VIEW IF EXISTS runs_table")
        self._db.execute(
            f"CREATE VIEW runs_table AS SELECT {cols}{', ' if metric_cols else ''}{metric_cols} "
            "FROM runs r LEFT JOIN metrics m ON m.run_id = r.run_id"
        )
