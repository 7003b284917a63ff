"""YAML loading that remembers line numbers, and typed field readers whose errors name the
file, the line, the field and the value (``studio.yaml:7: tether.max_length: ...``)."""

from __future__ import annotations

import contextlib
import contextvars
import math
import re
from collections.abc import Iterator, Sequence
from typing import Any

import yaml

from missiond.limits import (
    MAX_NESTING_DEPTH,
    MAX_YAML_NODES,
    MAX_YAML_TEXT_CHARS,
    check_yaml_flow_depth,
)
from planners.errors import InputError

# False while reading a file on someone else's behalf (the daemon's ``load``): messages
# then name the line and the field's position, never a key or a value from the file
_ECHO_CONTENT = contextvars.ContextVar("echo_content", default=True)


@contextlib.contextmanager
def content_hidden() -> Iterator[None]:
    """Within this block, ``Fields`` and ``load_yaml`` errors show no file content."""
    token = _ECHO_CONTENT.set(False)
    try:
        yield
    finally:
        _ECHO_CONTENT.reset(token)


class LineDict(dict[str, Any]):
    """A mapping from YAML that knows the line of each key (1-based)."""

    line: int = 0
    key_lines: dict[str, int]


class LineList(list[Any]):
    line: int = 0


class _BudgetExceeded(yaml.MarkedYAMLError):
    """Nesting or alias expansion beyond its budget (raised while composing)."""


_YAML11 = yaml.resolver.Resolver()  # how YAML 1.1 resolves a plain scalar


