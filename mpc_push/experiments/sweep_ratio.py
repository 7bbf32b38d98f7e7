"""A sweep's per-bin ratio: ``metric(controller) / metric(baseline)``, paired by run, per axis value.

A sweep file asks for it with a ``report`` block (``docs/sweeps.md``)::

    report:
      ratio: {metric: peak_squeeze, baseline: paper-actual, by: plant.params.mo}

Each run of a controller is paired with the baseline's run of the same grid
point and seed (so every other axis and the sensor noise are the same), and
the ratio of the metric is taken per pair.  For each value of the ``by`` axis
(a *bin*) and each controller other than the baseline, the table gives the
median ratio over the pairs in which **both runs kept contact**, and apart
from them the number and the median ratio of the pairs in which either run
lost contact (:func:`lost_contact`): a ratio against a run that let go
compares a grip with no grip, so it is shown, never averaged in.  A pair
without a ratio (either run missing or ended with an error, the metric
missing or not finite, the baseline's value 0) is counted as *missing*.
The ``all`` row is the same over every bin.

One computation (:func:`paired_ratios`, on arrays) serves the sweep's
report (:func:`ratio_of_table`, from the run table) and a ``runs.csv``
(:func:`ratio_from_runs_csv`), so a regenerated sweep can be re-checked from
its ``runs.csv`` alone::

    from mpc_push.experiments.sweep_ratio import ratio_from_runs_csv
    t = ratio_from_runs_csv("results/sweeps/mass_mismatch/runs.csv",
                            metric="peak_squeeze", baseline="paper-actual", by="plant.params.mo")
    print(t.text())
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mpc_push.errors import ConfigError

if TYPE_CHECKING:  # the run table imports this module: the types only
    from mpc_push.config.sweep import RatioSpec
    from mpc_push.experiments.sweep import RunTable

__all__ = [
    "CONTACT_METRICS",
    "RatioCell",
    "RatioTable",
    "lost_contact",
    "paired_ratios",
    "ratio_from_runs_csv",
    "ratio_of_table",
]

#: The metrics :func:`lost_contact` reads (the run table holds them for the ratio).
CONTACT_METRICS = ("separation_time", "dropped")

#: The row of a :class:`RatioTable` over every bin.
ALL = "all"


def lost_contact(separation_time: np.ndarray, dropped: np.ndarray | None = None) -> np.ndarray:
    """Which completed runs lost contact: ``separation_time`` not 0, or ``dropped`` 1.

    A NaN ``separation_time`` (a run whose log ended in a failure) counts as
    lost: nothing says it kept contact.  ``dropped`` NaN (not measured) does not.
    """
    sep = np.asarray(separation_time, dtype=float)
    lost = ~(sep == 0.0)
    if dropped is not None:
        lost |= np.asarray(dropped, dtype=float) == 1.0
    return lost


@dataclass(frozen=True)
class RatioCell:
    """One controller in one bin (``bin`` is the axis value, or ``"all"``).

    Attributes
    ----------
    held, held_median : int, float
        Pairs in which both runs kept contact, and the median of their ratios (nan: none).
    lost, lost_median : int, float
        Pairs in which either run lost contact, and the median of their ratios (nan: none).
    missing : int
        Pairs (a run of the controller or of the baseline in the bin) without a ratio.
    """

    controller: str
    bin: Any
    held: int
    held_median: float
    lost: int
    lost_median: float
    missing: int

    def as_dict(self) -> dict[str, Any]:
        return {
            "held_pairs": self.held,
            "held_median": _json_float(self.held_median),
            "lost_contact_pairs": self.lost,
            "lost_contact_median": _json_float(self.lost_median),
            "missing_pairs": self.missing,
        }


@dataclass(frozen=True)
class RatioTable:
    """The per-bin ratios of a sweep: :class:`RatioCell` per controller (not the baseline) and bin."""

    metric: str
    baseline: str
    by: str
    bins: tuple[Any, ...]
    controllers: tuple[str, ...]
    cells: tuple[RatioCell, ...]

    def cell(self, controller: str, bin: Any) -> RatioCell:
        """The cell of ``controller`` at axis value ``bin`` (or ``"all"``)."""
        for c in self.cells:
            if c.controller == controller and c.bin == bin:
                return c
        raise KeyError((controller, bin))

    @property
    def title(self) -> str:
        return f"{self.metric} / {self.baseline}'s, paired by run, per {self.by}"

    def as_dict(self) -> dict[str, Any]:
        """What ``sweep.json`` records under ``ratio``."""
        return {
            "metric": self.metric,
            "baseline": self.baseline,
            "by": self.by,
            "bins": list(self.bins),
            "controllers": {
                c: {_bin_key(b): self.cell(c, b).as_dict() for b in (*self.bins, ALL)}
                for c in self.controllers
            },
        }

    def csv(self) -> str:
        """``ratio.csv``: one row per controller and bin (the ``all`` row last per controller)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(
            [
                "controller",
                self.by,
                "held_pairs",
                "held_median",
                "lost_contact_pairs",
                "lost_contact_median",
                "missing_pairs",
            ]
        )
        for c in self.controllers:
            for b in (*self.bins, ALL):
                x = self.cell(c, b)
                w.writerow(
                    [c, _bin_key(b), x.held, _csv_float(x.held_median), x.lost, _csv_float(x.lost_median)]
                    + [x.missing]
                )
        return buf.getvalue()

    def rows(self) -> tuple[list[str], list[list[str]]]:
        """(header, rows) of the table as text: a row per bin, a column per controller.

        A cell reads ``1.25 (15)``: the median over the pairs that kept
        contact and their number; ``lost 6: 1.51``: the pairs where a run
        lost contact and their median; ``missing 2``: pairs without a ratio.
        """
        header = [self.by, *self.controllers]
        out = []
        for b in (*self.bins, ALL):
            out.append([_bin_text(b), *(cell_text(self.cell(c, b)) for c in self.controllers)])
        return header, out

    def text(self) -> str:
        """The table as plain text (aligned columns), for a terminal."""
        header, rows = self.rows()
        widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
        lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))]
        lines += ["  ".join(v.ljust(w) for v, w in zip(r, widths, strict=True)) for r in rows]
        return self.title + "\n" + "\n".join(line.rstrip() for line in lines)


