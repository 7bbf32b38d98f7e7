"""What every ``mpc-push`` command shares: one-line errors, signals, a closed stdout.

* A user error (:class:`mpc_push.errors.MpcPushError`) is one line on stderr
  and exit code 2.
* Ctrl-C (SIGINT) and SIGTERM are handled alike: one line saying what was
  kept, exit 130 or 143, no traceback (finished results are written
  atomically, so what is on disk is whole).  Workers ignore SIGINT and die with
  their parent (``mpc_push.experiments.processes``).
* A closed stdout (``mpc-push run ... | head -1``) does not stop the work:
  further output is dropped and the command finishes and writes its results.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable
from functools import wraps
from typing import Any, TypeVar

import click

from mpc_push.errors import MpcPushError

F = TypeVar("F", bound=Callable[..., Any])

#: Exit codes of the conventional ``128 + signal`` form.
EXIT_SIGINT = 130
EXIT_SIGTERM = 143


class UserError(click.ClickException):
    """A user error: message on stderr, exit code 2."""

    exit_code = 2


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C so the same clean-up runs."""

    exit_code = EXIT_SIGTERM


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated()


class _PipeSafe:
    """A text stream that turns a closed pipe into a quiet sink instead of an error."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream
        self.closed_pipe = False

    def write(self, text: str) -> int:
        if not self.closed_pipe:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._drop()
        return len(text)

    def flush(self) -> None:
        if not self.closed_pipe:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._drop()

    def _drop(self) -> None:
        self.closed_pipe = True
        try:  # the interpreter's final flush must not complain either
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, AttributeError):
            pass

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def install_process_handlers() -> None:
    """SIGTERM as :class:`Terminated` and a pipe-safe stdout; call once per command."""
    if not isinstance(sys.stdout, _PipeSafe) and sys.stdout is not None:
        sys.stdout = _PipeSafe(sys.stdout)  # type: ignore[assignment]
    try:
        signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # pragma: no cover - not the main thread (embedded use)
        pass


def user_errors(func: F) -> F:
    """Run a command body with the package's error, signal and pipe conventions."""

    @wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        install_process_handlers()
        try:
            return func(*args, **kwargs)
        except MpcPushError as exc:
            raise UserError(str(exc)) from None
        except KeyboardInterrupt as exc:
            code = getattr(exc, "exit_code", EXIT_SIGINT)
            what = "terminated" if code == EXIT_SIGTERM else "interrupted"
            click.echo(
                f"mpc-push: {what}; results finished before this point are written whole, "
                "nothing half-written is left",
                err=True,
            )
            sys.exit(code)

    return wrapper  # type: ignore[return-value]
