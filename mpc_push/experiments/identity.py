"""The code identity of a run: which mpc-push computed it.

A stored sweep run is reused only when the code that would compute it again
is the code that computed it.  That code is identified by
:func:`code_identity`:

* ``version``: the package version (``mpc_push.__version__``);
* ``source_hash``: the SHA-256 over every ``*.py`` file of the installed
  ``mpc_push`` package (relative path and bytes, in sorted path order), so an
  edit of a controller, the plant or a metric changes it, and an edit of the
  docs, the tests or the CLI does not;
* ``engines``: the versions of the numerical packages that compute a run
  (:data:`ENGINES`: numpy, scipy, osqp, daqp, mujoco), so a run made by
  another solver or physics-engine release is recomputed, not reused;
* ``git_commit`` and ``dirty``: where the package is a git checkout, for the
  record (two checkouts of different commits with the same sources compute
  the same runs, so neither takes part in the comparison).

:attr:`CodeIdentity.code_id` (``<version>+<first 16 hex of source_hash>``)
is what is compared (the hash covers the engines too): by a resume against the stored runs, and by a worker
against the client that sent it a run.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import mpc_push
from mpc_push.experiments.outputs import git_commit, package_versions

__all__ = ["ENGINES", "CodeIdentity", "code_identity", "engine_versions", "source_hash"]

ENGINES: tuple[str, ...] = ("numpy", "scipy", "osqp", "daqp", "mujoco")
"""The packages whose release can change a computed run."""


def engine_versions() -> dict[str, str]:
    """The installed version of each of :data:`ENGINES` (``"not installed"`` if absent)."""
    v = package_versions()
    return {name: v[name] for name in ENGINES}


PACKAGE_DIR = Path(mpc_push.__file__).resolve().parent
"""The ``mpc_push`` package whose sources are hashed."""


@dataclass(frozen=True)
class CodeIdentity:
    """The package version, its source hash, the engines and, when known, its git commit."""

    version: str
    source_hash: str
    git_commit: str | None  # without the "-dirty" suffix
    dirty: bool | None  # None: not a git checkout
    engines: dict[str, str]

    @property
    def code_id(self) -> str:
        """``<version>+<16 hex>`` of the source hash and the engines: equal ids compute equal runs."""
        return _code_id(self.version, self.source_hash, self.engines)

    def describe(self) -> str:
        """One phrase for messages: the id and, when known, the commit."""
        if self.git_commit is None:
            return self.code_id
        return f"{self.code_id} (git {self.git_commit[:10]}{'-dirty' if self.dirty else ''})"

    def as_dict(self) -> dict[str, Any]:
        return {"code_id": self.code_id, **asdict(self)}


def _code_id(version: str, source: str, engines: dict[str, str]) -> str:
    digest = hashlib.sha256(source.encode())
    for name in sorted(engines):
        digest.update(f"\0{name}={engines[name]}".encode())
    return f"{version}+{digest.hexdigest()[:16]}"


def source_hash(package_dir: Path = PACKAGE_DIR) -> str:
    """SHA-256 (hex) of every ``*.py`` under ``package_dir``: relative paths and contents."""
    digest = hashlib.sha256()
    files = sorted(p for p in package_dir.rglob("*.py") if "__pycache__" not in p.parts)
    for path in files:
        rel = path.relative_to(package_dir).as_posix().encode()
        data = path.read_bytes()
        digest.update(len(rel).to_bytes(4, "big") + rel + len(data).to_bytes(8, "big") + data)
    return digest.hexdigest()


def code_identity() -> CodeIdentity:
    """The identity of the code as it is on disk now (hashes the sources each call)."""
    commit = git_commit(PACKAGE_DIR)
    dirty = None if commit is None else commit.endswith("-dirty")
    return CodeIdentity(
        version=mpc_push.__version__,
        source_hash=source_hash(),
        git_commit=None if commit is None else commit.removesuffix("-dirty"),
        dirty=dirty,
        engines=engine_versions(),
    )


@lru_cache(maxsize=1)
def worker_code_id() -> str:
    """This process's code id, computed once: what a worker compares the client's with.

    A worker imports the package once; the first run it executes (or the
    warm-up task of a local pool) fixes the identity it answers with.
    """
    return _code_id(mpc_push.__version__, source_hash(), engine_versions())
