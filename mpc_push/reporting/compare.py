"""Comparison reports: tables and figures from metrics and logs.

Figures (matplotlib through :mod:`mpc_push.reporting.figures`, Agg backend)
follow the paper's Figs. 3-6: contact forces and the
interaction force against time, position and velocity errors against time,
for each controller, plus overlays across controllers.
"""

from __future__ import annotations

import base64
import html
import io
import math
import multiprocessing as mp
import os
from collections.abc import Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

from mpc_push.experiments.outputs import (
    atomic_dir,
    dumps_json,
    inside,
    manifest,
    package_versions,
    write_text_atomic,
)
from mpc_push.experiments.processes import worker_initializer
from mpc_push.experiments.runner import RunResult, transient_of
from mpc_push.metrics.compute import error_bound_excess
from mpc_push.metrics.registry import REPORT_TABLE, Better, RunMetrics, spec
from mpc_push.reporting.figures import COLUMN_WIDTH_IN, pyplot

#: Rows of the comparison table: key, label with unit, which way is better; from
#: :data:`mpc_push.metrics.registry.REPORT_TABLE` and the registry's entries.
TABLE: tuple[tuple[str, str, Better], ...] = tuple(
    (key, spec(key).title, spec(key).better) for key in REPORT_TABLE
)


def augment_metrics(result: RunResult) -> RunMetrics:
    """The run's metrics plus those that need the scenario: the section 3.3 error bound.

    ``error_bound_excess`` (:func:`mpc_push.metrics.compute.error_bound_excess`)
    needs the model's object mass besides the log.
    """
    sc = result.scenario
    excess = error_bound_excess(result.log, model_mass=sc.model_params().mo, true_mass=sc.plant_params().mo)
    return RunMetrics({**result.metrics, "error_bound_excess": excess})


def best_marks(values: Sequence[float | None], better: Better) -> list[bool]:
    """Which entries are the best by ``better`` (ties all marked; NaN never best)."""
    vals = [v if v is not None and math.isfinite(v) else None for v in values]
    finite = [v for v in vals if v is not None]
    if better is Better.NONE or len(finite) < 2:
        return [False] * len(vals)
    key = abs if better is Better.ZERO else (lambda x: x)
    target = max(finite) if better is Better.HIGHER else min(finite, key=key)
    tol = 1e-12 + 1e-9 * abs(key(target))
    return [v is not None and abs(key(v) - key(target)) <= tol for v in vals]


def fmt(value: float | None) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if value == 0:
        return "0"
    return f"{value:.4g}"


# ---------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------


def fig_forces(result: RunResult, path: Path | BinaryIO) -> None:
    """Fig. 3/5 style: F1, F2 (left) and F_I with F_I_d (right)."""
    plt = pyplot()
    c = result.log.columns
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(2 * COLUMN_WIDTH_IN, 2.0))
    fig.subplots_adjust(left=0.09, right=0.985, bottom=0.19, top=0.89, wspace=0.3)
    ax1.plot(c["t"], c["F1"], label="$F_1$ (palm 1)")
    ax1.plot(c["t"], c["F2"], label="$F_2$ (palm 2)")
    ax1.axhline(0.0, color="k", lw=0.5)
    ax1.set(xlabel="t [s]", ylabel="contact force [N]", title=f"{result.controller}: contact forces")
    ax1.legend(loc="center right", framealpha=0.8)  # F1 > 0 above, F2 < 0 below: the middle is free
    ax2.plot(c["t"], c["F_I"], label="$F_I$")
    ax2.plot(c["t"], c["F_I_d"], "k--", lw=0.7, label="$F_I^d$")
    ax2.set(xlabel="t [s]", ylabel="interaction force [N]", title=f"{result.controller}: interaction force")
    ax2.legend(loc="lower right", framealpha=0.8)
    fig.savefig(path)
    plt.close(fig)


