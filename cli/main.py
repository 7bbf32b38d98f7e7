"""``mpc-push``: a thin click layer. Parse, call the library, print; no control logic.

Every error a user can cause is an :class:`mpc_push.MpcPushError`; it is shown
as one message (file, line, key) with exit code 2, never as a traceback.
"""

from __future__ import annotations

import math
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from mpc_push.errors import ConfigError, MpcPushError
from mpc_push.metrics.registry import RUN_SUMMARY, spec

from .common import (
    STARTED_KEY,
    PathValue,
    UserError,
    _input_escaped,
    _one_line,
    _short,
    check_out,
    check_out_file,
    count,
    guard_stdout,
    plain_help,
    seconds_since_start,
    stdout_failed,
    sweep_size,
    unique_names,
    user_errors,
)
from .progress import Step, step
from .sweep import sweep, sweep_diff

if TYPE_CHECKING:
    from mpc_push.controllers.base import Controller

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


class _Command(click.Group):
    """The command group, with every way out of the program under the package's conventions.

    A usage error of click's own (an unknown option, a missing argument or
    option value, a value out of an option's range, no command at all) is one
    line naming the help of the command it belongs to, exit 2, not click's
    usage block; and whatever ends the program (``--help``, ``--version``, a
    command, its own ``sys.exit``), a standard output that failed is then one
    line and exit 1 (:func:`~mpc_push_cli.common.stdout_failed`).  Help texts
    come from the docstrings with their reStructuredText markup shown plainly
    (:func:`~mpc_push_cli.common.plain_help`).
    """

    def add_command(self, cmd: click.Command, name: str | None = None) -> None:
        cmd.help = plain_help(cmd.help)
        for param in cmd.params:
            if isinstance(param, click.Option):
                param.help = plain_help(param.help)
        super().add_command(cmd, name)

    def invoke(self, ctx: click.Context) -> Any:
        ctx.meta.setdefault(STARTED_KEY, time.monotonic())  # seconds_since_start
        try:
            return super().invoke(ctx)
        except click.UsageError as exc:
            # click's parser raises some errors (an option with no value) without the context of
            # the command they belong to: name that command's help, not the group's
            name = ctx.invoked_subcommand
            cmd = self.get_command(ctx, name) if name else None
            if exc.ctx is None and cmd is not None:
                exc.ctx = click.Context(cmd, info_name=name, parent=ctx)
            raise

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        **extra: Any,
    ) -> Any:
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        guard_stdout()
        try:
            result = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
            code: Any = result if isinstance(result, int) else 0
        except click.exceptions.NoArgsIsHelpError as exc:  # no command: its message is the whole help
            where = exc.ctx.command_path if exc.ctx is not None else "mpc-push"
            commands = ", ".join(self.list_commands(exc.ctx)) if exc.ctx is not None else ""
            click.echo(f"Error: no command given; one of: {commands} (see '{where} --help')", err=True)
            code = exc.exit_code
        except click.UsageError as exc:
            where = exc.ctx.command_path if exc.ctx is not None else "mpc-push"
            click.echo(f"Error: {_one_line(exc.format_message())} (see '{where} --help')", err=True)
            code = exc.exit_code
        except click.ClickException as exc:
            exc.show()
            code = exc.exit_code
        except click.exceptions.Abort:
            click.echo("Aborted!", err=True)
            code = 1
        except SystemExit as exc:
            code = exc.code
        stdout_failed(exit_now=code in (0, None))
        sys.exit(code)


@click.group(cls=_Command, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="mpc-push")
def main() -> None:
    """Coordinated two-arm pushing: the paper's controller vs an OSQP MPC."""


