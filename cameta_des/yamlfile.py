"""YAML read within limits: the file's size, nesting depth, string length and the size the
document has once its aliases are expanded are bounded (a "billion laughs" is refused, not
expanded), a key given twice in one mapping is an error, not the last one winning, and so is
an integer with a leading 0 or a number in base 60 (YAML 1.1 reads 017 as 15, 1:30 as
90)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from .errors import ScenarioError, raw
from .paths import missing

MAX_BYTES = 10 << 20  # a scenario or sweep file is a few kB
MAX_DEPTH = 64
MAX_NODES = 1_000_000  # values in the document with every alias expanded
MAX_STRING = 100_000  # characters of one value


class _Limit(Exception):
    def __init__(self, mark: Any, expected: str, found: str) -> None:
        super().__init__(expected)
        self.line = None if mark is None else mark.line + 1
        self.expected, self.found = expected, found


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader that counts its nesting and refuses a key given twice."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self.depth = 0

    def compose_node(self, parent: Node | None, index: Any) -> Any:  # (stubs vary by date)
        self.depth += 1
        try:
            if self.depth > MAX_DEPTH:
                mark = self.peek_event().start_mark  # type: ignore[no-untyped-call]
                raise _Limit(mark, f"nesting at most {MAX_DEPTH} deep", "deeper nesting")
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[str] = set()
        for key, _ in node.value:
            if isinstance(key, ScalarNode) and key.tag != "tag:yaml.org,2002:merge":
                if key.value in seen:
                    raise _Limit(key.start_mark, "each key once in a mapping",
                                 f"{key.value!r} given twice")
                seen.add(key.value)
        return super().construct_mapping(node, deep)

    def construct_yaml_int(self, node: ScalarNode) -> int:
        value = super().construct_yaml_int(node)
        digits = node.value.lstrip("+-").replace("_", "")
        if len(digits) > 1 and digits[0] == "0" and digits.isdigit():  # (not 0x..., 0b...)
            raise _Limit(node.start_mark, "a number without a leading 0",
                         f"{node.value} (YAML reads it as the octal number {value}; quote "
                         "it if it is text)")
        _no_sexagesimal(node, value)
        return int(value)

    def construct_yaml_float(self, node: ScalarNode) -> float:
        value = super().construct_yaml_float(node)
        _no_sexagesimal(node, value)
        return float(value)


def _no_sexagesimal(node: ScalarNode, value: object) -> None:
    """YAML 1.1 reads ``1:30`` as 90 (base 60): refused, as no one means that here."""
    if ":" in node.value:
        raise _Limit(node.start_mark, "a number without ':'",
                     f"{node.value} (YAML reads it as {value}, in base 60; quote it if it is "
                     "text)")


_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml_int)
_Loader.add_constructor("tag:yaml.org,2002:float", _Loader.construct_yaml_float)


def _expanded(node: Node, sizes: dict[int, int], open_: set[int]) -> int:
    """How many values ``node`` stands for with its aliases expanded (shared nodes are
    counted once per use, each computed once)."""
    key = id(node)
    if key in sizes:
        return sizes[key]
    if key in open_:
        raise _Limit(node.start_mark, "no alias inside its own anchor", "a recursive alias")
    open_.add(key)
    if isinstance(node, ScalarNode):
        if len(node.value) > MAX_STRING:
            raise _Limit(node.start_mark, f"a value of at most {MAX_STRING:,} characters",
                         f"{len(node.value):,}")
        size = 1
    elif isinstance(node, SequenceNode):
        size = 1 + sum(_expanded(v, sizes, open_) for v in node.value)
    else:
        assert isinstance(node, MappingNode)
        size = 1 + sum(_expanded(k, sizes, open_) + _expanded(v, sizes, open_)
                       for k, v in node.value)
    open_.discard(key)
    if size > MAX_NODES:
        raise _Limit(node.start_mark, f"at most {MAX_NODES:,} values with its aliases "
                     "expanded", "more (an alias bomb?)")
    sizes[key] = size
    return size


def load_text(text: str, source: str | Path | None) -> Any:
    """One YAML document; a ScenarioError (naming ``source`` and the line) past a limit,
    ``yaml.YAMLError`` where it is not YAML."""
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _expanded(node, {}, set())
        return loader.construct_document(node)
    except _Limit as exc:
        where = f"line {exc.line}" if exc.line is not None else "<file>"
        raise ScenarioError(source, where, exc.expected, raw(exc.found)) from None
    finally:
        loader.dispose()


SIMPLE_KEY = 1024  # characters of a plain key YAML reads


def read_text(path: Path, what: str) -> str:
    """A YAML file's text: an existing regular file, at most 10 MiB, UTF-8."""
    if not path.exists():
        raise ScenarioError(path, "<file>", f"an existing {what} file", raw(missing(path)))
    if not path.is_file():
        raise ScenarioError(path, "<file>", f"an existing {what} file",
                            raw("a folder or special file"))
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise ScenarioError(path, "<file>", f"a {what} file of at most {MAX_BYTES >> 20} MiB",
                            raw(f"{size / (1 << 20):.0f} MiB"))
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(path, "<file>", "a UTF-8 text file", raw("binary data")) from None


def load(text: str, source: str | Path, hint: str = "") -> Any:
    """``text`` (from ``source``) parsed, or a ScenarioError naming the line."""
    try:
        return load_text(text, source)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "<file>"
        problem = getattr(exc, "problem", None) or str(exc)
        if problem == "could not find expected ':'" and mark is not None:
            lines = text.splitlines()[max(0, mark.line - 1):mark.line + 1]
            longest = max(map(len, lines), default=0)
            if longest > SIMPLE_KEY:  # (PyYAML's limit for a key without quotes)
                problem = (f"a line of {longest:,} characters: a key is at most "
                           f"{SIMPLE_KEY:,} long")
        raise ScenarioError(source, where, "valid YAML", raw(str(problem)), hint) from None


__all__ = ["MAX_BYTES", "MAX_DEPTH", "MAX_NODES", "MAX_STRING", "load", "load_text",
           "read_text"]
