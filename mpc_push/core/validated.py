"""Frozen, validated value objects: one declaration of each rule, two ways in.

The package's value objects (:class:`~mpc_push.core.model.Params`,
:class:`~mpc_push.core.task.Task`, the disturbances and the sensor noise of
:mod:`mpc_push.sim`) are pydantic models derived from :class:`Validated`.
Their constraints are declared once, on the fields, and serve both ways of
building one:

* **Python** (``Params(mo=-1.0)``): a bad value raises
  :class:`~mpc_push.errors.ParameterError` naming the argument, e.g.
  ``mo: mass must be > 0, got -1.0``; positional arguments fill the fields in
  declaration order (a ``type`` tag first is skipped).
* **A scenario file**: the configuration schema holds these classes directly
  and validates them with ``model_validate``, which never calls
  ``__init__``; pydantic's errors keep their key paths, and
  :mod:`mpc_push.config.diagnostics` turns them into ``file:line key.path:``
  messages.

Numbers are strict (:data:`Finite`, :data:`Positive`, :data:`NonNegative`):
``"0.1"`` or ``True`` is not a number.  A :class:`Wording` next to a
constraint says how the Python message names the value; a validator that
objects to a value *below* its field raises :class:`LocatedError`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError

from mpc_push.errors import ParameterError

__all__ = [
    "NOISE_MAX",
    "QUANTITY_MAX",
    "QUANTITY_MIN",
    "Divisor",
    "Finite",
    "KeyPath",
    "LocatedError",
    "NonNegative",
    "NoiseStd",
    "NonNegativeQuantity",
    "Positive",
    "PositiveQuantity",
    "Quantity",
    "Validated",
    "Wording",
    "format_path",
]

PathPart = str | int
KeyPath = tuple[PathPart, ...]
"""A path into nested data: mapping keys and list indices, e.g. ``("schedule", 2, 0)``."""


def format_path(path: Sequence[PathPart]) -> str:
    """``("controllers", "mpc", "poles", 1)`` -> ``controllers.mpc.poles[1]``."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


@dataclass(frozen=True)
class Wording:
    """How a Python-side message names a field: ``label: [what ]must be > 0[ unit], got x``.

    Attributes
    ----------
    label : str, optional
        The name in the message (default: the argument's name).
    what : str
        A noun before the bound (``mass`` gives ``mass must be > 0``).
    unit : str
        The unit after the bound (``s`` gives ``must be >= 0 s``).
    """

    label: str | None = None
    what: str = ""
    unit: str = ""


class LocatedError(ValueError):
    """A validator's complaint about a value below the field it validates.

    ``loc`` is the key path below the field (``(2, 0)``: item 2, element 0);
    both the Python message and the file diagnostics append it to the field's.
    """

    def __init__(self, loc: KeyPath, message: str) -> None:
        super().__init__(f"{format_path(loc)}: {message}" if loc else message)
        self.loc = tuple(loc)
        self.message = message


Finite = Annotated[float, Strict(), Field(allow_inf_nan=False)]
"""A finite real number (an int is accepted and becomes a float; a string or bool is not)."""
Positive = Annotated[float, Strict(), Field(gt=0.0, allow_inf_nan=False)]
"""A finite number > 0."""
NonNegative = Annotated[float, Strict(), Field(ge=0.0, allow_inf_nan=False)]
"""A finite number >= 0."""

# ---------------------------------------------------------------------------
# Ranges: how large (and how small) a physical quantity of a scenario may be
# ---------------------------------------------------------------------------

QUANTITY_MAX = 1e6
"""Largest magnitude of a physical quantity, in its SI unit: a length [m], velocity [m/s], force [N],
impulse [N s], mass [kg], damping [N s/m], stiffness [N/m] or frequency [Hz].

A thousand kilometres, a meganewton, a thousand tonnes: beyond any two-arm pushing task, so no
meaningful value is refused.  The bound is about float64: the model multiplies a few such
numbers at once (the reference jerk ``A (2 pi f)^3``, ``c / m``, ``F / m``, their squares in a
covariance), and with every factor within ``1e-6 .. 1e6`` those products stay below about 1e30,
far from the 1.8e308 beyond which they overflow to inf (numpy's ``RuntimeWarning``) or a Python
``OverflowError``.  A value of 1e308 is not a quantity, it is the end of the number line."""

QUANTITY_MIN = 1e-6
"""Smallest value of a quantity the model divides by (a mass, a force or rate limit, a move's
duration): ``1 / QUANTITY_MAX``, so its reciprocal is a quantity too (``1 / 5e-324`` is inf)."""

NOISE_MAX = 1e3
"""Largest standard deviation of a noise [m, m/s, N, or per sqrt(s) for a random walk's intensity].

The estimator squares these into covariances next to the model's entries of order one and
inverts the sum.  Measured on the nominal model at 1 kHz (the estimator context of
``tests/test_extreme_values.py``): an estimator noise level of 1e7 m or m/s makes the Kalman
update's innovation covariance singular during the run, 1e6 runs.  1e3 (a kilometre, a
kilonewton) keeps four orders of magnitude from that and is beyond any sensor a robot is
controlled with."""

