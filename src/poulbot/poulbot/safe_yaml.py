"""YAML read with bounds, for every file a person or another program may hand the platform (launch files,
params files, experiments, bag metadata).

PyYAML's safe_load builds no Python objects from tags, but it still follows aliases: a 700-byte file of nested
aliases (a "billion laughs") composes at once into a shared graph whose walk never ends, and an alias inside
its own anchor makes a recursive list that ends in RecursionError. Here the composer keeps, for each node,
the number of values it stands for once every alias is expanded, and refuses a document that would stand for
more than `max_values`, an alias to a node that contains it, nesting deeper than `max_depth`, more than
`max_aliases` aliases, and a file over `max_bytes`. Every refusal is a `SafeYamlError` (a ValueError) whose
text is one line: `file:line: what is wrong`.

    document, lines = read_yaml_file(path, "launch")   # lines.line(mapping, key) -> the key's line
    document = load_yaml_text(text, "<string>")[0]
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, ScalarNode, SequenceNode


@dataclass(frozen=True)
class YamlLimits:
    max_bytes: int = 1 << 20  # launch and params files are a few kB; bag metadata of a long run a few hundred
    max_values: int = 200_000  # values once every alias is expanded
    max_aliases: int = 1_000
    max_depth: int = 64  # nesting of mappings and lists (the composer recurses: Python's stack is ~1000 deep)
    allow_aliases: bool = True  # rcl's params-file parser refuses aliases ("Will not support aliasing")


DEFAULT_LIMITS = YamlLimits()


def one_line(text: str) -> str:
    """`text` with its newlines, other control characters and lone surrogates escaped (e.g. a key read from
    the file that holds a newline), so that an error message stays one printable line."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape", "backslashreplace").decode("ascii")
                   for c in text)


class SafeYamlError(ValueError):
    """The file is not YAML the platform will read; `line` is 1-based (0 when no line applies)."""

    def __init__(self, source: str, line: int, problem: str):
        self.source, self.line, self.problem = source, line, problem
        super().__init__(one_line(f"{source}:{line}: {problem}" if line else f"{source}: {problem}"))


class LineIndex:
    """Where each mapping and list of a loaded document starts, and where each of its keys (or items) is."""

    def __init__(self) -> None:
        # id -> (the object itself, kept so that the id stays its own; its line; key or index -> line)
        self._entries: dict[int, tuple[Any, int, dict[Any, int]]] = {}

    def record(self, container: Any, line: int, keys: dict[Any, int]) -> None:
        self._entries.setdefault(id(container), (container, line, keys))

    def line(self, container: Any, key: Any = None) -> int:
        """The line of `key` in `container` (of the container itself without a key or for an unknown one);
        0 for an object not from the document."""
        entry = self._entries.get(id(container))
        if entry is None or entry[0] is not container:
            return 0
        if key is not None:
            keys = entry[2]
            found = keys.get(key if isinstance(container, list) else str(key))
            if found is not None:
                return found
        return entry[1]


class _BoundedLoader(yaml.SafeLoader):
    def __init__(self, text: str, source: str, limits: YamlLimits):
        super().__init__(text)
        self.source, self.limits = source, limits
        self.lines = LineIndex()
        self._values: dict[int, int] = {}  # id(node) -> values it stands for, set once the node is complete
        self._depth = 0
        self._aliases = 0

    def _refuse(self, mark, problem: str) -> SafeYamlError:
        return SafeYamlError(self.source, mark.line + 1 if mark is not None else 0, problem)

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            if not self.limits.allow_aliases:
                raise self._refuse(event.start_mark, f"alias *{event.anchor}: aliases are not accepted in this "
                                                     f"file (write the value out)")
            target = self.anchors.get(event.anchor)
            if target is not None:
                if id(target) not in self._values:
                    raise self._refuse(event.start_mark, f"alias *{event.anchor} is inside the value it names "
                                                         f"(a recursive alias): write the value out")
                self._aliases += 1
                if self._aliases > self.limits.max_aliases:
                    raise self._refuse(event.start_mark, f"more than {self.limits.max_aliases} aliases")
            return super().compose_node(parent, index)  # an undefined alias: PyYAML's ComposerError
        start = self.peek_event()
        self._depth += 1
        try:
            if self._depth > self.limits.max_depth:
                raise self._refuse(start.start_mark, f"nested deeper than {self.limits.max_depth} levels")
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if isinstance(node, SequenceNode):
            children = node.value
        elif isinstance(node, MappingNode):
            children = [child for pair in node.value for child in pair]
            seen: dict[str, int] = {}
            for key_node, _value_node in node.value:
                if isinstance(key_node, ScalarNode) and key_node.tag != "tag:yaml.org,2002:merge":
                    line = key_node.start_mark.line + 1
                    if key_node.value in seen:
                        # PyYAML would keep the last silently: say which one the author meant instead.
                        raise self._refuse(key_node.start_mark, f"key '{key_node.value}' given twice (lines "
                                                                f"{seen[key_node.value]} and {line})")
                    seen[key_node.value] = line
        else:
            children = []
        values = 1 + sum(self._values.get(id(child), 1) for child in children)
        if values > self.limits.max_values:
            raise self._refuse(node.start_mark, f"the document expands to more than {self.limits.max_values} values "
                                                f"through its aliases (a 'billion laughs' file?)")
        self._values[id(node)] = values
        return node

    def construct_object(self, node, deep=False):
        data = super().construct_object(node, deep)
        if isinstance(data, str) and not data.isascii():
            try:
                data.encode("utf-8")
            except UnicodeEncodeError:  # a "\ud800" escape: no file, argument or message can carry it
                raise self._refuse(node.start_mark,
                                   f"{data[:40]!r} holds a lone surrogate, which is not text") from None
        if isinstance(node, MappingNode) and isinstance(data, dict):
            keys: dict[Any, int] = {}
            for key_node, _value_node in node.value:
                if isinstance(key_node, ScalarNode):
                    keys.setdefault(key_node.value, key_node.start_mark.line + 1)
            self.lines.record(data, node.start_mark.line + 1, keys)
        elif isinstance(node, SequenceNode) and isinstance(data, list):
            self.lines.record(data, node.start_mark.line + 1,
                              {i: item.start_mark.line + 1 for i, item in enumerate(node.value)})
        return data


