"""``mpc-push sweep``: run a sweep file locally or on a Dask cluster; a thin layer over
:mod:`mpc_push.experiments.sweep`.  Registered on the ``mpc-push`` group by ``cli/main.py``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click
from mpc_push_cli.common import EXIT_SIGINT, EXIT_SIGTERM, UserError, user_errors


@click.command()
@click.argument("file", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("results/sweeps"),
    show_default=True,
    help="Results root; writes OUT/<sweep name>/.",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Local worker processes [default: all cores].",
)
@click.option(
    "--scheduler",
    metavar="ADDRESS",
    default=None,
    help="Run on the Dask distributed scheduler at ADDRESS (e.g. tcp://host:8786) "
    "instead of local processes; needs mpc-push[dask] here and on the workers.",
)
@click.option(
    "--force",
    is_flag=True,
    help="Replace the summary of a different sweep definition stored in OUT/<name>/ "
    "(its stored runs are kept and reused where the hash matches).",
)
def sweep(**kwargs: Any) -> None:
    """Run every grid point x controller x seed of sweep FILE and write a summary.

    Writes OUT/<name>/: runs.csv (one row per run), summary.csv (one row per
    point and controller), report.md, report.html (self-contained), figures/,
    sweep.json (the definition) and runs/<hash>.json (one file per finished
    run). Rerunning skips the stored runs; a run that fails is recorded with
    its error and the sweep goes on.
    """
    user_errors(_sweep)(**kwargs)


def _sweep(file: Path, out: Path, workers: int | None, scheduler: str | None, force: bool) -> None:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )
    from rich.table import Table

    from mpc_push.experiments.sweep import default_workers, load_sweep, run_sweep
    from mpc_push.reporting.sweep import write_sweep_report

    if workers is not None and scheduler is not None:
        raise UserError("give --workers or --scheduler, not both")
    spec = load_sweep(file)
    where = f"Dask scheduler {scheduler}" if scheduler else f"{workers or default_workers()} local worker(s)"
    console = Console(stderr=True)
    console.print(
        f"{spec.name}: {len(spec.runs)} runs ({len(spec.points)} points x "
        f"{len(spec.controllers)} controllers x {len(spec.seeds)} seeds) on {where}"
    )
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TaskProgressColumn(),
        TimeElapsedColumn(),
        TextColumn("ETA"),
        TimeRemainingColumn(),
    )
    bar = Progress(*columns, console=console)
    task = bar.add_task("runs", total=None)

    def progress(done: int, total: int) -> None:
        if bar.tasks[0].total is None:  # the first call: after the checks, the stored runs
            bar.start()
            bar.update(task, total=total, completed=done)  # not a speed sample for the ETA
        else:
            bar.update(task, advance=done - bar.tasks[0].completed)

    try:
        outcome = run_sweep(
            spec,
            out,
            workers=workers,
            scheduler=scheduler,
            force=force,
            progress=progress,
            report=write_sweep_report,
        )
    except KeyboardInterrupt as exc:
        _stop(bar)
        code = getattr(exc, "exit_code", EXIT_SIGINT)
        what = "terminated" if code == EXIT_SIGTERM else "interrupted"
        click.echo(f"{what}: the finished runs are stored; rerun the same command to resume", err=True)
        sys.exit(code)
    finally:
        _stop(bar)

    console.print(
        f"{outcome.executed} run(s) executed, {outcome.cached} reused from "
        f"{outcome.folder / 'runs'}; "
        f"{outcome.errors} with an error"
    )
    table = Table(title=f"{spec.name}: success (no separation, no slip/drop)")
    table.add_column("controller")
    table.add_column("runs", justify="right")
    table.add_column("success", justify="right")
    table.add_column("errors", justify="right")
    for name in spec.controllers:
        runs = [r for r in outcome.runs if r.spec.controller == name]
        ok = sum(r.success for r in runs)
        table.add_row(
            name,
            str(len(runs)),
            f"{ok} ({100 * ok / len(runs):.0f} %)",
            str(sum(r.status == "error" for r in runs)),
        )
    Console().print(table)
    click.echo(f"wrote {outcome.folder}/report.md, report.html, runs.csv")
    if outcome.lost:
        click.echo(
            f"{outcome.lost} run(s) could not be executed (see runs.csv, status error); "
            "rerun the same command to retry them",
            err=True,
        )
        sys.exit(1)


def _stop(bar: Any) -> None:
    if bar.live.is_started:
        bar.stop()