Quantity = Annotated[float, Strict(), Field(ge=-QUANTITY_MAX, le=QUANTITY_MAX, allow_inf_nan=False)]
"""A finite number of magnitude at most :data:`QUANTITY_MAX`."""
NonNegativeQuantity = Annotated[float, Strict(), Field(ge=0.0, le=QUANTITY_MAX, allow_inf_nan=False)]
"""A number in ``[0, QUANTITY_MAX]``."""
PositiveQuantity = Annotated[float, Strict(), Field(gt=0.0, le=QUANTITY_MAX, allow_inf_nan=False)]
"""A number in ``(0, QUANTITY_MAX]``."""
Divisor = Annotated[float, Strict(), Field(ge=QUANTITY_MIN, le=QUANTITY_MAX, allow_inf_nan=False)]
"""A number in ``[QUANTITY_MIN, QUANTITY_MAX]``: a quantity the model divides by."""
NoiseStd = Annotated[float, Strict(), Field(ge=0.0, le=NOISE_MAX, allow_inf_nan=False)]
"""A standard deviation in ``[0, NOISE_MAX]``."""

_EXPECTED = {
    "float_type": "a number",
    "int_type": "an integer",
    "int_from_float": "an integer",
    "bool_type": "true or false",
    "string_type": "a string",
    "tuple_type": "a sequence",
    "list_type": "a sequence",
    "dict_type": "a mapping",
}
_BOUNDS = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}


class Validated(BaseModel):
    """Base of the frozen value objects: strict fields; a bad argument is a ParameterError.

    Keyword arguments are the field names (a field with an ``alias`` is
    spelled by its alias in files and by its name in Python).  Validation
    through ``model_validate`` (the configuration schema) raises pydantic's
    ``ValidationError`` instead, with the key path of every problem.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    #: Fields not filled by positional arguments (a discriminating ``type`` tag).
    _tag_fields: ClassVar[tuple[str, ...]] = ("type",)

    def __init__(self, /, *args: Any, **kwargs: Any) -> None:
        cls = type(self)
        fields = cls.model_fields
        keys = {name: f.alias or name for name, f in fields.items()}
        data = {keys.get(k, k): v for k, v in kwargs.items()}
        if args:
            slots = [keys[n] for n in fields if n not in cls._tag_fields]
            if len(args) > len(slots):
                raise ParameterError(
                    f"{cls.__name__}: takes at most {len(slots)} positional arguments, got {len(args)}"
                )
            for key, value in zip(slots, args, strict=False):
                if key in data:
                    raise ParameterError(f"{cls.__name__}: got two values for {key!r}")
                data[key] = value
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise ParameterError(parameter_message(exc, cls)) from None

    # pydantic calls a model's own __init__ during validation unless it is marked as
    # the base one; unmarked, nested models in a schema would raise ParameterError
    # and lose their key paths.
    __init__.__pydantic_base_init__ = True  # type: ignore[attr-defined]


def parameter_message(exc: ValidationError, cls: type[BaseModel]) -> str:
    """pydantic's errors for a direct construction of ``cls``, as one line per problem joined by ``; ``."""
    return "; ".join(_problem(err, cls) for err in exc.errors())


def _problem(err: Any, cls: type[BaseModel]) -> str:
    kind, loc = err["type"], tuple(err["loc"])
    ctx = err.get("ctx") or {}
    value = err.get("input")
    error = ctx.get("error")
    name = {(f.alias or n): n for n, f in cls.model_fields.items()}.get(loc[0], loc[0]) if loc else None
    field = cls.model_fields.get(name) if isinstance(name, str) else None
    wording = Wording()
    if field is not None and len(loc) == 1:
        wording = next((m for m in field.metadata if isinstance(m, Wording)), wording)
    if isinstance(error, LocatedError):
        loc, text = loc + error.loc, error.message
    elif error is not None:
        text = str(error)
    elif kind in _EXPECTED:
        text = f"expected {_EXPECTED[kind]}, got {value!r}"
    elif kind == "finite_number":
        text = f"must be finite, got {value!r}"
    elif kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        ((op, bound),) = ((_BOUNDS[k], v) for k, v in ctx.items() if k in _BOUNDS)
        what = f"{wording.what} " if wording.what else ""
        unit = f" {wording.unit}" if wording.unit else ""
        text = f"{what}must be {op} {bound:g}{unit}, got {value!r}"
    elif kind == "missing":
        text = "required argument is missing"
    elif kind == "extra_forbidden":
        text = f"unknown argument (expected one of: {', '.join(cls.model_fields)})"
    else:
        text = f"{err['msg']}, got {value!r}"
    label = wording.label or format_path((name, *loc[1:]) if name is not None else loc)
    return f"{label}: {text}" if label else text