@main.command()
@click.argument("files", nargs=-1, required=True, type=PathValue(dir_okay=False, path_type=Path))
@set_option
@user_errors
def validate(files: Sequence[Path], overrides: Sequence[str]) -> None:
    """Check scenario or sweep FILES; print OK or the errors of each (exit 2 if any fails).

    A file with a sweep's top-level keys (``base``, ``axes``, ...) is a sweep
    file: it is checked with its base scenario and every grid point, and the
    run count is printed. --set applies to scenarios; with a sweep file it is
    refused (exit 2): `mpc-push sweep` takes no --set, a sweep's own
    ``overrides`` set its base.
    """
    from mpc_push.config.safe_yaml import read_yaml_file
    from mpc_push.config.scenario import scenario_from_document

    errors = []
    for path in files:
        try:
            doc = read_yaml_file(path)  # once: a pipe or a FIFO gives its text only once
            if _is_sweep_document(doc.value):
                from mpc_push.experiments.sweep_definition import load_sweep

                if overrides:  # mpc-push sweep takes no --set: checking with one would check another sweep
                    raise MpcPushError(
                        f"{path}: --set applies to scenarios, not to a sweep definition "
                        "(set its base's values in the sweep's 'overrides' list)"
                    )
                sw = load_sweep(path, doc)
                click.echo(f"{path}: OK (sweep {sw.name}: {count(len(sw.runs), 'run')} = {sweep_size(sw)})")
                continue
            sc = scenario_from_document(doc, overrides)
            from mpc_push.experiments.runner import check_buildable

            try:  # the rule run and compare apply: every controller accepts its model
                check_buildable(sc, list(sc.controllers))
            except ConfigError:
                raise  # names the file, the line and the key already
            except MpcPushError as exc:
                raise MpcPushError(f"{path}: {exc}") from None
        except MpcPushError as exc:
            text = _short(_input_escaped(exc))
            errors.append(text)
            click.echo(text, err=True)
        else:
            click.echo(f"{path}: OK ({sc.name}: {', '.join(sc.controllers)})")
            note = _short_run_note(sc)
            if note:
                click.echo(f"{path}: note: {note}", err=True)
    if errors:
        sys.exit(2)


def _is_sweep_document(value: Any) -> bool:
    """A sweep definition (:func:`mpc_push.config.kinds.document_kind`), or a mapping with top-level
    ``base`` or ``axes`` that also has a scenario's keys (checked as a sweep: its errors name them)."""
    from mpc_push.config.kinds import document_kind

    kind = document_kind(value)
    marked = isinstance(value, dict) and ("axes" in value or "base" in value)
    return kind == "sweep" or (kind is None and marked)


def _short_run_note(sc: Any) -> str | None:
    from mpc_push.reporting.compare import short_run_note

    return short_run_note(sc)


@main.command()
@click.argument("file", type=PathValue(dir_okay=False, path_type=Path))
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
    type=PathValue(path_type=Path),  # checked by check_out: one line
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
    from mpc_push.experiments.outputs import check_targets
    from mpc_push.experiments.runner import check_buildable, run_controller, write_run

    sc = load_scenario(file, overrides)
    names = unique_names(controllers, "--controller") or list(sc.controllers)
    for name in names:
        if name not in sc.controllers:
            raise UserError(
                f"{file}: no controller named {name!r} (scenario has: {', '.join(sc.controllers)})"
            )
    built = check_buildable(sc, names)  # a controller that refuses its model: before any run
    check_out(out)  # before any simulation
    check_targets(out, sc.name, names)
    results = []
    for name in names:
        res = run_controller(sc, name, built.pop(name, None))
        path = write_run(res, out, {"scenario_file": str(file), "overrides": list(overrides)})
        results.append(res)
        if res.log.failure:
            click.echo(f"{name}: run failed: {res.log.failure}", err=True)
        click.echo(f"wrote {path}")
    _print_summary(sc.name, results)
    _exit_if_all_failed(results, sc.name)


