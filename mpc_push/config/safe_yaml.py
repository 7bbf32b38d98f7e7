"""A strict, safe YAML reader for scenario files (and ``--set`` values).

PyYAML's defaults work against a research tool: duplicate keys silently keep
the last value, ``1e3`` is a string, ``no`` is ``False``, ``1:30`` is 90 and
the non-safe loaders build arbitrary Python objects.  This module composes
the YAML node graph with a :class:`yaml.SafeLoader` subclass and converts the
nodes to plain Python itself, so that:

* only the scalars of the YAML 1.2 core schema are typed, and stricter still:
  ``null``/``~``/empty are ``None``; ``true``/``false`` are booleans;
  ``17``, ``-3`` are ints; ``1.5``, ``1e3``, ``1.0e-4``, ``-2E5`` are floats.
  Everything else — ``yes``/``no``/``on``/``off``, base-60 ``1:30``, octal
  ``0o17``/``017``, hex, ``1_000``, dates, ``.nan``, ``.inf`` — stays a
  string, and the schema then rejects it where a number or bool is expected;
* no object is ever constructed from a tag: explicit tags other than
  ``!!str`` (``!!python/...``, ``!foo``, ``!!float``...) are rejected;
* duplicate keys are rejected at any depth, naming both lines;
  mapping keys must be strings; merge keys (``<<``) are ordinary keys;
* input is bounded: at most :data:`MAX_BYTES`, nesting depth
  :data:`MAX_DEPTH` (after alias expansion), :data:`MAX_ALIASES` aliases
  that expand to at most :data:`MAX_ALIAS_NODES` nodes — billion-laughs
  documents are rejected after composition, before anything is expanded;
* sequences become tuples (so a frozen schema can validate them strictly);
* strings are text: a lone surrogate (``"\\ud800"``, which no file encoding
  can store and which made writing the results fail) is rejected where it is
  written.

Messages quote at most :data:`EXCERPT_CHARS` characters of a value
(:func:`excerpt`) and at most :data:`MESSAGE_CHARS` of anything else
(:func:`clip`): a 900 KB scalar gives a short line, and a file that is not a
scenario (``base: /etc/passwd``) is named, not printed.

The result is a :class:`Document`: the value plus the line of every key and
value, addressed by its key path (:data:`~mpc_push.core.validated.KeyPath`,
written by :func:`~mpc_push.core.validated.format_path`), for error messages.  Every problem raises
:class:`~mpc_push.errors.ConfigError` naming the source, the line and the key
path.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from yaml.events import AliasEvent, CollectionStartEvent, ScalarEvent
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from mpc_push.core.validated import KeyPath, format_path
from mpc_push.errors import ConfigError, clip_quotes

MAX_BYTES = 1 << 20
"""Largest accepted input, in bytes of UTF-8 (1 MiB)."""
MAX_DEPTH = 100
"""Deepest accepted nesting of mappings and sequences (the top level is depth 1)."""
MAX_ALIASES = 100
"""Most ``*alias`` references accepted in one document."""
MAX_ALIAS_NODES = 10_000
"""Most nodes that aliases may add when expanded, over the whole document."""
MAX_INT_DIGITS = 300
"""Longest accepted integer literal (beyond the range of a float anyway)."""
EXCERPT_CHARS = 80
"""Most characters of an input value an error message quotes (:func:`excerpt`)."""
MESSAGE_CHARS = 300
"""Most characters of one message line built from input, e.g. a key path (:func:`clip`)."""

_SURROGATE = re.compile("[\ud800-\udfff]")


def excerpt(text: str, limit: int = EXCERPT_CHARS) -> str:
    """``repr(text)``, or of its first ``limit`` characters with ``... (N characters)``."""
    if len(text) <= limit:
        return repr(text)
    return f"{text[:limit]!r}... ({len(text)} characters)"


def clip(text: str, limit: int = MESSAGE_CHARS) -> str:
    """``text``, or its first ``limit`` characters with ``... (N characters)``.

    Quoted values inside it are cut first (:func:`~mpc_push.errors.clip_quotes`), so a
    quote is never left open by the cut.
    """
    text = clip_quotes(text)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters)"


_STR = "tag:yaml.org,2002:str"
_NULL = "tag:yaml.org,2002:null"
_BOOL = "tag:yaml.org,2002:bool"
_INT = "tag:yaml.org,2002:int"
_FLOAT = "tag:yaml.org,2002:float"
_SEQ = "tag:yaml.org,2002:seq"
_MAP = "tag:yaml.org,2002:map"

# Anchored with \Z: PyYAML's resolver uses re.match.  No leading zeros (``017``
# is octal in YAML 1.1 and 17 in 1.2: ambiguous, so neither), no underscores,
# a float needs a dot or an exponent.
_DIGITS = r"(?:0|[1-9][0-9]*)"
_RESOLVERS: tuple[tuple[str, re.Pattern[str], list[str]], ...] = (
    (_NULL, re.compile(r"(?:~|null|Null|NULL|)\Z"), ["~", "n", "N", ""]),
    (_BOOL, re.compile(r"(?:true|True|TRUE|false|False|FALSE)\Z"), list("tTfF")),
    (_INT, re.compile(rf"[-+]?{_DIGITS}\Z"), list("-+0123456789")),
    (
        _FLOAT,
        re.compile(
            rf"[-+]?(?:(?:{_DIGITS}\.[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"
            rf"|{_DIGITS}[eE][-+]?[0-9]+)\Z"
        ),
        list("-+.0123456789"),
    ),
)


@dataclass(frozen=True)
class Origin:
    """Where a key path was written: its source and the lines of key and value."""

    source: str
    key_line: int | None
    value_line: int | None


@dataclass(frozen=True)
class Document:
    """A parsed YAML document: plain Python ``value`` and per-path ``origins``.

    ``value`` holds only ``dict`` (string keys, in file order), ``tuple``,
    ``str``, ``int``, finite ``float``, ``bool`` and ``None``.  ``origins``
    maps every key path (``()`` for the top level) to its :class:`Origin`.
    """

    value: Any
    origins: dict[KeyPath, Origin]
    source: str
    text: str = field(default="", repr=False)
    """The text parsed (empty for a tree built in memory): a file is read once, so a pipe
    or a FIFO gives the same text to every later use."""


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that composes nodes under limits; it never constructs objects."""

    yaml_implicit_resolvers: dict[str | None, list[tuple[str, re.Pattern[str]]]] = {}

    def __init__(self, stream: str, source: str) -> None:
        super().__init__(stream)
        self._source = source
        self._depth = 0
        self._aliases = 0

    def _fail(self, event: Any, message: str) -> ConfigError:
        return ConfigError(message, source=self._source, line=event.start_mark.line + 1)

    # The scanner's cost grows with the square of the flow depth (it tracks a
    # possible simple key per level), so the depth limit is enforced here,
    # token by token, before the composer ever sees a deep document.
    def fetch_flow_collection_start(self, TokenClass: Any) -> None:
        if self.flow_level >= MAX_DEPTH:
            raise ConfigError(
                f"nesting deeper than {MAX_DEPTH} levels",
                source=self._source,
                line=self.get_mark().line + 1,
            )
        super().fetch_flow_collection_start(TokenClass)

    def add_indent(self, column: int) -> bool:
        if len(self.indents) >= MAX_DEPTH:
            raise ConfigError(
                f"nesting deeper than {MAX_DEPTH} levels",
                source=self._source,
                line=self.get_mark().line + 1,
            )
        return super().add_indent(column)

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        event = self.peek_event()
        if isinstance(event, AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise self._fail(event, f"more than {MAX_ALIASES} aliases (*name): refusing to expand them")
            return super().compose_node(parent, index)
        tag = getattr(event, "tag", None)
        if tag not in (None, "!") and not (tag == _STR and isinstance(event, ScalarEvent)):
            shown = "!!" + tag[len("tag:yaml.org,2002:") :] if tag.startswith("tag:yaml.org,2002:") else tag
            raise self._fail(event, f"YAML tags are not allowed (only !!str), got {shown!r}")
        if isinstance(event, CollectionStartEvent):
            self._depth += 1
            if self._depth > MAX_DEPTH:
                raise self._fail(event, f"nesting deeper than {MAX_DEPTH} levels")
            try:
                return super().compose_node(parent, index)
            finally:
                self._depth -= 1
        return super().compose_node(parent, index)


for _tag, _regexp, _first in _RESOLVERS:
    _StrictLoader.add_implicit_resolver(_tag, _regexp, _first)


class _StrictDumper(yaml.SafeDumper):
    """SafeDumper that quotes any string either YAML 1.1 or our reader would type.

    So ``"1e3"``, ``"no"`` or ``"017"`` are written quoted and read back as strings.
    """


for _tag, _regexp, _first in _RESOLVERS:
    _StrictDumper.add_implicit_resolver(_tag, _regexp, _first)


def _represent_mapping(dumper: yaml.SafeDumper, data: dict[Any, Any]) -> yaml.MappingNode:
    return dumper.represent_mapping(_MAP, data, flow_style=False)


def _represent_sequence(dumper: yaml.SafeDumper, data: Any) -> yaml.SequenceNode:
    return dumper.represent_sequence(_SEQ, data, flow_style=True)


_LINE_BREAKS = ("\x85", "\u2028", "\u2029")


def _represent_str(dumper: yaml.SafeDumper, data: str) -> yaml.ScalarNode:
    # PyYAML folds a NEL / LS / PS inside a single-quoted scalar into a space
    # (or drops it); double quotes escape them, so the string reads back equal.
    if any(c in data for c in _LINE_BREAKS):
        return dumper.represent_scalar("tag:yaml.org,2002:str", data, style='"')
    return dumper.represent_str(data)


_StrictDumper.add_representer(str, _represent_str)
_StrictDumper.add_representer(dict, _represent_mapping)
_StrictDumper.add_representer(list, _represent_sequence)
_StrictDumper.add_representer(tuple, _represent_sequence)


def dump_yaml(data: Any) -> str:
    """Write plain data as YAML our reader reads back equal: mappings in block
    style, lists in flow style (``[-20.0, -20.0, -20.0]``), keys in the given order."""
    return yaml.dump(data, Dumper=_StrictDumper, sort_keys=False, allow_unicode=True, width=100)


def describe(value: Any) -> str:
    """How a loaded value reads in a message: ``the string 'no'``, ``the number 5``."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"the number {clip(repr(value), EXCERPT_CHARS)}"
    if isinstance(value, str):
        return f"the string {excerpt(value)}"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, (tuple, list)):
        return "a list"
    return type(value).__name__


def load_yaml(text: str, source: str = "<string>") -> Document:
    """Parse one YAML document strictly (see the module docstring).

    Parameters
    ----------
    text : str
        The YAML text.
    source : str
        Name used in error messages (a file name, ``--set``, ...).

    Raises
    ------
    ConfigError
        For any syntax error, limit exceeded, duplicate key, tag or bad scalar.
    """
    if len(text) > MAX_BYTES or len(text.encode("utf-8", "surrogatepass")) > MAX_BYTES:
        raise ConfigError(f"larger than {MAX_BYTES} bytes", source=source)
    loader = None
    try:
        loader = _StrictLoader(text, source)  # the reader checks the characters here
        root = loader.get_single_node()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        problem = ": ".join(part for part in (exc.context, exc.problem) if part) or "syntax error"
        raise ConfigError(
            f"invalid YAML: {problem}",
            source=source,
            line=mark.line + 1 if mark is not None else None,
        ) from None
    except yaml.reader.ReaderError as exc:  # a forbidden character: a position, not a mark
        line = text[: exc.position].count("\n") + 1
        char = exc.character if isinstance(exc.character, int) else ord(exc.character)
        raise ConfigError(
            f"invalid YAML: character U+{char:04X} is not allowed ({exc.reason})",
            source=source,
            line=line,
        ) from None
    finally:
        if loader is not None:
            loader.dispose()
    if root is None:
        return Document(None, {(): Origin(source, 1, 1)}, source, text)
    _check_expansion(root, source)
    origins: dict[KeyPath, Origin] = {}
    line = root.start_mark.line + 1
    origins[()] = Origin(source, line, line)
    value = _convert(root, (), origins, source)
    return Document(value, origins, source, text)


def read_yaml_file(path: str | Path) -> Document:
    """Read and parse a YAML file: at most :data:`MAX_BYTES`, UTF-8 (a BOM is allowed)."""
    source = str(path)
    p = Path(path)
    try:
        with p.open("rb") as fh:
            data = fh.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError("no such file", source=source) from None
    except IsADirectoryError:
        raise ConfigError("is a directory, not a scenario file", source=source) from None
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc.strerror or exc}", source=source) from None
    if len(data) > MAX_BYTES:
        raise ConfigError(f"larger than {MAX_BYTES} bytes", source=source)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ConfigError(
            f"not UTF-8 text (byte {data[exc.start]:#04x} at offset {exc.start})",
            source=source,
            line=line,
        ) from None
    return load_yaml(text, source)


def _check_expansion(root: Node, source: str) -> None:
    """Reject alias graphs that are recursive, too big or too deep once expanded.

    Sizes and depths are memoised per node, so this is linear in the number of
    distinct nodes even for a billion-laughs document.
    """
    memo: dict[int, tuple[int, int]] = {}
    active: set[int] = set()
    limit = MAX_ALIAS_NODES + 10 * MAX_BYTES  # a cap that keeps the integers small

    def visit(node: Node) -> tuple[int, int]:
        key = id(node)
        if key in memo:
            return memo[key]
        if key in active:
            raise ConfigError(
                "recursive alias (a node contains itself)",
                source=source,
                line=node.start_mark.line + 1,
            )
        if isinstance(node, ScalarNode):
            memo[key] = (1, 0)
            return memo[key]
        active.add(key)
        children = node.value if isinstance(node, SequenceNode) else [c for kv in node.value for c in kv]
        size, depth = 1, 0
        for child in children:
            s, d = visit(child)
            size = min(size + s, limit)
            depth = max(depth, d)
        active.discard(key)
        memo[key] = (size, depth + 1)
        if depth + 1 > MAX_DEPTH:
            raise ConfigError(
                f"nesting deeper than {MAX_DEPTH} levels (after expanding aliases)",
                source=source,
                line=node.start_mark.line + 1,
            )
        return memo[key]

    total, _ = visit(root)
    if total - len(memo) > MAX_ALIAS_NODES:
        raise ConfigError(
            f"aliases expand to more than {MAX_ALIAS_NODES} nodes: refusing to expand them",
            source=source,
            line=root.start_mark.line + 1,
        )


def _scalar(node: ScalarNode, path: KeyPath, source: str) -> Any:
    tag, text = node.tag, node.value
    where = {"source": source, "line": node.start_mark.line + 1, "key": clip(format_path(path)) or None}
    if tag == _STR:
        bad = _SURROGATE.search(text)
        if bad is not None:
            raise ConfigError(
                f"U+{ord(bad.group()):04X} is a lone surrogate, not a character (it cannot be "
                "written as UTF-8): remove its \\u escape",
                **where,
            )
        return text
    if tag == _NULL:
        return None
    if tag == _BOOL:
        return text.lower() == "true"
    if tag == _INT:
        if len(text.lstrip("+-")) > MAX_INT_DIGITS:
            raise ConfigError(f"integer with more than {MAX_INT_DIGITS} digits", **where)
        return int(text)
    if tag == _FLOAT:
        value = float(text)
        if not math.isfinite(value):
            raise ConfigError(f"number {text} is out of range (not finite)", **where)
        return value
    raise ConfigError(f"unsupported YAML tag {tag!r}", **where)  # unreachable: tags are filtered


def _convert(node: Node, path: KeyPath, origins: dict[KeyPath, Origin], source: str) -> Any:
    if isinstance(node, ScalarNode):
        return _scalar(node, path, source)
    if isinstance(node, SequenceNode):
        items = []
        for i, child in enumerate(node.value):
            line = child.start_mark.line + 1
            origins[path + (i,)] = Origin(source, line, line)
            items.append(_convert(child, path + (i,), origins, source))
        return tuple(items)
    if isinstance(node, MappingNode):
        out: dict[str, Any] = {}
        first_line: dict[str, int] = {}
        for key_node, value_node in node.value:
            key_line = key_node.start_mark.line + 1
            if not isinstance(key_node, ScalarNode):
                raise ConfigError(
                    "mapping keys must be plain strings, got a "
                    + ("list" if isinstance(key_node, SequenceNode) else "mapping"),
                    source=source,
                    line=key_line,
                    key=clip(format_path(path)) or None,
                )
            key = _scalar(key_node, path, source)
            if not isinstance(key, str):
                raise ConfigError(
                    f"mapping keys must be strings, got {describe(key)} (quote it)",
                    source=source,
                    line=key_line,
                    key=clip(format_path(path)) or None,
                )
            if key in first_line:
                raise ConfigError(
                    f"duplicate key {excerpt(key)} (first at line {first_line[key]})",
                    source=source,
                    line=key_line,
                    key=clip(format_path(path + (key,))),
                )
            first_line[key] = key_line
            origins[path + (key,)] = Origin(source, key_line, value_node.start_mark.line + 1)
            out[key] = _convert(value_node, path + (key,), origins, source)
        return out
    raise ConfigError(f"unsupported YAML node {type(node).__name__}", source=source)  # unreachable
