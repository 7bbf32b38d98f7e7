"""``mpc-push``: a thin click layer. Parse, call the library, print; no control logic.

Every error a user can cause is an :class:`mpc_push.MpcPushError`; it is shown
as one message (file, line, key) with exit code 2, never as a traceback.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import click
from mpc_push_cli.common import UserError, user_errors
from mpc_push_cli.sweep import sweep

from mpc_push.errors import MpcPushError
from mpc_push.metrics.registry import RUN_SUMMARY, spec

#: Rows of ``run``'s summary table: key and label with unit, from the metric registry.
SUMMARY_KEYS: tuple[tuple[str, str], ...] = tuple((key, spec(key).title) for key in RUN_SUMMARY)


#: ``--set KEY.PATH=VALUE`` (repeatable), parsed and validated exactly like the file.
set_option = click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY.PATH=VALUE",
    help="Override a scenario value with the file's strict parsing, e.g. --set duration=1.0 "
    "(repeatable; applies to every FILE).",
)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="mpc-push")
def main() -> None:
    """Coordinated two-arm pushing: the paper's controller vs an OSQP MPC."""


@main.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@set_option
@user_errors
def validate(files: Sequence[Path], overrides: Sequence[str]) -> None:
    """Check scenario FILES; print OK or the first error of each (exit 2 if any fails)."""
    from mpc_push.config.scenario import load_scenario

    errors = []
    for path in files:
        try:
            sc = load_scenario(path, overrides)
        except MpcPushError as exc:
            errors.append(str(exc))
            click.echo(str(exc), err=True)
        else:
            click.echo(f"{path}: OK ({sc.name}: {', '.join(sc.controllers)})")
    if errors:
        sys.exit(2)


@main.command()
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--controller",
    "controllers",
    multiple=True,
    metavar="NAME",
    help="Run only this controller (repeatable). Default: all of the scenario's.",
)
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("results"),
    show_default=True,
    help="Output folder; writes OUT/<scenario>/<controller>/.",
)
@set_option
@user_errors
def run(file: Path, controllers: Sequence[str], out: Path, overrides: Sequence[str]) -> None:
    """Run the controllers of scenario FILE on its truth plant and write the results.

    Per controller: trajectory.csv (one row per control step), metrics.json,
    scenario.yaml (resolved, every default spelled out) and manifest.json.
    An existing OUT/<scenario>/<controller>/ is replaced whole.
    """
    from mpc_push.config.scenario import load_scenario
    from mpc_push.experiments.runner import run_controller, write_run

    sc = load_scenario(file, overrides)
    names = list(controllers) or list(sc.controllers)
    for name in names:
        if name not in sc.controllers:
            raise UserError(
                f"{file}: no controller named {name!r} (scenario has: {', '.join(sc.controllers)})"
            )
    results = []
    for name in names:
        res = run_controller(sc, name)
        path = write_run(res, out, {"scenario_file": str(file), "overrides": list(overrides)})
        results.append(res)
        if res.log.failure:
            click.echo(f"{name}: run failed: {res.log.failure}", err=True)
        click.echo(f"wrote {path}")
    _print_summary(sc.name, results)


@main.command()
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("results"),
    show_default=True,
    help="Output folder; writes OUT/<scenario>/.",
)
@click.option(
    "--controllers",
    "controllers",
    default="",
    metavar="A,B",
    help="Comma-separated subset of controllers (default: all of each scenario's).",
)
@set_option
@user_errors
def compare(files: Sequence[Path], out: Path, controllers: str, overrides: Sequence[str]) -> None:
    """Run every controller of each scenario FILE under identical conditions and write a report.

    Writes OUT/<scenario>/: report.md, report.html (self-contained), metrics.csv
    (tidy), PNG figures in the style of the paper's Figs. 3-6 and overlays.
    All files are validated before anything runs or is written.
    """
    from mpc_push.config.scenario import load_scenario
    from mpc_push.experiments.runner import run_controller
    from mpc_push.reporting.compare import FigurePool, write_comparison

    wanted = [c.strip() for c in controllers.split(",") if c.strip()]
    scenarios = [(f, load_scenario(f, overrides)) for f in files]  # all validated up front
    seen: dict[str, Path] = {}
    for f, sc in scenarios:
        if sc.name in seen:
            raise UserError(f"{f}: scenario name {sc.name!r} is also used by {seen[sc.name]}")
        seen[sc.name] = f
        missing = [c for c in wanted if c not in sc.controllers]
        if missing:
            raise UserError(
                f"{f}: no controller named {', '.join(map(repr, missing))} "
                f"(scenario has: {', '.join(sc.controllers)})"
            )
    t_all = time.perf_counter()
    for _, sc in scenarios:
        names = wanted or list(sc.controllers)
        t0 = time.perf_counter()
        results = []
        with FigurePool() as figures:  # each run's figures render while the next one simulates
            for name in names:
                res = run_controller(sc, name)
                if res.log.failure:
                    click.echo(f"{sc.name}/{name}: run failed: {res.log.failure}", err=True)
                results.append(res)
                figures.submit(res)
            sim_wall = time.perf_counter() - t0
            path, cmp = write_comparison(results, out, figures)
        click.echo(
            f"wrote {path} (simulation {sim_wall:.2f} s wall for "
            f"{sum(r.metrics['duration'] for r in results):.3g} s simulated)"
        )
        _print_comparison(cmp)
    click.echo(f"total {time.perf_counter() - t_all:.2f} s")


def _print_comparison(cmp: Any) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from mpc_push.reporting.compare import TABLE, best_marks, fmt

    names = list(cmp.metrics)
    table = Table(title=f"{cmp.scenario_name} (best per row in bold green)")
    table.add_column("metric")
    for n in names:
        table.add_column(n, justify="right")
    for key, label, better in TABLE:
        vals = [cmp.metrics[n].get(key) for n in names]
        if all(v is None for v in vals):
            continue
        marks = best_marks(vals, better)
        table.add_row(
            escape(label),  # a unit like [s] is not markup
            *(f"[bold green]{fmt(v)}*[/]" if b else fmt(v) for v, b in zip(vals, marks, strict=True)),
        )
    Console().print(table)


@main.command()
@click.option(
    "--out",
    "out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the schema to this file (atomically) instead of stdout.",
)
@user_errors
def schema(out: Path | None) -> None:
    """Print the scenario JSON Schema (for editors with a YAML language server)."""
    import json

    from mpc_push.config.scenario import scenario_json_schema
    from mpc_push.experiments.outputs import write_text_atomic

    text = json.dumps(scenario_json_schema(), indent=2, sort_keys=True) + "\n"
    if out is None:
        click.echo(text, nl=False)
    else:
        write_text_atomic(out, text)


def _print_summary(title: str, results: Sequence[Any]) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=title)
    table.add_column("metric")
    for r in results:
        table.add_column(r.controller, justify="right")
    for key, label in SUMMARY_KEYS:
        table.add_row(escape(label), *(_fmt(r.metrics.get(key)) for r in results))  # [s] is no markup
    Console().print(table)


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


main.add_command(sweep)


if __name__ == "__main__":  # pragma: no cover
    main()
