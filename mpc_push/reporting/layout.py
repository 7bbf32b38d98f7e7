"""What ``compare`` keeps when it replaces ``OUT/<scenario>/`` (docs/outputs.md).

``compare`` writes ``OUT/<scenario>/`` with its report files at the top and one
folder per controller laid out like ``run``'s (``OUT/<scenario>/<controller>/``
with trajectory.csv, metrics.json, scenario.yaml, manifest.json).  The folder is
assembled aside and swapped in whole (:func:`mpc_push.experiments.outputs.atomic_dir`),
and the rule for what was there before is:

    compare replaces what compare wrote last time and keeps everything else.

What it wrote is listed under ``written`` in its manifest.json.  Anything not
on that list (a ``run`` folder of a controller this compare did not run, an
animation, a file a user put there) is copied into the new folder before the
swap, unless this compare writes an entry of the same name: a controller
folder it produced replaces an older one whole, exactly as ``run`` would.  A
folder whose manifest has no ``written`` list (an older layout:
report files at the top, ``run`` folders below) counts its top-level files as
compare's and its subfolders as not.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from mpc_push.experiments.runner import RunResult, write_run

#: The manifest key listing the top-level entries compare wrote.
WRITTEN_KEY = "written"


def write_controller_folders(
    results: Sequence[RunResult], folder: Path, extra_manifest: Mapping[str, Any] | None = None
) -> list[str]:
    """Write each run's folder ``folder/<controller>/`` exactly as ``run`` writes it; return the names."""
    staging = folder / ".runs"
    names = []
    try:
        for r in results:
            src = write_run(r, staging, dict(extra_manifest or {}))  # staging/<scenario>/<controller>
            os.replace(src, folder / r.controller)
            names.append(r.controller)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return names


def previously_written(target: Path) -> set[str]:
    """The top-level names the last compare wrote into ``target`` (empty if it never did)."""
    try:
        doc = json.loads((target / "manifest.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        doc = None
    if not isinstance(doc, dict) or "controllers" not in doc:
        return set()  # no compare manifest: everything here belongs to someone else
    written = doc.get(WRITTEN_KEY)
    if isinstance(written, list):
        return {str(n) for n in written}
    return {p.name for p in target.iterdir() if p.is_file() and not p.is_symlink()}


def carry_over(target: Path, new: Path) -> list[str]:
    """Copy into ``new`` what ``target`` holds that compare did not write and does not write now.

    Returns the names copied.  Hidden entries (``.*``) are never carried.
    """
    if not target.is_dir():
        return []
    ours = previously_written(target)
    kept = []
    for entry in sorted(target.iterdir(), key=lambda p: p.name):
        name = entry.name
        if name.startswith(".") or name in ours or os.path.lexists(new / name):
            continue
        if entry.is_symlink():
            os.symlink(os.readlink(entry), new / name)
        elif entry.is_dir():
            shutil.copytree(entry, new / name, symlinks=True)
        else:
            shutil.copy2(entry, new / name)
        kept.append(name)
    return kept


def replaced_since(target: Path, controllers: Sequence[str], since: float) -> list[str]:
    """The controller folders of ``target`` written (their manifest) after ``since`` (``time.time()``)."""
    out = []
    for name in controllers:
        try:
            if os.stat(target / name / "manifest.json").st_mtime > since:
                out.append(name)
        except OSError:
            continue
    return out
