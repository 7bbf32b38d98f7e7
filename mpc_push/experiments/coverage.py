"""The coverage table of a calibration sweep: is the identified mass's interval honest?

::

    python -m mpc_push.experiments.coverage results/sweeps/identification_calibration

reads the sweep's ``runs.csv`` and writes ``coverage.md`` and ``coverage.json``
next to it: per controller, the share of completed runs whose final 95 %
interval ``m_hat +- 1.96 mo_std`` holds the true mass (``est_mass_covered``),
with its Wilson 95 % confidence interval, the median and the largest
``|z| = |m_hat - m_o| / mo_std``, and what the runs that lost contact said
first: the model-trust monitor alarmed before the first separation
(``est_alarm_before_separation``) or not (a silent loss).  The same per bin
of the true mass (the sweep's ``plant.params.mo`` axis) when it has one.
"""

from __future__ import annotations

import csv
import json
import math
import os
import statistics
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

#: The interval's nominal coverage (a 95 % interval is honest if it holds the truth this often).
NOMINAL = 0.95
#: z of the Wilson interval of the coverage estimate (95 %).
WILSON_Z = 1.959964
#: The sweep axis the mass bins come from.
MASS_AXIS = "plant.params.mo"


@dataclass(frozen=True)
class CoverageRow:
    """One controller (or one controller and mass bin) of the table."""

    controller: str
    bin: str
    runs: int
    covered: int
    coverage: float
    coverage_low: float
    coverage_high: float
    z_median: float
    z_max: float
    separated: int
    warned_first: int
    silent: int


def wilson(successes: int, n: int, z: float = WILSON_Z) -> tuple[float, float]:
    """Wilson score interval of a proportion ``successes / n`` (``(nan, nan)`` for ``n = 0``)."""
    if n <= 0:
        return (math.nan, math.nan)
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / den
    # the interval holds p exactly (rounding leaves 1 - 1e-16 above p = 1, for example)
    return (max(0.0, min(p, centre - half)), min(1.0, max(p, centre + half)))


def _number(text: str | None) -> float:
    try:
        return float(text) if text not in (None, "") else math.nan
    except ValueError:
        return math.nan


def _row(controller: str, label: str, runs: Sequence[Mapping[str, str]]) -> CoverageRow:
    covered = [_number(r.get("est_mass_covered")) for r in runs]
    judged = [c for c in covered if math.isfinite(c)]
    z = sorted(abs(v) for v in (_number(r.get("est_mass_z_final")) for r in runs) if math.isfinite(v))
    sep = [r for r in runs if _number(r.get("separation_time")) > 0.0]
    warned = sum(1 for r in sep if _number(r.get("est_alarm_before_separation")) == 1.0)
    n, k = len(judged), int(sum(judged))
    lo, hi = wilson(k, n)
    return CoverageRow(
        controller=controller,
        bin=label,
        runs=n,
        covered=k,
        coverage=k / n if n else math.nan,
        coverage_low=lo,
        coverage_high=hi,
        z_median=statistics.median(z) if z else math.nan,
        z_max=z[-1] if z else math.nan,
        separated=len(sep),
        warned_first=warned,
        silent=len(sep) - warned,
    )


def coverage_rows(runs: Iterable[Mapping[str, str]], bins: int = 3) -> list[CoverageRow]:
    """The table of ``runs`` (rows of ``runs.csv``): per controller, then per mass bin.

    Only runs that ran count (no ``error``, a finite ``separation_time``); the
    mass bins split the sweep's true masses into ``bins`` groups of (about)
    equal count, labelled by their range.
    """
    done = [r for r in runs if not r.get("error") and math.isfinite(_number(r.get("separation_time")))]
    out: list[CoverageRow] = []
    controllers = list(dict.fromkeys(r["controller"] for r in done))
    masses = sorted({_number(r.get(MASS_AXIS)) for r in done} - {math.nan})
    masses = [m for m in masses if math.isfinite(m)]
    groups: list[list[float]] = []
    if masses and bins > 0:
        size = math.ceil(len(masses) / bins)
        groups = [masses[i : i + size] for i in range(0, len(masses), size)]
    for name in controllers:
        mine = [r for r in done if r["controller"] == name]
        out.append(_row(name, "all", mine))
        for group in groups if len(groups) > 1 else []:
            members = set(group)
            label = f"{group[0]:.3g}-{group[-1]:.3g} kg" if len(group) > 1 else f"{group[0]:.3g} kg"
            out.append(_row(name, label, [r for r in mine if _number(r.get(MASS_AXIS)) in members]))
    return out


def _fmt(v: float, digits: int = 3) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.{digits}g}"


def markdown(rows: Sequence[CoverageRow], source: str) -> str:
    """The table as markdown, with what it reads."""
    lines = [
        "# Coverage of the identified mass's 95 % interval",
        "",
        f"From `{source}`: per controller and bin of the true mass, the completed runs whose final "
        f"interval `m_hat +- 1.96 mo_std` holds the true mass (honest at >= {NOMINAL:.0%}), "
        "the Wilson 95 % interval of that share, `|z| = |m_hat - m_o| / mo_std` at the end, "
        "and the runs that lost contact: warned first (the model-trust monitor alarmed before "
        "the first separation) or silent.",
        "",
        "| controller | true mass | runs | covered | coverage (95 % CI) | median abs z | max abs z "
        "| separated | warned first | silent |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ci = f"{_fmt(100 * r.coverage)} % ({_fmt(100 * r.coverage_low)}-{_fmt(100 * r.coverage_high)} %)"
        lines.append(
            f"| {r.controller} | {r.bin} | {r.runs} | {r.covered} | {ci} | {_fmt(r.z_median)} "
            f"| {_fmt(r.z_max)} | {r.separated} | {r.warned_first} | {r.silent} |"
        )
    return "\n".join(lines) + "\n"


def write_coverage(folder: Path) -> tuple[Path, Path]:
    """Write ``coverage.md`` and ``coverage.json`` into the sweep folder ``folder`` (from ``runs.csv``)."""
    folder = Path(folder)
    with open(folder / "runs.csv", newline="", encoding="utf-8") as fh:
        rows = coverage_rows(csv.DictReader(fh))
    md, js = folder / "coverage.md", folder / "coverage.json"
    for path, text in (
        (md, markdown(rows, f"{folder.name}/runs.csv")),
        (js, json.dumps([asdict(r) for r in rows], indent=2, allow_nan=True) + "\n"),
    ):
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    return md, js


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1:
        print("usage: python -m mpc_push.experiments.coverage SWEEP_FOLDER", file=sys.stderr)
        return 2
    folder = Path(args[0])
    if not (folder / "runs.csv").is_file():
        print(f"Error: {folder}: no runs.csv (not a sweep folder)", file=sys.stderr)
        return 2
    md, js = write_coverage(folder)
    print(f"wrote {md} and {js.name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
