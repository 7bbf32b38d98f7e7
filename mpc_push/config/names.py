"""The name rule: scenario, controller and sweep names become folder names.

One rule for every name a user gives and every path component the package
writes (:func:`mpc_push.experiments.outputs.check_name` applies it to output
paths): ASCII letters, digits, ``_`` and ``-``, 1 to 64 characters.
"""

from __future__ import annotations

import re
from typing import Annotated, Any

from pydantic import AfterValidator, WithJsonSchema

__all__ = ["NAME_MAX_LENGTH", "NAME_PATTERN", "NAME_RULE", "Name", "is_name"]

NAME_PATTERN = r"^[A-Za-z0-9_-]+$"
"""The characters of a name (a regular expression, as the JSON Schema states it)."""
NAME_MAX_LENGTH = 64
"""Longest name, in characters."""
NAME_RULE = f"[A-Za-z0-9_-]+ (at most {NAME_MAX_LENGTH} characters)"
"""The rule as messages state it: ``names must match {NAME_RULE}, got ...``."""

_NAME = re.compile(NAME_PATTERN)


def is_name(value: Any) -> bool:
    """True when ``value`` is a string that follows the name rule."""
    return isinstance(value, str) and len(value) <= NAME_MAX_LENGTH and _NAME.fullmatch(value) is not None


def _check(value: str) -> str:
    if not is_name(value):
        raise ValueError(f"names must match {NAME_RULE}, got {value!r}")
    return value


Name = Annotated[
    str,
    AfterValidator(_check),
    WithJsonSchema({"type": "string", "pattern": NAME_PATTERN, "minLength": 1, "maxLength": NAME_MAX_LENGTH}),
]
"""A string that follows the name rule (a schema field type; also usable as a mapping key type)."""
