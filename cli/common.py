"""What every ``mpc-push`` command shares: user errors as one line and exit code 2."""

from __future__ import annotations

from collections.abc import Callable
from functools import wraps
from typing import Any, TypeVar

import click

from mpc_push.errors import MpcPushError

F = TypeVar("F", bound=Callable[..., Any])


class UserError(click.ClickException):
    """A user error: message on stderr, exit code 2."""

    exit_code = 2


def user_errors(func: F) -> F:
    @wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except MpcPushError as exc:
            raise UserError(str(exc)) from None

    return wrapper  # type: ignore[return-value]