def _yaml_problem(error: yaml.YAMLError) -> tuple[int, str]:
    """A PyYAML error as (line, one-line text)."""
    if isinstance(error, yaml.MarkedYAMLError):
        mark = error.problem_mark or error.context_mark
        parts = [p for p in (error.context, error.problem) if p]
        text = ", ".join(parts) or "bad YAML"
        if mark is not None:
            return mark.line + 1, f"not valid YAML: {text} (column {mark.column + 1})"
        return 0, f"not valid YAML: {text}"
    return 0, "not valid YAML: " + " ".join(str(error).split())


def load_yaml_text(text: str, source: str = "<string>",
                   limits: YamlLimits = DEFAULT_LIMITS) -> tuple[Any, LineIndex]:
    """The one document in `text` and where its parts are; SafeYamlError for anything else."""
    if len(text) > limits.max_bytes:
        raise SafeYamlError(source, 0, f"{len(text)} characters: more than the {limits.max_bytes} accepted")
    loader = None
    try:
        loader = _BoundedLoader(text, source, limits)
        document = loader.get_single_data()
    except SafeYamlError:
        raise
    except yaml.YAMLError as error:
        line, problem = _yaml_problem(error)
        raise SafeYamlError(source, line, problem) from None
    except RecursionError:
        raise SafeYamlError(source, 0, "nested too deeply") from None
    except (ValueError, TypeError, OverflowError) as error:
        # PyYAML's constructors let a few bad scalars through as plain exceptions, e.g. the date 2024-13-45.
        raise SafeYamlError(source, 0, f"not valid YAML: a value cannot be read ({error})") from None
    finally:
        if loader is not None:
            loader.dispose()
    return document, loader.lines


def read_yaml_file(path: str | os.PathLike, what: str = "YAML",
                   limits: YamlLimits = DEFAULT_LIMITS) -> tuple[Any, LineIndex]:
    """The document in the file at `path` and where its parts are; SafeYamlError names the file and says
    what is wrong: missing, a folder, too large, not UTF-8 text, not YAML, or over a bound."""
    path = Path(path)
    source = str(path)
    try:
        with open(path, "rb") as stream:
            data = stream.read(limits.max_bytes + 1)
    except FileNotFoundError:
        raise SafeYamlError(source, 0, f"no such {what} file") from None
    except IsADirectoryError:
        raise SafeYamlError(source, 0, f"is a folder, not a {what} file") from None
    except OSError as error:
        raise SafeYamlError(source, 0, f"cannot read this {what} file: {error.strerror or error}") from None
    if len(data) > limits.max_bytes:
        raise SafeYamlError(source, 0, f"more than {limits.max_bytes} bytes: too large for a {what} file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        line = data[:error.start].count(b"\n") + 1
        raise SafeYamlError(source, line, f"not UTF-8 text (byte {error.start}): is this a {what} file?") from None
    return load_yaml_text(text, source, limits)


def safe_load(text: str, source: str = "<string>", limits: YamlLimits = DEFAULT_LIMITS) -> Any:
    """Like yaml.safe_load, within the bounds."""
    return load_yaml_text(text, source, limits)[0]


def is_finite_number(value: Any) -> bool:
    """An int or a finite float, not a bool (YAML's `yes` and `.nan` are not durations)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
