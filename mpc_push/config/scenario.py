"""Scenarios: a YAML file -> a validated, typed, immutable configuration.

A scenario names the truth plant, what the controllers believe about it, the
task, the start, the sampling, the sensors and the controllers to compare::

    scenario = load_scenario("configs/paper_nominal.yaml", ["duration=0.5"])
    scenario.plant_params(), scenario.model_params(), scenario.task_object()

Loading is strict end to end.  :mod:`mpc_push.config.safe_yaml` reads the text
(safe, YAML 1.2-like scalars, no duplicate keys, bounded size) into plain
data and records the line of every key; ``--set key.path=value`` overrides
are parsed by the same reader and applied to that raw tree; then the whole
tree is validated by the pydantic models below in *strict* mode, so no string
is ever coerced into a number or a bool.  Every problem becomes one
:class:`~mpc_push.errors.ConfigError` that names the file (or ``--set``), the
line and the dotted key path, e.g.::

    configs/x.yaml:12 controllers.mpc.horizon: Input should be greater than or equal to 1, got 0

Python code may also build the models directly (``Scenario(name=..., ...)``);
that path uses pydantic's ordinary (lax) validation.
"""

from __future__ import annotations

import difflib
import math
import re
import types
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StringConstraints,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic.fields import FieldInfo

from mpc_push.config.safe_yaml import (
    Document,
    KeyPath,
    Origin,
    describe,
    dump_yaml,
    format_path,
    load_yaml,
    read_yaml_file,
)
from mpc_push.controllers.registry import CONTROLLER_TYPES
from mpc_push.core.model import Params
from mpc_push.core.numbers import whole_steps
from mpc_push.core.task import Task
from mpc_push.core.trajectories import SineTrajectory, Trajectory
from mpc_push.errors import ConfigError

__all__ = [
    "ControlConfig",
    "Disturbance",
    "GripConfig",
    "MetricsConfig",
    "InitialConfig",
    "ModelConfig",
    "ModelParamsConfig",
    "ParamsConfig",
    "PlantConfig",
    "Scenario",
    "SensorsConfig",
    "TaskConfig",
    "apply_overrides",
    "load_scenario",
    "parse_scenario",
    "scenario_json_schema",
]

NAME_PATTERN = r"^[A-Za-z0-9_-]+$"
"""Scenario and controller names: they become folder names of a run."""

Name = Annotated[str, StringConstraints(pattern=NAME_PATTERN, min_length=1, max_length=64)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]

_CONTROLLER_TYPES: tuple[type[BaseModel], ...] = tuple(c.settings for c in CONTROLLER_TYPES)
# A runtime-built union: the pipe syntax cannot unpack a tuple.
ControllerSettings = Annotated[Union[_CONTROLLER_TYPES], Field(discriminator="type")]  # type: ignore  # noqa: UP007
"""Settings of one controller, chosen by its ``type`` (``paper``, ``mpc``)."""


class _At(ValueError):
    """A validator's complaint about a key path below the object it validates."""

    def __init__(self, loc: KeyPath, message: str) -> None:
        super().__init__(f"{format_path(loc)}: {message}" if loc else message)
        self.loc = loc
        self.message = message