def cell_text(cell: RatioCell) -> str:
    """``1.25 (15)``, ``n/a (0); lost 15: 0.408``, ``...; missing 2``."""
    parts = [f"{_num(cell.held_median)} ({cell.held})"]
    if cell.lost:
        parts.append(f"lost {cell.lost}: {_num(cell.lost_median)}")
    if cell.missing:
        parts.append(f"missing {cell.missing}")
    return "; ".join(parts)


def _num(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.3g}"


def _json_float(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _csv_float(x: float) -> str:
    return repr(x) if math.isfinite(x) else ""


def _bin_key(b: Any) -> str:
    return b if isinstance(b, str) else _bin_text(b)


def _bin_text(b: Any) -> str:
    if isinstance(b, float):
        return f"{b:g}"
    return str(b)


def _median(values: np.ndarray) -> float:
    return float(np.median(values)) if values.size else math.nan


def paired_ratios(
    *,
    controller: np.ndarray,
    pair: np.ndarray,
    bin: np.ndarray,
    value: np.ndarray,
    completed: np.ndarray,
    lost: np.ndarray,
    controllers: Sequence[str],
    bins: Sequence[Any],
    metric: str,
    baseline: str,
    by: str,
) -> RatioTable:
    """The per-bin ratio table of runs given as arrays (one entry per run).

    Parameters
    ----------
    controller : int array
        Each run's controller, an index into ``controllers``.
    pair : int array
        Each run's pairing key (its grid point and seed), the same for the
        runs of one point and seed; unique per controller.
    bin : int array
        Each run's value of the ``by`` axis, an index into ``bins``.
    value : float array
        The metric (NaN: missing).
    completed, lost : bool arrays
        The run completed (status ok); it lost contact (:func:`lost_contact`).

    Raises
    ------
    ValueError
        If ``baseline`` is not among ``controllers``, or a controller has two
        runs with one pairing key.
    """
    if baseline not in controllers:
        raise ValueError(f"baseline {baseline!r} is not among the controllers ({', '.join(controllers)})")
    controller = np.asarray(controller, dtype=np.int64)
    pair = np.asarray(pair, dtype=np.int64)
    bin = np.asarray(bin, dtype=np.int64)
    value = np.asarray(value, dtype=float)
    completed = np.asarray(completed, dtype=bool)
    lost = np.asarray(lost, dtype=bool)
    n_pairs = int(pair.max()) + 1 if pair.size else 0
    b_index = controllers.index(baseline)

    def runs_by_pair(ci: int) -> np.ndarray:
        rows = np.flatnonzero(controller == ci)
        if np.unique(pair[rows]).size != rows.size:
            raise ValueError(f"controller {controllers[ci]!r} has two runs of one grid point and seed")
        where = np.full(n_pairs, -1, dtype=np.int64)
        where[pair[rows]] = rows
        return where

    base = runs_by_pair(b_index)
    others = [c for i, c in enumerate(controllers) if i != b_index]
    cells = []
    for name in others:
        cand = runs_by_pair(controllers.index(name))
        keys = np.flatnonzero((cand >= 0) | (base >= 0))  # the pairs either run exists for
        r, b = cand[keys], base[keys]
        both = (r >= 0) & (b >= 0)
        rr, bb = np.where(both, r, 0), np.where(both, b, 0)
        pair_bin = np.where(r >= 0, bin[np.maximum(r, 0)], bin[np.maximum(b, 0)])
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = value[rr] / value[bb]
        finite = np.isfinite(value[rr]) & np.isfinite(value[bb]) & (value[bb] != 0.0)
        usable = both & completed[rr] & completed[bb] & finite & np.isfinite(ratio)
        either_lost = lost[rr] | lost[bb]
        held, gone = usable & ~either_lost, usable & either_lost
        for j, bv in [*enumerate(bins), (-1, ALL)]:
            inside = pair_bin == j if j >= 0 else np.ones_like(usable)
            cells.append(
                RatioCell(
                    name,
                    bv,
                    int(np.count_nonzero(held & inside)),
                    _median(ratio[held & inside]),
                    int(np.count_nonzero(gone & inside)),
                    _median(ratio[gone & inside]),
                    int(np.count_nonzero(inside & ~usable)),
                )
            )
    return RatioTable(metric, baseline, by, tuple(bins), tuple(others), tuple(cells))


def ratio_of_table(table: RunTable, spec: RatioSpec) -> RatioTable:
    """The sweep's ratio table from its run table (which holds the metric and :data:`CONTACT_METRICS`)."""
    sweep = table.sweep
    runs = sweep.runs
    k = sweep.axis_keys.index(spec.by)
    n = len(runs)
    points = math.prod(len(a.values) for a in sweep.axes)
    seeds_per_point = n // (points * len(sweep.controllers)) if n else 1
    index = np.arange(n, dtype=np.int64)
    # runs are in order (point, controller, seed): the pair is (point, seed slot)
    pair = (index // (len(sweep.controllers) * seeds_per_point)) * seeds_per_point + index % seeds_per_point
    return paired_ratios(
        controller=runs.controller_indices(),
        pair=pair,
        bin=runs.axis_indices(k),
        value=table.column(spec.metric),
        completed=table.ok,
        lost=lost_contact(table.column("separation_time"), table.column("dropped")),
        controllers=sweep.controllers,
        bins=sweep.axes[k].values,
        metric=spec.metric,
        baseline=spec.baseline,
        by=spec.by,
    )


def _float(cell: str) -> float:
    try:
        return float(cell) if cell != "" else math.nan
    except ValueError:
        return math.nan


def _bin_value(cell: str) -> Any:
    try:
        return float(cell)
    except ValueError:
        return cell


def ratio_from_runs_csv(path: str | Path, *, metric: str, baseline: str, by: str) -> RatioTable:
    """The per-bin ratio table of a sweep's ``runs.csv`` (:func:`paired_ratios`).

    The axis columns are those before ``controller``; a run's pair is its
    axis values and seed.  Bins are the ``by`` column's values, numeric ones
    sorted.  Missing cells are missing values; a ``runs.csv`` without a
    ``separation_time`` or a ``dropped`` column treats every run as in contact
    as far as that column goes.

    Raises
    ------
    ConfigError
        Naming the file when it lacks a column the ratio needs (``by``,
        ``controller``, ``seed``, ``error`` or ``status``, the metric) or holds
        no run of the baseline.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, [])
            data = list(reader)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if "controller" not in header:
        raise ConfigError(f"{path}: not a sweep's runs.csv (no controller column)")
    axes = header[: header.index("controller")]
    for need in (by, "seed", metric):
        if need not in header:
            where = f"; the axes are {', '.join(axes) or 'none'}" if need == by else ""
            raise ConfigError(f"{path}: no column {need!r}{where}")
    if by not in axes:
        raise ConfigError(f"{path}: {by!r} is not an axis column ({', '.join(axes) or 'none'})")
    col = {name: i for i, name in enumerate(header)}
    controllers: dict[str, int] = {}
    pairs: dict[Hashable, int] = {}
    raw_bins: dict[str, Any] = {}
    rows = [r for r in data if len(r) == len(header)]
    keys = [col[a] for a in axes] + [col["seed"]]

    def pair_of(r: list[str]) -> tuple[str, ...]:
        return tuple(r[i] for i in keys)

    for r in rows:
        controllers.setdefault(r[col["controller"]], len(controllers))
        pairs.setdefault(pair_of(r), len(pairs))
        raw_bins.setdefault(r[col[by]], _bin_value(r[col[by]]))
    if baseline not in controllers:
        names = ", ".join(controllers)
        raise ConfigError(f"{path}: no run of the baseline {baseline!r} (controllers: {names})")
    values = list(raw_bins.values())
    if all(isinstance(v, float) for v in values):
        order = sorted(raw_bins, key=lambda k: raw_bins[k])
    else:
        order = list(raw_bins)
    bin_of = {k: i for i, k in enumerate(order)}

    def column(name: str) -> np.ndarray:
        if name not in col:
            return np.zeros(len(rows))
        return np.array([_float(r[col[name]]) for r in rows])

    # completed: computed without an error (an empty ``error`` cell); the ``status`` column is the
    # run's status (ok, degraded, failed: a completed run that lost the object is still a run)
    if "error" in col:
        completed = np.array([not r[col["error"]] for r in rows], dtype=bool)
    elif "status" in col:
        completed = np.array([r[col["status"]] != "error" for r in rows], dtype=bool)
    else:
        raise ConfigError(f"{path}: no column 'error' or 'status'")

    return paired_ratios(
        controller=np.array([controllers[r[col["controller"]]] for r in rows], dtype=np.int64),
        pair=np.array([pairs[pair_of(r)] for r in rows], dtype=np.int64),
        bin=np.array([bin_of[r[col[by]]] for r in rows], dtype=np.int64),
        value=column(metric),
        completed=completed,
        lost=lost_contact(column("separation_time"), column("dropped")),
        controllers=tuple(controllers),
        bins=tuple(raw_bins[k] for k in order),
        metric=metric,
        baseline=baseline,
        by=by,
    )