def fig_errors(result: RunResult, path: Path | BinaryIO) -> None:
    """Fig. 4/6 style: position error (left) and velocity error (right)."""
    plt = pyplot()
    c = result.log.columns
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(2 * COLUMN_WIDTH_IN, 2.0))
    fig.subplots_adjust(left=0.09, right=0.985, bottom=0.19, top=0.89, wspace=0.3)
    ax1.plot(c["t"], c["x_d"] - c["x_o"])
    ax1.set(xlabel="t [s]", ylabel="$e_x = x_d - x_o$ [m]", title=f"{result.controller}: position error")
    ax2.plot(c["t"], c["v_d"] - c["v_o"])
    ax2.set(xlabel="t [s]", ylabel="$e_v$ [m/s]", title=f"{result.controller}: velocity error")
    for ax in (ax1, ax2):
        ax.axhline(0.0, color="k", lw=0.5)
    fig.savefig(path)
    plt.close(fig)


def fig_overlay(results: Sequence[RunResult], path: Path | BinaryIO) -> None:
    """All controllers on shared axes: F1, F2, F_I, e_x, gaps."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(2 * COLUMN_WIDTH_IN, 3.6))
    fig.subplots_adjust(left=0.09, right=0.985, bottom=0.1, top=0.94, wspace=0.3, hspace=0.5)
    (a1, a2), (a3, a4) = axes
    for i, r in enumerate(results):
        c = r.log.columns
        col = f"C{i}"
        a1.plot(c["t"], c["F1"], color=col, label=r.controller)
        a1.plot(c["t"], c["F2"], color=col, ls="--")  # the title says which line is which
        a2.plot(c["t"], c["F_I"], color=col, label=r.controller)
        a3.plot(c["t"], c["x_d"] - c["x_o"], color=col, label=r.controller)
        a4.plot(c["t"], np.maximum(c["gap1"], c["gap2"]) * 1e3, color=col, label=r.controller)
    if results:
        c0 = results[0].log.columns
        a2.plot(c0["t"], c0["F_I_d"], "k:", lw=0.7, label="$F_I^d$")
    a1.axhline(0.0, color="k", lw=0.5)
    a1.set(xlabel="t [s]", ylabel="force [N]", title="$F_1$ (solid), $F_2$ (dashed)")
    a2.set(xlabel="t [s]", ylabel="$F_I$ [N]", title="interaction force")
    a3.set(xlabel="t [s]", ylabel="$e_x$ [m]", title="position error")
    a4.set(xlabel="t [s]", ylabel="max gap [mm]", title="palm-object gap (separation)")
    a2.legend(loc="lower right", framealpha=0.8)
    for ax in (a3, a4):
        ax.legend(loc="upper right", framealpha=0.8)
    a1.legend(loc="center right", framealpha=0.8)
    fig.savefig(path)
    plt.close(fig)


# ---------------------------------------------------------------------------
# Text
# ---------------------------------------------------------------------------


@dataclass
class Comparison:
    """Everything a report shows for one scenario."""

    scenario_name: str
    results: list[RunResult]
    metrics: dict[str, dict[str, float]]  # controller -> metric -> value


def summary_paragraph(cmp: Comparison) -> str:
    """'What this shows': sentences generated from the numbers."""
    out = []
    sep = {k: m["separation_time"] for k, m in cmp.metrics.items()}
    separated = [k for k, v in sep.items() if v > 0]
    intact = [k for k, v in sep.items() if v == 0]
    for k in separated:
        m = cmp.metrics[k]
        out.append(
            f"`{k}` lost contact: a palm was off the object for {m['separation_time']:.3g} s "
            f"(largest gap {m['max_gap'] * 1e3:.3g} mm, {int(m['impacts'])} re-impacts); its own model "
            f"asked for up to {fmt(m['max_pull_demand'])} N of pull."
        )
    if intact:
        out.append(f"{', '.join(f'`{k}`' for k in intact)} kept both palms on the object throughout.")
    pos = {k: m["max_abs_position_error_steady"] for k, m in cmp.metrics.items()}
    fi = {k: m["max_abs_interaction_force_error_steady"] for k, m in cmp.metrics.items()}
    if pos:
        bp = min(pos, key=lambda k: pos[k] if math.isfinite(pos[k]) else math.inf)
        out.append(
            f"After the transient, the smallest position error is `{bp}`'s ({fmt(pos[bp])} m; "
            + ", ".join(f"`{k}` {fmt(v)} m" for k, v in pos.items() if k != bp)
            + ")."
        )
    if fi:
        bf = min(fi, key=lambda k: fi[k] if math.isfinite(fi[k]) else math.inf)
        out.append(
            f"The interaction force is held best by `{bf}` (max |e_I| {fmt(fi[bf])} N after the "
            "transient; " + ", ".join(f"`{k}` {fmt(v)} N" for k, v in fi.items() if k != bf) + ")."
        )
    bad = [k for k, m in cmp.metrics.items() if m.get("error_bound_excess", -1) > 1e-9]
    if bad:
        out.append("FINDING: the section 3.3 error bound is exceeded for " + ", ".join(bad) + ".")
    else:
        out.append("The section 3.3 error bound holds along every run.")
    return " ".join(out)


def _table_rows(cmp: Comparison) -> list[tuple[str, list[str], list[bool]]]:
    names = [r.controller for r in cmp.results]
    rows = []
    for key, label, rule in TABLE:
        vals = [cmp.metrics[n].get(key) for n in names]
        if all(v is None for v in vals):
            continue
        rows.append((label, [fmt(v) for v in vals], best_marks(vals, rule)))
    return rows


def markdown(cmp: Comparison, figures: Sequence[str]) -> str:
    sc = cmp.results[0].scenario
    names = [r.controller for r in cmp.results]
    lines = [
        f"# Comparison: {cmp.scenario_name}",
        "",
        sc.description.strip(),
        "",
        "## What this shows",
        "",
        summary_paragraph(cmp),
        "",
        "## Key metrics",
        "",
        "Best value per row in **bold**. Errors are desired minus actual; 'after transient' excludes the "
        f"first {_transient(sc):g} s.",
        "",
        "| metric | " + " | ".join(names) + " |",
        "|---|" + "---:|" * len(names),
    ]
    for label, vals, best in _table_rows(cmp):
        cells = [f"**{v}**" if b else v for v, b in zip(vals, best, strict=True)]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += ["", "## Figures", ""]
    for f in figures:
        lines += [f"![{f}]({f})", ""]
    lines += [
        "## Provenance",
        "",
        _provenance_text(),
        "",
        "## Resolved scenario",
        "",
        "```yaml",
        sc.to_yaml().rstrip(),
        "```",
        "",
    ]
    return "\n".join(lines)


def _transient(sc) -> float:
    return transient_of(sc)


def _provenance_text() -> str:
    v = package_versions()
    return (
        "Numbers from the paper: the sine reference `x_d = sin(w t)` (amplitude 1), `F_I_d = 5 N`, "
        "the zero-force start; the qualitative findings of its section 4. Everything else (masses, "
        "damping, stiffness, frequency, sample rate, poles, initial errors, MPC settings) is our "
        "documented choice, spelled out in the resolved scenario below. Versions: "
        + ", ".join(f"{k} {val}" for k, val in v.items())
        + "."
    )


def html_report(cmp: Comparison, figure_paths: Sequence[Path]) -> str:
    sc = cmp.results[0].scenario
    names = [r.controller for r in cmp.results]
    e = html.escape
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>{e(cmp.scenario_name)}</title><style>body{{font-family:sans-serif;max-width:60em;margin:auto}}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
        "td:first-child{text-align:left}img{max-width:100%}pre{background:#f6f6f6;padding:4px}</style></head><body>",
        f"<h1>Comparison: {e(cmp.scenario_name)}</h1><p>{e(sc.description.strip())}</p>",
        f"<h2>What this shows</h2><p>{e(summary_paragraph(cmp))}</p>",
        "<h2>Key metrics</h2><p>Best value per row in bold.</p><table><tr><th>metric</th>"
        + "".join(f"<th>{e(n)}</th>" for n in names)
        + "</tr>",
    ]
    for label, vals, best in _table_rows(cmp):
        parts.append(
            "<tr><td>"
            + e(label)
            + "</td>"
            + "".join(
                f"<td><b>{e(v)}</b></td>" if b else f"<td>{e(v)}</td>"
                for v, b in zip(vals, best, strict=True)
            )
            + "</tr>"
        )
    parts.append("</table><h2>Figures</h2>")
    for p in figure_paths:
        data = base64.b64encode(p.read_bytes()).decode("ascii")
        parts.append(f"<p><img alt='{e(p.name)}' src='data:image/png;base64,{data}'></p>")
    parts.append(f"<h2>Provenance</h2><p>{e(_provenance_text())}</p>")
    parts.append(f"<h2>Resolved scenario</h2><pre>{e(sc.to_yaml())}</pre></body></html>\n")
    return "".join(parts)


def _csv_value(v: float | None) -> str:
    """Exact (repr) value, or empty for n/a."""
    return "" if v is None or not math.isfinite(v) else repr(float(v))


def tidy_csv(cmp: Comparison) -> str:
    lines = ["scenario,controller,metric,value"]
    for ctrl, m in cmp.metrics.items():
        for key in sorted(m):
            v = m[key]
            lines.append(f"{cmp.scenario_name},{ctrl},{key},{_csv_value(v)}")
    return "\n".join(lines) + "\n"


def render_run_figures(result: RunResult) -> dict[str, bytes]:
    """The per-controller PNGs (Fig. 3/5 and 4/6 style), as file name -> bytes."""
    out = {}
    for kind, fn in (("forces", fig_forces), ("errors", fig_errors)):
        buf = io.BytesIO()
        fn(result, buf)
        out[f"{kind}_{result.controller}.png"] = buf.getvalue()
    return out


class FigurePool:
    """Renders each run's figures in a second process while the next run simulates.

    A simulation keeps one core busy and matplotlib another; on a 2-core
    machine this hides most of the figure time.  The worker is forked (so it
    starts with the modules already imported); where ``fork`` is not
    available, figures are rendered in this process when collected.  Use as a
    context manager; :meth:`submit` each finished run, then pass the pool to
    :func:`write_comparison`.
    """

    def __init__(self) -> None:
        self._futures: dict[str, Future[dict[str, bytes]] | RunResult] = {}
        self._pool: ProcessPoolExecutor | None = None
        if "fork" in mp.get_all_start_methods():
            pyplot()  # import matplotlib before forking
            self._pool = ProcessPoolExecutor(
                max_workers=1,
                mp_context=mp.get_context("fork"),
                initializer=worker_initializer,
                initargs=(os.getpid(),),
            )

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)

    def submit(self, result: RunResult) -> None:
        if self._pool is None:
            self._futures[result.controller] = result
        else:
            self._futures[result.controller] = self._pool.submit(render_run_figures, result)

    def collect(self, result: RunResult) -> dict[str, bytes]:
        job = self._futures.pop(result.controller, None)
        if isinstance(job, Future):
            return job.result()
        return render_run_figures(result)


def write_comparison(
    results: Sequence[RunResult], out_root: Path, figures: FigurePool | None = None
) -> tuple[Path, Comparison]:
    """Write ``out_root/<scenario>/`` (report.md, report.html, metrics.csv, PNGs) atomically.

    ``figures``: a :class:`FigurePool` the runs were submitted to (their
    figures were rendered in the background); ``None`` renders them here.
    """
    results = list(results)
    sc = results[0].scenario
    cmp = Comparison(sc.name, results, {r.controller: augment_metrics(r) for r in results})
    target = inside(Path(out_root), sc.name)
    with atomic_dir(target) as tmp:
        figs: list[Path] = []
        p = tmp / "overlay.png"
        fig_overlay(results, p)
        for r in results:
            pngs = figures.collect(r) if figures is not None else render_run_figures(r)
            for name, data in pngs.items():
                (tmp / name).write_bytes(data)
                figs.append(tmp / name)
        figs.append(p)
        write_text_atomic(tmp / "metrics.csv", tidy_csv(cmp))
        write_text_atomic(tmp / "report.md", markdown(cmp, [f.name for f in figs]))
        write_text_atomic(tmp / "report.html", html_report(cmp, figs))
        write_text_atomic(tmp / "scenario.yaml", sc.to_yaml())
        write_text_atomic(
            tmp / "manifest.json",
            dumps_json(manifest(sc.seed, {"controllers": [r.controller for r in results]})),
        )
    return target, cmp