class _Config(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class ParamsConfig(_Config):
    """Physical parameters of palms and object (see :class:`mpc_push.core.model.Params`)."""

    m1: PositiveFloat = Field(1.0, description="effective mass of palm 1 [kg], > 0")
    m2: PositiveFloat = Field(1.0, description="effective mass of palm 2 [kg], > 0")
    mo: PositiveFloat = Field(1.0, description="object mass [kg], > 0")
    b1: NonNegativeFloat = Field(1.0, description="damping of palm 1 [N s/m], >= 0")
    b2: NonNegativeFloat = Field(1.0, description="damping of palm 2 [N s/m], >= 0")
    c1: NonNegativeFloat = Field(1.0, description="stiffness of palm 1 [N/m], >= 0")
    c2: NonNegativeFloat = Field(1.0, description="stiffness of palm 2 [N/m], >= 0")

    def to_params(self) -> Params:
        return Params(**self.model_dump())


class ModelParamsConfig(_Config):
    """The parameters the controllers believe; each omitted one equals ``plant.params``."""

    m1: PositiveFloat | None = Field(None, description="believed mass of palm 1 [kg], > 0; omitted = plant's")
    m2: PositiveFloat | None = Field(None, description="believed mass of palm 2 [kg], > 0; omitted = plant's")
    mo: PositiveFloat | None = Field(None, description="believed object mass [kg], > 0; omitted = plant's")
    b1: NonNegativeFloat | None = Field(
        None, description="believed damping of palm 1 [N s/m]; omitted = plant's"
    )
    b2: NonNegativeFloat | None = Field(
        None, description="believed damping of palm 2 [N s/m]; omitted = plant's"
    )
    c1: NonNegativeFloat | None = Field(
        None, description="believed stiffness of palm 1 [N/m]; omitted = plant's"
    )
    c2: NonNegativeFloat | None = Field(
        None, description="believed stiffness of palm 2 [N/m]; omitted = plant's"
    )


class PlantConfig(_Config):
    """The truth simulator."""

    type: Literal["rigid", "mujoco"] = Field(
        "rigid",
        description="truth plant: 'rigid' = three rigid bodies with unilateral contacts; "
        "'mujoco' = the same bodies in the MuJoCo physics engine (extra: mpc-push[mujoco])",
    )
    variant: Literal["slide", "held"] = Field(
        "slide",
        description="mujoco only: 'slide' = object on a frictionless slide along the line; "
        "'held' = object free to fall under gravity, held up only by palm friction "
        "(needs grip.mu)",
    )
    timestep: PositiveFloat = Field(1e-4, description="integration step of the plant [s], > 0")
    params: ParamsConfig = Field(default_factory=ParamsConfig, description="true physical parameters")
    actuator_limit: PositiveFloat | None = Field(
        None,
        description="actuator saturation in the plant: |tau_i| is clipped to this [N]; "
        "null = no limit (the controllers are not told)",
    )


class GripConfig(_Config):
    """Palm friction and gravity (perpendicular to the line): whether the squeeze holds the object up."""

    mu: PositiveFloat = Field(description="Coulomb friction coefficient between palms and object, > 0")
    gravity: PositiveFloat = Field(9.81, description="gravitational acceleration [m/s^2], > 0")


class ImpulseDisturbance(_Config):
    """An impulse on the object, applied as a constant force over one control period."""

    type: Literal["impulse"] = "impulse"
    time: NonNegativeFloat = Field(description="start of the control period that receives it [s]")
    impulse: FiniteFloat = Field(description="impulse on the object along +x [N s]")


class StepDisturbance(_Config):
    """A constant force on the object from ``time`` on."""

    type: Literal["step"] = "step"
    time: NonNegativeFloat = Field(description="onset [s]")
    force: FiniteFloat = Field(description="force on the object along +x [N]")


class SineDisturbance(_Config):
    """``amplitude sin(2 pi frequency t + phase)`` on the object."""

    type: Literal["sine"] = "sine"
    amplitude: FiniteFloat = Field(description="force amplitude along +x [N]")
    frequency: PositiveFloat = Field(description="frequency [Hz]")
    phase: FiniteFloat = Field(0.0, description="phase [rad]")


Disturbance = Annotated[
    Union[ImpulseDisturbance, StepDisturbance, SineDisturbance],  # noqa: UP007
    Field(discriminator="type"),
]


class MetricsConfig(_Config):
    """How metrics are computed."""

    transient: NonNegativeFloat = Field(
        0.5, description="seconds excluded from the '*_steady' (after-transient) metrics [s]"
    )


class ModelConfig(_Config):
    """What the controllers believe about the plant."""

    params: ModelParamsConfig = Field(
        default_factory=ModelParamsConfig,
        description="any subset of m1 m2 mo b1 b2 c1 c2 overriding plant.params",
    )


class TaskConfig(_Config):
    """Desired object motion and interaction force."""

    trajectory: Trajectory = Field(  # type: ignore[valid-type]
        default_factory=SineTrajectory,
        description="reference motion of the object (type: sine | min_jerk)",
    )
    interaction_force: PositiveFloat = Field(
        5.0, description="desired interaction (grip) force F_I_d [N], > 0"
    )
    schedule: tuple[tuple[NonNegativeFloat, PositiveFloat], ...] = Field(
        (),
        description="piecewise-linear F_I_d(t) as [t, F] pairs [s, N], t >= 0 strictly "
        "increasing, F > 0; held outside its span; empty = constant interaction_force",
    )

    @field_validator("schedule")
    @classmethod
    def _increasing(cls, schedule: tuple[tuple[float, float], ...]) -> tuple[tuple[float, float], ...]:
        for i in range(1, len(schedule)):
            if not schedule[i][0] > schedule[i - 1][0]:
                raise _At(
                    (i, 0),
                    f"times must be strictly increasing, got {schedule[i][0]!r} s "
                    f"after {schedule[i - 1][0]!r} s",
                )
        return schedule


class InitialConfig(_Config):
    """The start: object at ``x_d(0) + position_error`` with ``v_d(0) + velocity_error``,
    both palms touching it with ``F1 = F2 = 0``."""

    position_error: FiniteFloat = Field(0.0, description="initial object position error [m]")
    velocity_error: FiniteFloat = Field(0.0, description="initial object velocity error [m/s]")


class ControlConfig(_Config):
    """Sampling of the controllers."""

    timestep: PositiveFloat = Field(
        1e-3,
        description="control period [s], > 0, an integer multiple of plant.timestep; u is held over it",
    )


class SensorsConfig(_Config):
    """Measurement noise: Gaussian standard deviations, drawn from the scenario's seed."""

    position_noise: NonNegativeFloat = Field(0.0, description="std of the object position measurement [m]")
    velocity_noise: NonNegativeFloat = Field(0.0, description="std of the object velocity measurement [m/s]")
    force_noise: NonNegativeFloat | None = Field(
        None,
        description="std of the contact force measurements [N]; null = no force sensors (F1, F2 read nan)",
    )
    delay_steps: int = Field(
        0,
        ge=0,
        le=1000,
        description="measurement delay in control periods (the controller at step k sees step k - d; "
        "before the first d steps it sees the initial measurement)",
    )


class Scenario(_Config):
    """One experiment: plant, believed model, task, start, sampling, sensors, controllers.

    Load it with :func:`load_scenario` or :func:`parse_scenario` (strict);
    :meth:`to_yaml` writes it back with every default spelled out.
    """

    name: Name = Field(description="scenario name, [A-Za-z0-9_-]+ (names the results folder)")
    description: str = Field("", description="free text")
    duration: PositiveFloat = Field(description="simulated time [s], > 0, at least one control period")
    seed: int = Field(0, ge=0, description="seed of the run's random generator (sensor noise), >= 0")
    plant: PlantConfig = Field(default_factory=PlantConfig, description="the truth simulator")
    model: ModelConfig = Field(default_factory=ModelConfig, description="what the controllers believe")
    task: TaskConfig = Field(default_factory=TaskConfig, description="desired motion and interaction force")
    initial: InitialConfig = Field(default_factory=InitialConfig, description="initial errors of the object")
    control: ControlConfig = Field(default_factory=ControlConfig, description="sampling of the controllers")
    sensors: SensorsConfig = Field(default_factory=SensorsConfig, description="measurement noise")
    grip: GripConfig | None = Field(
        None,
        description="palm friction and gravity; null = gravity plays no role (no slip metrics)",
    )
    disturbances: tuple[Disturbance, ...] = Field(  # type: ignore[valid-type]
        (), description="external forces on the object (impulse | step | sine), summed"
    )
    metrics: MetricsConfig = Field(default_factory=MetricsConfig, description="metric settings")
    controllers: dict[Name, ControllerSettings] = Field(  # type: ignore[valid-type]
        min_length=1,
        description="controllers to run, name ([A-Za-z0-9_-]+) -> settings chosen by 'type'",
    )

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        ratio = self.control.timestep / self.plant.timestep
        if whole_steps(self.control.timestep, self.plant.timestep) is None:
            raise _At(
                ("control", "timestep"),
                f"must be an integer multiple of plant.timestep = {self.plant.timestep!r} s, "
                f"got {self.control.timestep!r} s ({ratio:.6g} plant steps)",
            )
        if self.duration < self.control.timestep:
            raise _At(
                ("duration",),
                f"must be at least one control period "
                f"(control.timestep = {self.control.timestep!r} s), got {self.duration!r} s",
            )
        if whole_steps(self.duration, self.control.timestep) is None:
            raise _At(
                ("duration",),
                f"must be a whole number of control periods (control.timestep = "
                f"{self.control.timestep!r} s), got {self.duration!r} s "
                f"({self.duration / self.control.timestep:.6g} periods)",
            )
        if self.plant.type == "mujoco" and self.plant.variant == "held" and self.grip is None:
            raise _At(("plant", "variant"), "'held' needs palm friction: set grip.mu (and grip.gravity)")
        model_mo = self.model_params().mo
        for name, settings in self.controllers.items():
            constraints = getattr(settings, "constraints", None)
            dm = getattr(constraints, "mass_uncertainty", 0.0)
            if dm >= model_mo:
                raise _At(
                    ("controllers", name, "constraints", "mass_uncertainty"),
                    f"must be < the model's object mass {model_mo!r} kg, got {dm!r}",
                )
            if getattr(settings, "force_feedback", None) == "measured" and self.sensors.force_noise is None:
                raise _At(
                    ("controllers", name, "force_feedback"),
                    "'measured' needs force sensors: set sensors.force_noise (0.0 for noise-free ones)",
                )
        return self

    # -- what the rest of the package builds from ---------------------------------

    def plant_params(self) -> Params:
        """The true parameters (``plant.params``)."""
        return self.plant.params.to_params()

    def model_params(self) -> Params:
        """The believed parameters: ``plant.params`` with ``model.params`` applied."""
        changes = {k: v for k, v in self.model.params.model_dump().items() if v is not None}
        return self.plant_params().replace(**changes)

    def task_object(self) -> Task:
        """The :class:`~mpc_push.core.task.Task` the controllers pursue."""
        return Task(self.task.trajectory, self.task.interaction_force, self.task.schedule)

    @property
    def controller_names(self) -> tuple[str, ...]:
        """Controller names in file order."""
        return tuple(self.controllers)

    @property
    def plant_steps_per_control(self) -> int:
        """Plant integration steps per control period (an integer by validation)."""
        return round(self.control.timestep / self.plant.timestep)

    def to_yaml(self) -> str:
        """The resolved scenario as YAML, every default spelled out.

        Parsing the text again gives an equal :class:`Scenario`.  Only
        ``model.params`` lists just the believed parameters that differ from
        the plant's (the others are, by definition, the plant's).
        """
        data = self.model_dump(mode="json")
        data["model"]["params"] = {k: v for k, v in data["model"]["params"].items() if v is not None}
        return dump_yaml(data)

    def with_overrides(self, overrides: Sequence[str]) -> Scenario:
        """A copy with ``key.path=value`` overrides applied and validated again."""
        return parse_scenario(self.to_yaml(), source=f"<scenario {self.name}>", overrides=overrides)


# ---------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------


def load_scenario(path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """Read, strictly parse and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        The YAML file (UTF-8, at most 1 MiB).
    overrides : sequence of str
        ``key.path=value`` items (the CLI's ``--set``), applied in order to the
        file's tree before validation; values are YAML scalars or flow
        collections (``duration=0.5``, ``controllers.a.motion_poles=[-5, -5, -5]``).

    Raises
    ------
    ConfigError
        Naming the file (or ``--set``), the line and the key path.
    """
    return _build(read_yaml_file(path), overrides)


def parse_scenario(text: str, source: str = "<string>", overrides: Sequence[str] = ()) -> Scenario:
    """:func:`load_scenario` for text already in memory; ``source`` names it in errors."""
    if not isinstance(text, str):
        raise TypeError(f"text: expected str, got {type(text).__name__}")
    return _build(load_yaml(text, source), overrides)


def apply_overrides(tree: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Apply ``key.path=value`` overrides to a raw (unvalidated) scenario tree.

    Returns a new tree; ``tree`` is not modified.  Each key path must exist in
    the schema or be a new name under a mapping of names (``controllers.<name>``);
    each value is parsed by the strict YAML reader.  Errors name ``--set``.
    """
    return _apply_overrides(Document(dict(tree), {}, "<tree>"), overrides).value


def scenario_json_schema() -> dict[str, Any]:
    """The JSON Schema of a scenario file, for editors with a YAML language server."""
    schema = Scenario.model_json_schema()
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "mpc-push scenario",
        **{k: v for k, v in schema.items() if k != "title"},
    }


def _build(doc: Document, overrides: Sequence[str]) -> Scenario:
    if not isinstance(doc.value, dict):
        raise ConfigError(
            "expected a mapping of keys (name, duration, controllers, ...) at the top level, "
            f"got {describe(doc.value)}",
            source=doc.source,
            line=doc.origins[()].value_line,
        )
    doc = _apply_overrides(doc, overrides)
    try:
        return Scenario.model_validate(doc.value, strict=True)
    except ValidationError as exc:
        raise _config_error(exc, doc) from None


# ---------------------------------------------------------------------------
# Walking the schema alongside the raw tree
# ---------------------------------------------------------------------------

_UNION_TYPES: tuple[Any, ...] = (Union, types.UnionType) if hasattr(types, "UnionType") else (Union,)


def _unwrap(tp: Any, discriminated: bool = False) -> tuple[Any, bool]:
    """Strip ``Annotated`` and ``Optional``; note whether a discriminator was seen."""
    while True:
        origin = get_origin(tp)
        if origin is Annotated:
            args = get_args(tp)
            discriminated |= any(isinstance(m, FieldInfo) and m.discriminator is not None for m in args[1:])
            tp = args[0]
        elif origin in _UNION_TYPES:
            members = [a for a in get_args(tp) if a is not type(None)]
            if len(members) != 1:
                return tp, discriminated
            tp = members[0]
        else:
            return tp, discriminated


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _variants(tp: Any, discriminated: bool) -> dict[str, type[BaseModel]] | None:
    """``tag -> model`` when ``tp`` is a union discriminated on ``type``, else None."""
    if get_origin(tp) in _UNION_TYPES:
        members = get_args(tp)
    elif discriminated and _is_model(tp):
        members = (tp,)
    else:
        return None
    if not all(_is_model(m) and "type" in m.model_fields for m in members):
        return None
    return {m.model_fields["type"].default: m for m in members}


def _child(tp: Any, part: Any) -> tuple[Any, bool]:
    """The (unwrapped) type found at ``tp[part]``; ``(None, False)`` if there is none."""
    if _is_model(tp):
        field = tp.model_fields.get(part)
        if field is None:
            return None, False
        return _unwrap(field.annotation, field.discriminator is not None)
    origin = get_origin(tp)
    if origin is dict:
        return _unwrap(get_args(tp)[1])
    if origin is tuple and isinstance(part, int):
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return _unwrap(args[0])
        if 0 <= part < len(args):
            return _unwrap(args[part])
    return None, False


def _locate(loc: tuple[Any, ...], tree: Any) -> tuple[KeyPath, tuple[Any, ...], Any]:
    """Follow a pydantic ``loc`` through the raw tree.

    Returns the raw key path that exists (discriminator tags, which pydantic
    puts into ``loc``, are skipped), the rest of ``loc`` that does not exist
    in the tree (a missing or ``[key]`` part), and the type at the raw path.
    """
    tp, discriminated = Scenario, False
    node, path = tree, []
    i = 0
    while i < len(loc):
        part = loc[i]
        variants = _variants(tp, discriminated)
        if variants is not None:
            if part in variants:
                tp, discriminated = variants[part], False
                i += 1
                continue
            tag = node.get("type") if isinstance(node, dict) else None
            if not (isinstance(tag, str) and tag in variants):  # e.g. a loc from a model validator
                break
            tp, discriminated = variants[tag], False
        if isinstance(node, dict) and isinstance(part, str) and part in node:
            node = node[part]
        elif isinstance(node, tuple) and isinstance(part, int) and 0 <= part < len(node):
            node = node[part]
        else:
            break
        path.append(part)
        tp, discriminated = _child(tp, part)
        i += 1
    return tuple(path), tuple(loc[i:]), tp


def _node_at(tree: Any, path: KeyPath) -> Any:
    node = tree
    for part in path:
        node = node[part]
    return node


def _model_at(path: KeyPath, tree: Any) -> type[BaseModel] | None:
    """The model class that validates the mapping at raw ``path`` (variants by their ``type``)."""
    tp, discriminated = Scenario, False
    node = tree
    for part in (*path, None):
        variants = _variants(tp, discriminated)
        if variants is not None:
            tag = node.get("type") if isinstance(node, dict) else None
            tp = variants.get(tag) if isinstance(tag, str) else None
            if tp is None:
                return None
        if part is None:
            break
        tp, discriminated = _child(tp, part)
        node = node.get(part) if isinstance(node, dict) else None
    return tp if _is_model(tp) else None


def _unknown_key(key: str, allowed: Sequence[str]) -> str:
    close = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.5)
    if close:
        return f"unknown key, did you mean {close[0]!r}?"
    return "unknown key; expected one of: " + ", ".join(allowed)


# ---------------------------------------------------------------------------
# --set overrides
# ---------------------------------------------------------------------------

_SET = "--set"
_KEY_PART = re.compile(r"[A-Za-z0-9_-]+")


def _check_override_path(tree: dict[str, Any], parts: Sequence[str]) -> None:
    """Raise unless ``parts`` names a key the schema knows (or a new name under a dict)."""
    tp, discriminated = Scenario, False
    node: Any = tree
    for i, part in enumerate(parts):
        here = ".".join(parts[: i + 1])
        variants = _variants(tp, discriminated)
        if variants is not None:
            tag = node.get("type") if isinstance(node, dict) else None
            if isinstance(tag, str) and tag in variants:
                tp = variants[tag]
            else:  # the type is not known (yet): any variant's key will do
                known = list(dict.fromkeys(k for m in variants.values() for k in m.model_fields))
                if part not in known:
                    raise ConfigError(_unknown_key(part, known), source=_SET, key=here)
                tp = next(m for m in variants.values() if part in m.model_fields)
        if _is_model(tp):
            if part not in tp.model_fields:
                raise ConfigError(_unknown_key(part, list(tp.model_fields)), source=_SET, key=here)
        elif get_origin(tp) is not dict:
            parent = ".".join(parts[:i])
            raise ConfigError(
                f"{parent!r} holds a single value or a list, not a mapping: set it whole "
                f"(e.g. --set {parent}=[...])",
                source=_SET,
                key=here,
            )
        tp, discriminated = _child(tp, part)
        node = node.get(part) if isinstance(node, dict) else None


def _apply_overrides(doc: Document, overrides: Sequence[str]) -> Document:
    if isinstance(overrides, (str, bytes)):
        raise TypeError("overrides: expected a sequence of 'key.path=value' strings, got a single string")
    if not overrides:
        return doc
    tree: dict[str, Any] = dict(doc.value)
    origins = dict(doc.origins)
    here = Origin(_SET, None, None)
    for item in overrides:
        if not isinstance(item, str):
            raise ConfigError(f"expected 'key.path=value', got {item!r}", source=_SET)
        key_text, sep, value_text = item.partition("=")
        key_text = key_text.strip()
        if not sep:
            raise ConfigError(f"expected 'key.path=value', got {item!r}", source=_SET)
        parts = key_text.split(".")
        if not all(_KEY_PART.fullmatch(p) for p in parts):
            raise ConfigError(
                f"expected a key path like plant.params.mo (parts [A-Za-z0-9_-]+), got {key_text!r}",
                source=_SET,
            )
        try:
            value = load_yaml(value_text, _SET).value
        except ConfigError as exc:
            raise ConfigError(
                f"cannot read the value {value_text!r}: {exc.detail}", source=_SET, key=key_text
            ) from None
        _check_override_path(tree, parts)

        tree = dict(tree)
        node = tree
        for i, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = {}
                origins[tuple(parts[: i + 1])] = here
            elif not isinstance(child, dict):
                raise ConfigError(
                    f"{'.'.join(parts[: i + 1])!r} is {describe(child)}, not a mapping",
                    source=_SET,
                    key=key_text,
                )
            else:
                child = dict(child)
            node[part] = child
            node = child
        node[parts[-1]] = value
        target = tuple(parts)
        origins = {p: o for p, o in origins.items() if p[: len(target)] != target}
        origins[target] = here
    return Document(tree, origins, doc.source)


# ---------------------------------------------------------------------------
# pydantic errors -> ConfigError
# ---------------------------------------------------------------------------

_EXPECTED = {
    "float_type": "a number",
    "int_type": "an integer",
    "int_from_float": "an integer",
    "bool_type": "true or false",
    "string_type": "a string",
    "model_type": "a mapping",
    "model_attributes_type": "a mapping",
    "dict_type": "a mapping",
    "tuple_type": "a list",
    "list_type": "a list",
}

_HINTS: tuple[tuple[re.Pattern[str], str], ...] = (
    (re.compile(r"[-+]?\.?(nan|inf|infinity)", re.I), "NaN and infinity are not allowed"),
    (re.compile(r"(yes|no|on|off|y|n)", re.I), "only true and false are booleans"),
    (re.compile(r"[-+]?[0-9][0-9_]*(:[0-5]?[0-9])+(\.[0-9_]*)?"), "base-60 numbers are not read"),
    (
        re.compile(r"[-+]?(0[0-9_]+|0o[0-7_]+|0x[0-9a-f_]+|0b[01_]+)", re.I),
        "octal, hex, binary and leading zeros are not read; write a decimal number",
    ),
    (re.compile(r"[0-9]{4}-[0-9]{1,2}-[0-9]{1,2}([Tt ].*)?"), "dates are not read"),
    (
        re.compile(r"[-+]?[0-9_.]*_[0-9_.]*([eE][-+]?[0-9]+)?"),
        "underscores in numbers are not read",
    ),
    (
        re.compile(r"[-+]?(\.[0-9]+|[0-9]+\.?[0-9]*)([eE][-+]?[0-9]+)?"),
        "a quoted number is a string: remove the quotes",
    ),
)


def _hint(value: Any) -> str:
    if isinstance(value, str):
        for pattern, hint in _HINTS:
            if pattern.fullmatch(value.strip()):
                return f" ({hint})"
    return ""


def _show(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    return repr(value)


def _problem(err: Any, doc: Document) -> ConfigError:
    kind, loc = err["type"], tuple(err["loc"])
    ctx = err.get("ctx") or {}
    message = None
    if isinstance(ctx.get("error"), _At):
        loc += ctx["error"].loc
        message = ctx["error"].message
    path, rest, tp = _locate(loc, doc.value)
    key_path = path + tuple(p for p in rest if p != "[key]")
    origin = next(
        (o for o in (doc.origins.get(path[:n]) for n in range(len(path), -1, -1)) if o is not None),
        Origin(doc.source, None, None),
    )
    line = origin.value_line
    value = err.get("input")

    if kind == "missing" and rest and isinstance(rest[0], int):  # a fixed-length list too short
        items = _node_at(doc.value, path)
        wanted = len(get_args(tp)) if get_origin(tp) is tuple else rest[0] + 1
        got = len(items) if isinstance(items, tuple) else 0
        message = f"expected a list of {wanted} items, got {got}"
        key_path = path
    elif kind == "missing":
        line, message = origin.key_line, "required key is missing"
    elif kind == "extra_forbidden":
        model = _model_at(path[:-1], doc.value)
        line = origin.key_line
        message = _unknown_key(str(path[-1]), list(model.model_fields) if model else [])
    elif rest[:1] == ("[key]",):
        line = origin.key_line
        message = f"names must match [A-Za-z0-9_-]+ (at most 64 characters), got {value!r}"
    elif kind in ("union_tag_not_found", "union_tag_invalid"):
        tags = list(_variants(tp, True) or {})
        expected = ", ".join(repr(t) for t in tags)
        key_path += ("type",)
        if kind == "union_tag_not_found":
            line, message = origin.key_line, f"required key is missing (one of {expected})"
        else:
            tag = value.get("type") if isinstance(value, dict) else None
            origin = doc.origins.get(path + ("type",), origin)
            line = origin.value_line
            close = difflib.get_close_matches(str(tag), tags, n=1, cutoff=0.6)
            if isinstance(tag, str):
                message = f"unknown type {tag!r}" + (f", did you mean {close[0]!r}?" if close else "")
            else:
                message = f"expected a string, got {describe(tag)}"
            message += f" (expected one of {expected})"
    elif message is not None:
        pass
    elif kind in _EXPECTED:
        message = f"expected {_EXPECTED[kind]}, got {describe(value)}{_hint(value)}"
    elif kind == "literal_error":
        message = f"{err['msg']}, got {_show(value)}"
        allowed = [a for a in get_args(tp) if isinstance(a, str)] if get_origin(tp) is Literal else []
        close = difflib.get_close_matches(value, allowed, n=1, cutoff=0.6) if isinstance(value, str) else []
        if close:
            message += f" (did you mean {close[0]!r}?)"
    elif kind == "value_error":
        message = str(ctx.get("error") or err["msg"])
    elif isinstance(value, (dict, tuple, list)):
        message = err["msg"]
    else:
        message = f"{err['msg']}, got {_show(value)}"
    return ConfigError(message, source=origin.source, line=line, key=format_path(key_path) or None)


def _config_error(exc: ValidationError, doc: Document) -> ConfigError:
    """One ConfigError for all of pydantic's errors, in line order; the first one leads."""
    problems = [_problem(err, doc) for err in exc.errors()]
    problems.sort(key=lambda p: (p.source != doc.source, p.line if p.line is not None else math.inf))
    first, rest = problems[0], problems[1:]
    error = ConfigError(
        first.detail + "".join(f"\n{p}" for p in rest),
        source=first.source,
        line=first.line,
        key=first.key,
    )
    error.problems = problems  # type: ignore[attr-defined]
    return error