@main.command()
@click.argument("files", nargs=-1, required=True, type=PathValue(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out",
    type=PathValue(path_type=Path),  # checked by check_out: one line
    default=Path("results"),
    show_default=True,
    help="Output folder; writes OUT/<scenario>/ (report at the top, one folder per controller).",
)
@click.option(
    "--animate",
    is_flag=True,
    help="Also write OUT/<scenario>/<controller>/animation.gif per controller, linked from the report "
    "(see mpc-push animate).",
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
def compare(
    files: Sequence[Path], out: Path, animate: bool, controllers: str, overrides: Sequence[str]
) -> None:
    """Run every controller of each scenario FILE under identical conditions and write a report.

    Writes OUT/<scenario>/: report.md, report.html (self-contained), metrics.csv
    (tidy), PNG figures in the style of the paper's Figs. 3-6 and overlays,
    and per controller OUT/<scenario>/<controller>/ with the same files as
    `run` (trajectory.csv, metrics.json, scenario.yaml, manifest.json).
    All files are validated before anything runs or is written.

    \b
    Rule for an existing OUT/<scenario>/: compare replaces what compare wrote
    last time (listed in its manifest.json) and keeps everything else, e.g. a
    `run` folder of a controller it did not run, an animation or your files;
    a controller folder it writes replaces an older one of that name whole
    (as `run` does). See docs/outputs.md.
    """
    from mpc_push.config.scenario import load_scenario
    from mpc_push.reporting.compare_figures import FigurePool

    items = [c.strip() for c in controllers.split(",")] if controllers.strip() else []
    if "" in items:
        raise UserError(f"--controllers: an empty name in {controllers!r} (give A,B with no empty item)")
    wanted = unique_names(items, "--controllers")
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
    # The figure workers start now and load matplotlib while this process builds the
    # controllers; they render each run's figures while the next one simulates. On an error
    # (or Ctrl-C) leaving the block stops them at once.
    with FigurePool() as figures:
        spent = _compare(scenarios, wanted, out, animate, overrides, figures)
    parts = [f"simulation {spent.simulation:.2f} s", f"report {spent.report:.2f} s"]
    if animate:
        parts.append(f"animations {spent.animations:.2f} s")
    wall = seconds_since_start()
    rest = wall - spent.simulation - spent.report - spent.animations
    parts.append(f"start-up, checks and printing {rest:.2f} s")
    # wrapped at 80 columns between the parts, never inside one
    text = f"total {wall:.2f} s wall: " + ", ".join(p.replace(" ", "\0") for p in parts)
    click.echo(textwrap.fill(text, 80, break_on_hyphens=False).replace("\0", " "))
    if spent.failed:
        _exit_failed(", ".join(spent.failed))


class _Spent:
    """Wall seconds of compare's phases, summed over its files, and the scenarios where every run failed."""

    def __init__(self) -> None:
        self.simulation = self.report = self.animations = 0.0
        self.failed: list[str] = []


def _compare(
    scenarios: Sequence[tuple[Path, Any]],
    wanted: Sequence[str],
    out: Path,
    animate: bool,
    overrides: Sequence[str],
    figures: Any,
) -> _Spent:
    from mpc_push.experiments.outputs import check_targets
    from mpc_push.experiments.runner import check_buildable, run_controller
    from mpc_push.reporting.compare import ANIMATION_FILE, comparison_files, write_comparison

    built: dict[Path, dict[str, Controller]] = {}  # each controller built once, checked before any run
    for f, sc in scenarios:
        built[f] = check_buildable(sc, wanted or list(sc.controllers))  # before any run
    check_out(out)  # before any simulation
    for _, sc in scenarios:
        names = wanted or list(sc.controllers)
        check_targets(out, sc.name, names, comparison_files(names))
    spent = _Spent()
    for i, (f, sc) in enumerate(scenarios, 1):
        names = wanted or list(sc.controllers)
        where = f"[file {i}/{len(scenarios)}] {sc.name}"
        t0, started = time.perf_counter(), time.time()
        results = []
        note = _short_run_note(sc)
        if note:
            click.echo(f"{sc.name}: note: {note}", err=True)
        for j, name in enumerate(names, 1):
            if len(scenarios) > 1 or len(names) > 1:
                click.echo(f"{where}: running {name} ({j}/{len(names)})", err=True)
            res = run_controller(sc, name, built[f].pop(name, None))
            if res.log.failure:
                click.echo(f"{sc.name}/{name}: run failed: {res.log.failure}", err=True)
            results.append(res)
            figures.submit(res)  # renders while the next run simulates
        sim_wall = time.perf_counter() - t0
        t_report, animations = time.perf_counter(), spent.animations
        gifs: list[tuple[Any, int]] = []  # (result, frames) of each animation written
        click.echo(f"{where}: writing report", err=True)
        with step(f"{where}: report", "figure set") as bar:
            path, cmp = write_comparison(
                results,
                out,
                figures,
                {"scenario_file": str(f), "overrides": list(overrides)},
                started=started,
                notify=lambda line: click.echo(f"note: {line}", err=True),
                animate=_gif_writer(where, sc.name, gifs, spent) if animate else None,
                progress=bar.update,
            )
        spent.simulation += sim_wall
        spent.report += time.perf_counter() - t_report - (spent.animations - animations)  # each once
        for r, frames in gifs:
            click.echo(f"wrote {path / r.controller / ANIMATION_FILE} ({count(frames, 'frame')})")
        click.echo(
            f"wrote {path} (simulation {sim_wall:.2f} s wall for "
            f"{sum(r.metrics['duration'] for r in results):.3g} s simulated)"
        )
        _print_comparison(cmp)
        if _all_failed(results):
            spent.failed.append(sc.name)
    return spent


def _gif_writer(where: str, scenario: str, written: list[Any], spent: _Spent) -> Any:
    """compare's ``animate(result, path)``: the run's GIF at ``path``, with its progress; each one
    is noted in ``written`` (result, frames) and its seconds in ``spent.animations``."""
    from mpc_push.reporting.animation import animate_columns

    def animate(r: Any, path: Path) -> None:
        t0 = time.perf_counter()
        with step(f"{where}/{r.controller}: animation", "frame") as bar:
            gif = animate_columns(
                r.log.columns, path, title=f"{scenario} / {r.controller}", progress=_frames(bar, path)
            )
        written.append((r, gif.frames))
        spent.animations += time.perf_counter() - t0

    return animate


def _status(result: Any) -> Any:
    """The run's :class:`~mpc_push.metrics.status.RunStatus` (from its metrics and failure)."""
    from mpc_push.metrics.status import RunStatus

    return RunStatus.of(result.metrics, result.log.failure)


def _all_failed(results: Sequence[Any]) -> bool:
    """Every run's status is ``failed`` (a table of a lost object's numbers is not a success)."""
    return bool(results) and all(_status(r).state == "failed" for r in results)


def _exit_failed(scenarios: str) -> None:
    click.echo(
        f"mpc-push: every controller of {scenarios} failed (see each run's status above); "
        "the results written say how and where",
        err=True,
    )
    sys.exit(1)


def _exit_if_all_failed(results: Sequence[Any], scenario: str) -> None:
    """Exit 1 when every run's status is ``failed`` (docs/cli.md, "Exit codes")."""
    if _all_failed(results):
        _exit_failed(scenario)


def _print_status(console: Any, results: Sequence[Any]) -> None:
    """One line per run, before anything else of the summary: ``<controller>: <status>``."""
    from rich.markup import escape

    colour = {"ok": "green", "degraded": "yellow", "failed": "bold red"}
    for r in results:
        st = _status(r)
        rest = st.text[len(st.state) :]
        console.print(
            f"{escape(r.controller)}: [{colour[st.state]}]{st.state}[/]{escape(rest)}", soft_wrap=True
        )


def _print_comparison(cmp: Any) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from mpc_push.reporting.compare import NA_NOTE, TABLE, best_marks, metric_text

    names = list(cmp.metrics)
    table = Table(title=f"{cmp.scenario_name} (best per row in bold green, marked *)")
    table.add_column(escape("metric [unit]"))
    for n in names:
        table.add_column(n, justify="right")
    cells: list[str] = []
    for key, label, better in TABLE:
        vals = [cmp.metrics[n].get(key) for n in names]
        if all(v is None for v in vals):
            continue
        marks = best_marks(vals, better, key)
        shown = [metric_text(key, v) for v in vals]
        cells += shown
        table.add_row(
            escape(label),  # a unit like [s] is not markup
            *(f"[bold green]{t}*[/]" if b else t for t, b in zip(shown, marks, strict=True)),
        )
    console = Console()
    _print_status(console, cmp.results)
    _print_degraded(console, cmp.metrics)
    console.print(table)
    _print_legend(console, cmp.results[0].scenario, names)
    notes = [NA_NOTE] if "n/a" in cells else []  # said only where a cell shows it
    console.print(escape(" ".join([*notes, "Values within a metric's tolerance of zero show as 0."])))


def _print_legend(console: Any, sc: Any, names: Sequence[str]) -> None:
    """What each controller column is: type, one-line summary, key settings."""
    from rich.markup import escape

    from mpc_push.reporting.compare import controller_rows

    for name, kind, what, settings in controller_rows(sc, names):
        console.print(escape(f"{name}: {kind}, {what} ({settings})"))


@main.command()
@click.option(
    "--out",
    "out",
    type=PathValue(dir_okay=False, path_type=Path),
    default=None,
    help="Write the schema to this file (atomically) instead of stdout.",
)
@user_errors
def schema(out: Path | None) -> None:
    """Print the scenario JSON Schema (for editors with a YAML language server)."""
    import json

    from mpc_push.config.scenario import scenario_json_schema
    from mpc_push.experiments.outputs import write_text_atomic

    if out is not None:
        check_out_file(out)
    text = json.dumps(scenario_json_schema(), indent=2, sort_keys=True) + "\n"
    if out is None:
        click.echo(text, nl=False)
    else:
        write_text_atomic(out, text)
        click.echo(f"wrote {out}")


run_dir_argument = click.argument(
    "run_dir", metavar="RUN_DIR", type=PathValue(file_okay=False, path_type=Path)
)


class Bounded(click.FloatRange):
    """click's FloatRange (its bounds in --help), refused in one line like every other bad input.

    A value outside the range (or not a number) is a :class:`UserError` (``Error: --fps: ...``,
    exit 2) instead of click's usage block of four lines.
    """

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        name = "/".join(param.opts) if param is not None and param.opts else "value"
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise UserError(f"{name}: expected a number, got {str(value)[:80]!r}") from None
        if math.isnan(number):
            raise UserError(f"{name}: expected a number, got {value!r}")
        try:
            return super().convert(number, param, ctx)
        except click.BadParameter as exc:
            raise UserError(f"{name}: {exc.message}") from None


#: Frames per second of an animation.  A GIF stores each frame's delay in whole hundredths of a
#: second (at most 655.35 s): 100 fps is its fastest, 0.01 fps (100 s a frame) well inside.
FPS_RANGE = Bounded(min=0.01, max=100.0)
#: Seconds of run per second of video: a microsecond per second (slow motion) to 1e6 s per second.
SPEED_RANGE = Bounded(min=1e-6, max=1e6)


@main.command()
@run_dir_argument
@click.option(
    "--out",
    "out",
    type=PathValue(dir_okay=False, path_type=Path),
    default=None,
    help="Animation file, .gif or .mp4 (.mp4 needs ffmpeg on PATH). Default: RUN_DIR/animation.gif.",
)
@click.option(
    "--fps",
    type=FPS_RANGE,
    default=20.0,
    show_default=True,
    help="Frames per second of the video (a GIF's frame delay is in hundredths of a second).",
)
@click.option(
    "--speed",
    type=SPEED_RANGE,
    default=1.0,
    show_default=True,
    help="Seconds of run per second of video (0.2: five times slower than real time).",
)
@click.option("--start", type=float, default=None, metavar="T", help="First time shown [s] (default: 0).")
@click.option("--end", type=float, default=None, metavar="T", help="Last time shown [s] (default: the end).")
@user_errors
def animate(
    run_dir: Path, out: Path | None, fps: float, speed: float, start: float | None, end: float | None
) -> None:
    """Animate a run: palm 1 | object | palm 2 on the line, forces as arrows, separation highlighted.

    RUN_DIR is a `run` folder OUT/<scenario>/<controller>/ or a controller
    folder of a `compare` output (it holds trajectory.csv). The main panel is
    the object's frame, to scale in mm, so gaps of millimetres are visible
    while the object travels metres (a strip above shows the world frame, one
    below the gaps against time). One frame every SPEED/FPS s of run, from
    --start to --end, at most 3000 frames.
    """
    from mpc_push.reporting.animation import animate_run

    if out is not None:
        check_out_file(out)
    elif run_dir.is_dir():  # the default file is replaced only if it is a regular one
        check_out_file(run_dir / "animation.gif", what="animate")
    target = out if out is not None else run_dir / "animation.gif"
    with step(f"animating {_one_line(str(target))}", "frame") as bar:
        res = animate_run(
            run_dir, out, fps=fps, speed=speed, start=start, end=end, progress=_frames(bar, target)
        )
    click.echo(
        f"wrote {res.path} ({count(res.frames, 'frame')}, {res.span[0]:g}..{res.span[1]:g} s, "
        f"{res.separated_frames} with a palm separated)"
    )


def _frames(bar: Step, target: Path) -> Any:
    """An animation's ``progress(done, frames)`` on ``bar``; the encoding after the last frame named."""
    encoding = "encoding the video" if target.suffix.lower() == ".mp4" else "encoding the GIF"

    def progress(done: int, total: int) -> None:
        bar.update(done, total, encoding if done == total else "")

    return progress


@main.command()
@run_dir_argument
@click.option(
    "--out",
    "out",
    type=PathValue(file_okay=False, path_type=Path),
    default=None,
    help="Folder for the figures (default: RUN_DIR).",
)
@user_errors
def plot(run_dir: Path, out: Path | None) -> None:
    """Draw a run's trajectory figures as PNG and SVG.

    RUN_DIR as for `animate`. Writes plot_position (x_o, x_d and e_x),
    plot_forces (F1, F2; F_I with F_I_d) and plot_gaps (gap1, gap2), each
    .png and .svg, with the separated intervals shaded; other files in the
    folder are left alone.
    """
    from mpc_push.reporting.run_plots import PLOT_FILES, read_run, write_run_plots

    if out is not None:
        check_out(out)
    target = out if out is not None else run_dir
    if target.is_dir():  # each file is replaced only if it is a regular one: before any work
        for name in PLOT_FILES:
            check_out_file(target / name, what="plot")
    for path in write_run_plots(read_run(run_dir), out):
        click.echo(f"wrote {path}")


def _print_degraded(console: Any, metrics: Any) -> None:
    """First, before any table: each run that spent more than the documented share on a fallback."""
    from rich.markup import escape

    from mpc_push.reporting.compare import degraded_sentences

    for name, why in degraded_sentences(metrics):
        console.print(f"[bold red]DEGRADED[/] {escape(name)}: {escape(why)}.")


def _print_summary(title: str, results: Sequence[Any]) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from mpc_push.reporting.compare import NA_NOTE, metric_text

    table = Table(title=title)
    table.add_column(escape("metric [unit]"))
    for r in results:
        table.add_column(r.controller, justify="right")
    cells: list[str] = []
    for key, label in SUMMARY_KEYS:
        shown = [metric_text(key, r.metrics.get(key)) for r in results]
        cells += shown
        table.add_row(escape(label), *shown)
    console = Console()
    _print_status(console, results)
    _print_degraded(console, {r.controller: r.metrics for r in results})
    console.print(table)
    if results:
        sc = results[0].scenario
        _print_legend(console, sc, [r.controller for r in results])
        notes = [NA_NOTE] if "n/a" in cells else []  # said only where a cell shows it
        note = _short_run_note(sc)
        if note:
            notes.append(note)
        if notes:
            console.print(escape(" ".join(notes)))


main.add_command(sweep)
main.add_command(sweep_diff)


if __name__ == "__main__":  # pragma: no cover
    main()