class _Loader(yaml.SafeLoader):
    """The safe loader with a budget: nesting depth and nodes after alias expansion are
    counted while the node graph is composed, before anything is constructed or walked."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self.depth = 0
        self.expanded_nodes = 0
        self.subtree_nodes: dict[int, int] = {}  # id(node) -> nodes it stands for

    def _spend(self, nodes: int, mark: Any) -> None:
        self.expanded_nodes += nodes
        if self.expanded_nodes > MAX_YAML_NODES:
            raise _BudgetExceeded(problem=f"more than {MAX_YAML_NODES} nodes after alias "
                                  "expansion", problem_mark=mark)

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            node = self.anchors.get(event.anchor)
            if node is not None:
                size = self.subtree_nodes.get(id(node))
                if size is None:  # an alias inside the node it names
                    raise _BudgetExceeded(problem="recursive alias",
                                          problem_mark=event.start_mark)
                self._spend(size, event.start_mark)
            return super().compose_node(parent, index)
        event = self.peek_event()
        self.depth += 1
        if self.depth > MAX_NESTING_DEPTH:
            raise _BudgetExceeded(problem=f"nested deeper than {MAX_NESTING_DEPTH} levels",
                                  problem_mark=event.start_mark)
        before = self.expanded_nodes
        self._spend(1, event.start_mark)
        node = super().compose_node(parent, index)
        self.depth -= 1
        self.subtree_nodes[id(node)] = self.expanded_nodes - before
        return node


# YAML 1.2 floats that YAML 1.1 reads as strings: ``1e-4``, ``1E5``, ``2.5e3`` (no dot or
# no exponent sign); a user writing them means the number
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _construct_mapping(loader: _Loader, node: yaml.MappingNode) -> LineDict:
    loader.flatten_mapping(node)
    out = LineDict()
    out.line = node.start_mark.line + 1
    out.key_lines = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if isinstance(key, float) and _YAML11.resolve(
            yaml.ScalarNode, key_node.value, (True, False)
        ) == "tag:yaml.org,2002:str":  # a key like ``1e5``: YAML 1.1 (and its writers) a string
            key = key_node.value
        if not isinstance(key, str):
            raise InputError(
                f"{loader.name}:{key_node.start_mark.line + 1}: keys must be strings, got {key!r}"
            )
        out[key] = loader.construct_object(value_node, deep=True)
        out.key_lines[key] = value_node.start_mark.line + 1
    return out


def _construct_sequence(loader: _Loader, node: yaml.SequenceNode) -> LineList:
    out = LineList(loader.construct_object(child, deep=True) for child in node.value)
    out.line = node.start_mark.line + 1
    return out


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)  # type: ignore[arg-type]
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)  # type: ignore[arg-type]


def load_yaml(text: str, source: str) -> Any:
    """Parse YAML within the budget of ``missiond.limits`` (text length, nesting depth,
    nodes after alias expansion); syntax errors and budget refusals become one-line
    ``InputError`` with file and line."""
    if len(text) > MAX_YAML_TEXT_CHARS:
        raise InputError(f"{source}: {len(text)} characters is above the limit "
                         f"{MAX_YAML_TEXT_CHARS}")
    check_yaml_flow_depth(text, source)
    try:
        # the reader rejects control characters already here (yaml.reader.ReaderError)
        loader = _Loader(text)
    except yaml.YAMLError as exc:
        raise InputError(f"{source}: YAML error: {' '.join(str(exc).split())}") from None
    loader.name = source
    try:
        return loader.get_single_data()
    except _BudgetExceeded as exc:
        mark = exc.problem_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        raise InputError(f"{source}{line}: YAML refused: {exc.problem}") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f":{mark.line + 1}" if mark is not None else ""
        what = (exc.problem or exc.context or "invalid YAML").strip()
        if not _ECHO_CONTENT.get():
            what = _QUOTED.sub("(not shown)", what)
        raise InputError(f"{source}{line}: YAML syntax error: {' '.join(what.split())}") from None
    except InputError:
        raise
    except (ValueError, OverflowError) as exc:  # e.g. an integer of more than 4300 digits
        what = type(exc).__name__ if not _ECHO_CONTENT.get() else str(exc)[:80]
        raise InputError(f"{source}: YAML value refused: {' '.join(what.split())}") from None
    except yaml.YAMLError as exc:
        raise InputError(f"{source}: YAML error: {' '.join(str(exc).split())}") from None
    finally:
        loader.dispose()


class Fields:
    """Typed reads from one YAML mapping; every error names source, line, dotted field, value."""

    def __init__(self, data: Any, source: str, prefix: str = "", line: int = 0) -> None:
        if not isinstance(data, dict):
            where = f"{source}:{line}" if line else source
            what = prefix.rstrip(".") or "document"
            raise InputError(f"{where}: {what}: expected a mapping, got {show_value(data)}")
        self.data = data
        self.source = source
        self.prefix = prefix
        self.line = getattr(data, "line", line)
        self.used: set[str] = set()

    def where(self, key: str) -> str:
        lines = getattr(self.data, "key_lines", {})
        ln = lines.get(key, self.line)
        return f"{self.source}:{ln}" if ln else self.source

    def fail(self, key: str, message: str) -> InputError:
        return InputError(f"{self.where(key)}: {self.prefix}{key}: {message}")

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = ..., *, required: bool = True) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is not ...:
                return default
            raise InputError(f"{self.where(key)}: {self.prefix}{key}: missing (required)")
        return self.data[key]

    def sub(self, key: str, default: Any = ...) -> Fields:
        value = self.raw(key, default)
        lines = getattr(self.data, "key_lines", {})
        return Fields(value, self.source, f"{self.prefix}{key}.", lines.get(key, self.line))

    def number(
        self, key: str, default: Any = ..., *, positive: bool = False, nonneg: bool = False
    ) -> float:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"expected a number, got {show_value(value)}")
        try:
            v = float(value)
        except OverflowError:  # an integer beyond the float range
            v = math.inf
        if not math.isfinite(v):
            raise self.fail(key, f"expected a finite number, got {show_value(value)}")
        if positive and v <= 0:
            raise self.fail(key, f"must be > 0, got {show_value(value)}")
        if nonneg and v < 0:
            raise self.fail(key, f"must be >= 0, got {show_value(value)}")
        return v

    def integer(self, key: str, default: Any = ..., *, minimum: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected an integer, got {show_value(value)}")
        if minimum is not None and value < minimum:
            raise self.fail(key, f"must be >= {minimum}, got {value}")
        return int(value)

    def string(self, key: str, default: Any = ..., *, choices: Sequence[str] = ()) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.fail(key, f"expected a string, got {show_value(value)}")
        if choices and value not in choices:
            raise self.fail(key, f"unknown value {show_value(value)}; expected one of "
                            f"{', '.join(choices)}")
        return value

    def boolean(self, key: str, default: Any = ...) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.fail(key, f"expected true or false, got {show_value(value)}")
        return value

    def point(self, key: str, default: Any = ...) -> tuple[float, float, float]:
        return point_value(self.raw(key, default), self.where(key), f"{self.prefix}{key}")

    def points(self, key: str) -> list[tuple[float, float, float]]:
        value = self.raw(key)
        if not isinstance(value, list) or not value:
            raise self.fail(
                key, f"expected a non-empty list of [x, y, z] points, got {show_value(value)}"
            )
        out = []
        for i, v in enumerate(value):
            line = getattr(v, "line", 0) or getattr(value, "line", 0)  # the item's own line
            where = f"{self.source}:{line}" if line else self.where(key)
            out.append(point_value(v, where, f"{self.prefix}{key}[{i}]"))
        return out

    def reject_unknown(self, allowed: Sequence[str]) -> None:
        for n, key in enumerate(self.data):
            if key not in allowed:
                if not _ECHO_CONTENT.get():  # the key is the file's content: its position
                    field = f"{self.prefix.rstrip('.') or 'document'}: key {n + 1}"
                    raise InputError(f"{self.where(key)}: {field}: unknown key (not shown); "
                                     f"expected one of {', '.join(allowed)}")
                raise InputError(
                    f"{self.where(key)}: {self.prefix}{_key(key)}: unknown key; expected one of "
                    f"{', '.join(allowed)}"
                )


def point_value(value: Any, where: str, field: str) -> tuple[float, float, float]:
    if (
        not isinstance(value, list | tuple)
        or len(value) != 3
        or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)
    ):
        raise InputError(f"{where}: {field}: expected [x, y, z] in metres, got {show_value(value)}")
    try:
        out = (float(value[0]), float(value[1]), float(value[2]))
    except OverflowError:  # an integer beyond the float range
        out = (math.inf, math.inf, math.inf)
    if not all(math.isfinite(v) for v in out):
        raise InputError(f"{where}: {field}: expected finite numbers, got {show_value(value)}")
    return out


def _key(key: str) -> str:
    """A key as it appears in a one-line message: odd keys (line breaks, very long) quoted."""
    if key.isprintable() and key.strip() == key and 0 < len(key) <= 60:
        return key
    text = repr(key)
    return text if len(text) <= 60 else text[:57] + "..."


_QUOTED = re.compile(r"'[^']*'|\"[^\"]*\"")
_SHOWN_ITEMS = 8  # a list is shown by its first items only (never walked whole)


def show_value(value: Any) -> str:
    """A value as one short line, for messages (the config and failsafe readers' too).
    Bounded work whatever the value: a list (maybe an expanded alias structure) is shown by
    its first items, a nested one as ``[...]``."""
    if not _ECHO_CONTENT.get():
        return "a value not shown"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, str):
        if not value.isprintable():  # keep the message on one line
            text = repr(value[:60])
            return text if len(text) < 60 else text[:57] + "..."
        return f"'{value}'" if len(value) < 60 else f"'{value[:57]}...'"
    if isinstance(value, list | tuple):
        items = [_show_item(v) for v in value[:_SHOWN_ITEMS]]
        if len(value) > _SHOWN_ITEMS:
            items.append("...")
        text = "[" + ", ".join(items) + "]"
    elif isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 256:
        text = f"an integer of {len(str(value)) if value.bit_length() < 13000 else 'many'} digits"
    else:
        text = repr(value)
    return text if len(text) < 80 else text[:77] + "..."


def _show_item(value: Any) -> str:
    if isinstance(value, list | tuple):
        return "[...]" if value else "[]"
    if isinstance(value, dict):
        return "{...}"
    if isinstance(value, str):
        return repr(value[:20] + "..." if len(value) > 20 else value)
    return show_value(value)
