"""Reading a configuration's YAML strictly: UTF-8 text of bounded size, string keys each once,
only plain values, lists and mappings, bounded nesting and count; every problem a ConfigError
at file:line. Shared by user files and preset files (croptrack.config)."""

from __future__ import annotations

import reprlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from croptrack.errors import ConfigError


def show(value: Any) -> str:
    """repr(value), cut short: a message stays one readable line whatever the input, and a
    YAML alias bomb (a few lines naming 9^n shared items) is not walked whole to show it."""
    try:
        text = _REPR.repr(value)
    except ValueError:  # an int past Python's 4300-digit str() limit
        text = f"<{type(value).__name__} too long to show>"
    return text if len(text) <= 80 else f"{text[:76]}...{text[-1]}"


class _KeyProblem(yaml.constructor.ConstructorError):
    """A mapping key that is not a string, or appears twice."""


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader whose mappings have string keys, each once: YAML's last-wins would silently
    drop the first of two values, and `1: 2` or `~: 2` cannot name a parameter."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self.nodes, self.depth = 0, 0

    def fetch_flow_collection_start(self, token_class: type[yaml.Token]) -> None:
        """Stop at the nesting limit while scanning: the scanner looks up to 1024 characters
        ahead at a cost that grows with the depth (3,000 `[` took 3 s, 45 s traced)."""
        if self.flow_level >= _MAX_CONFIG_DEPTH:
            problem = f"nested too deeply (more than {_MAX_CONFIG_DEPTH} levels)"
            raise yaml.scanner.ScannerError(None, None, problem, self.get_mark())
        super().fetch_flow_collection_start(token_class)

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        """Count nodes and depth as they are read: PyYAML spends ~50 us on a node, so a long
        list would take seconds, and deep block nesting would recurse to Python's limit."""
        self.nodes += 1
        problem = None
        if self.nodes > _MAX_CONFIG_NODES:
            problem = f"more than {_MAX_CONFIG_NODES} values; not a configuration"
        elif self.depth >= _MAX_CONFIG_DEPTH:
            problem = f"nested too deeply (more than {_MAX_CONFIG_DEPTH} levels)"
        if problem is not None:
            raise yaml.composer.ComposerError(None, None, problem, self.peek_event().start_mark)
        self.depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        """Only plain values, lists and mappings: other tags (`!!set`, `!!binary`, `!!python/...`)
        are no parameter's type, and a scalar PyYAML cannot convert (`2001-13-45`, `!!bool
        maybe`, a 5000-digit int) raises ValueError, KeyError or AttributeError, not YAMLError."""
        kind = _NODE_KINDS.get(node.tag)
        tag = node.tag.replace("tag:yaml.org,2002:", "!!")
        if kind is None or not isinstance(node, kind):
            problem = f"tag {show(tag)} on a {node.id} is not allowed in a configuration"
            raise yaml.constructor.ConstructorError(None, None, problem, node.start_mark)
        try:
            return super().construct_object(node, deep)
        except (ValueError, KeyError, AttributeError, TypeError, OverflowError) as exc:
            problem = f"cannot read {show(node.value)} as {tag} ({show(str(exc))[1:-1]})"
            raise yaml.constructor.ConstructorError(None, None, problem, node.start_mark) from None

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[str, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            line = key_node.start_mark.line + 1
            if key_node.tag != "tag:yaml.org,2002:str":
                shown = key_node.value if isinstance(key_node, yaml.ScalarNode) else key_node.id
                problem = f"key {show(shown)} is not a string"
                raise _KeyProblem(None, None, problem, key_node.start_mark)
            if key_node.value in seen:
                first = seen[key_node.value]
                problem = f"duplicate key {show(key_node.value)} (first on line {first})"
                raise _KeyProblem(None, None, problem, key_node.start_mark)
            seen[key_node.value] = line
        return super().construct_mapping(node, deep)


def compose(text: str) -> tuple[Any, yaml.Node | None]:
    """(data, root node) of one YAML document, read with _StrictLoader."""
    loader = _StrictLoader(text)
    try:
        node = loader.get_single_node()
        return (loader.construct_document(node) if node is not None else None), node
    except RecursionError:
        raise yaml.YAMLError("nested too deeply") from None
    finally:
        loader.dispose()


def yaml_problem(exc: yaml.YAMLError, text: str) -> tuple[int | None, str]:
    """(line, one-line problem) of a YAML error (PyYAML's own message spans several lines)."""
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem:
        line = exc.problem_mark.line + 1 if exc.problem_mark is not None else None
        return line, exc.problem
    if isinstance(exc, yaml.reader.ReaderError):
        line = text.count("\n", 0, exc.position) + 1
        return line, f"unacceptable character #x{exc.character:04x}"
    return None, (str(exc).splitlines() or ["not valid YAML"])[0]


def parse_yaml(text: str, source: str) -> tuple[Any, dict[str, int]]:
    """(data, line of each top-level key) of a configuration's YAML; ConfigError at file:line."""
    try:
        data, node = compose(text)
    except yaml.YAMLError as exc:
        line, problem = yaml_problem(exc, text)
        where = f"{source}:{line}" if line is not None else source
        prefix = "" if isinstance(exc, _KeyProblem) else "not valid YAML: "
        raise ConfigError(f"{where}: {prefix}{problem}") from None
    lines = {}
    if isinstance(node, yaml.MappingNode):  # and of each key of a section's mapping
        for key, value in node.value:
            lines[key.value] = key.start_mark.line + 1
            if isinstance(value, yaml.MappingNode):
                lines.update(
                    {f"{key.value}.{k.value}": k.start_mark.line + 1 for k, _ in value.value}
                )
    return data, lines


def read_config_text(path: Path) -> str:
    """A configuration file's text: UTF-8 (a BOM is allowed), at most MAX_CONFIG_BYTES."""
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return decode(raw, str(path))


def decode(raw: bytes, source: str) -> str:
    """A configuration's bytes as UTF-8 text (a BOM is allowed), at most MAX_CONFIG_BYTES;
    else ConfigError naming `source`."""
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{source}: larger than {MAX_CONFIG_BYTES} bytes; not a configuration")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        problem = f"not UTF-8 text (byte 0x{raw[exc.start]:02x})"
        raise ConfigError(f"{source}:{line}: {problem}") from None


_REPR = reprlib.Repr()  # bounded work: at most 6 items a level, 3 levels deep
_REPR.maxlevel, _REPR.maxstring, _REPR.maxother = 3, 80, 80
# YAML tags a configuration may hold, and the node each belongs on (`!!map [1]` is a TypeError).
_NODE_KINDS: dict[str, type[yaml.Node]] = {
    **{
        f"tag:yaml.org,2002:{t}": yaml.ScalarNode
        for t in ("str", "int", "float", "bool", "null", "timestamp")
    },
    "tag:yaml.org,2002:seq": yaml.SequenceNode,
    "tag:yaml.org,2002:map": yaml.MappingNode,
}
# A configuration is a few hundred bytes and values, three levels deep; refuse to parse a dump
# (PyYAML reads about a megabyte, or 20,000 values, a second).
MAX_CONFIG_BYTES, _MAX_CONFIG_NODES, _MAX_CONFIG_DEPTH = 1 << 16, 1_000, 20  # presets: <= 273


def set_item(item: str) -> tuple[str, str]:
    """(KEY, VALUE) of a `--set KEY=VALUE` item, each stripped; a ConfigError naming it if it is
    not of that form."""
    key, sep, text = (part.strip() for part in item.partition("="))
    if not sep or not key:
        raise ConfigError(f"--set {show(item)}: expected KEY=VALUE")
    return key, text


def set_value(item: str, text: str, check: Callable[[Any], Any], *, literal: bool = False) -> Any:
    """`check` of a `--set` item's VALUE `text` read as YAML (plain data only; as it is where
    `literal`), every problem a ConfigError naming the item."""
    try:
        return check(text if literal else compose(text)[0])
    except yaml.YAMLError as exc:
        problem = yaml_problem(exc, text)[1]
        raise ConfigError(f"--set {show(item)}: not a YAML value ({problem})") from None
    except ConfigError as exc:
        raise ConfigError(f"--set {show(item)}: {exc}") from None
