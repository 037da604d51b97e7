"""Scenario YAML read under caps: one file's text, its data and the line of every field.

A broken or hostile file is refused here, before the schema sees it, with one line
naming the file, the line and the field. The caps (MAX_*) hold for each file of an
``extends`` chain on its own; the chain and the schema are the loader's
(facility/scenario/loader.py).
"""

from __future__ import annotations

import math
import re
import stat
import sys
from pathlib import Path
from typing import Any

import yaml

from facility.errors import ScenarioError

__all__ = ["read_text", "parse_text", "yaml_value", "dotted_field", "short_value", "MAX_FILE_BYTES", "MAX_VALUES",
           "MAX_DEPTH", "MAX_EXTENDS"]



# Caps on one scenario file (each file of an ``extends`` chain on its own). They are far
# above any real scenario (the paper cases: ~2 kB, ~150 values, 6 levels) and keep a
# broken or hostile file from exhausting memory, time or the stack before the schema
# can say what is wrong with it.
MAX_FILE_BYTES = 1 << 20  # read no further: the file is refused
MAX_VALUES = 100_000  # values of the document as a tree, every alias use counted in full
MAX_DEPTH = 50  # nesting levels of that tree
MAX_EXTENDS = 20  # files in one extends chain (each level is a Python frame)

_TAG = "tag:yaml.org,2002:"
_KEY_KINDS = {"int": "a number", "float": "a number", "bool": "a boolean", "null": "null",
              "timestamp": "a date", "binary": "binary data"}


class _Refused(Exception):
    """A loader cap or rule, raised while composing: where it is and what is wrong."""

    def __init__(self, mark, path: list, message: str) -> None:
        super().__init__(message)
        self.line = mark.line + 1
        self.field = dotted_field(path)
        self.message = message


def dotted_field(path) -> str:
    """A field path for an error line: printable, one line, at most 10 levels shown."""
    parts = [_field_part(p) for p in path]
    shown = ".".join(parts[:10]) + (f".(+{len(parts) - 10} levels)" if len(parts) > 10 else "")
    return shown or "(top level)"


def _field_part(part) -> str:
    """One component of a field path: as written if it is short printable text without
    blanks, else quoted (an empty key or ``' '`` would otherwise print as nothing)."""
    if isinstance(part, int) or (isinstance(part, str) and part and part.isprintable() and len(part) <= 40
                                 and not any(c.isspace() for c in part)):
        return str(part)
    return short_value(part)


def short_value(value, n: int = 40) -> str:
    """repr of a value from the file, cut so that an error line stays a line."""
    if isinstance(value, str) and len(value) > n:
        return repr(value[:n]) + f"... ({len(value)} characters)"
    return repr(value)


class _LineLoader(yaml.SafeLoader):
    """SafeLoader that refuses, while it composes, what would hurt every step after it.

    PyYAML composes aliases as shared nodes, but the line map, the constructed data,
    deepcopy and pydantic all walk the expanded tree: a few lines of nested aliases (a
    "billion laughs") expand to billions of values. So the tree is measured here, as it
    is composed: a new node adds 1, an alias adds the memoised size of what it repeats,
    and composition stops at the first value past a cap. One pass, linear in the text.
    It also refuses what PyYAML would accept silently or crash on later: duplicate keys
    (PyYAML keeps the last), keys that are not text, recursive aliases, integers no
    float can hold and text that is not Unicode.
    """

    def __init__(self, stream) -> None:
        super().__init__(stream)
        self._path: list = []  # field path of the node being composed (None: a key)
        self._depth = 0  # tree level of that node (the document's root is 1)
        self._reach = 0  # deepest tree level reached inside the node being composed
        self._values = 0  # tree size composed so far
        self._done: dict[int, tuple[int, int]] = {}  # id(node) -> (tree size, tree height)
        self._keys: dict[int, dict[str, int]] = {}  # id(open mapping) -> {key: line}

    def compose_node(self, parent, index):
        mark = self.peek_event().start_mark
        self._path.append(index.value if isinstance(index, yaml.ScalarNode) else index)
        self._depth += 1
        try:
            if self.check_event(yaml.AliasEvent):
                node = self._compose_alias(parent, index, mark)
            else:
                node = self._compose_new(parent, index, mark)
            if isinstance(parent, yaml.MappingNode) and index is None:
                self._check_key(parent, node, mark)
            return node
        finally:
            self._depth -= 1
            self._path.pop()

    def _compose_alias(self, parent, index, mark):
        anchor = self.peek_event().anchor
        node = super().compose_node(parent, index)  # ComposerError if the anchor is undefined
        if id(node) not in self._done:
            raise self._refuse(mark, f"alias *{anchor} repeats a value that contains it (a recursive structure)")
        size, height = self._done[id(node)]
        self._grow(mark, size, self._depth + height - 1)
        return node

    def _compose_new(self, parent, index, mark):
        if self._depth > MAX_DEPTH:
            raise self._refuse(mark, f"nested deeper than {MAX_DEPTH} levels; scenario files are limited to {MAX_DEPTH}")
        before, outer_reach = self._values, self._reach
        self._reach = 0
        self._grow(mark, 1, self._depth)
        node = super().compose_node(parent, index)
        if isinstance(node, yaml.ScalarNode):
            self._check_scalar(node, mark)
        self._keys.pop(id(node), None)  # a mapping's keys are checked until it closes
        self._done[id(node)] = (self._values - before, self._reach - self._depth + 1)
        self._reach = max(outer_reach, self._reach)
        return node

    def _grow(self, mark, size: int, reach: int) -> None:
        self._values += size
        self._reach = max(self._reach, reach)
        if self._values > MAX_VALUES:
            raise self._refuse(mark, f"the document expands to more than {MAX_VALUES} values (every alias use "
                                     f"counted); scenario files are limited to {MAX_VALUES} (a YAML alias bomb?)")
        if reach > MAX_DEPTH:
            raise self._refuse(mark, f"with its aliases expanded, nested deeper than {MAX_DEPTH} levels; "
                                     f"scenario files are limited to {MAX_DEPTH}")

    def _check_key(self, mapping, key, mark) -> None:
        """Keys are field names: text, once per mapping ('<<' merges are YAML's own)."""
        if key.tag == _TAG + "merge":
            return
        if not isinstance(key, yaml.ScalarNode):
            kind = "a list" if isinstance(key, yaml.SequenceNode) else "a mapping"
            raise self._refuse(mark, f"{kind} cannot be a key; keys are field names", key_of=True)
        if key.tag != _TAG + "str":
            kind = _KEY_KINDS.get(key.tag.removeprefix(_TAG), f"a value tagged {key.tag}")
            raise self._refuse(mark, f"key {short_value(key.value)} reads as {kind}; keys are field names "
                                     "(quote it if it is one)", key_of=True)
        seen = self._keys.setdefault(id(mapping), {})
        if key.value in seen:
            raise self._refuse(mark, f"duplicate key (first at line {seen[key.value]}); "
                                     "YAML would silently keep the last", key_of=True, key=key.value)
        seen[key.value] = mark.line + 1

    def _check_scalar(self, node, mark) -> None:
        """Refuse here what would otherwise crash the constructor or a later print or encode."""
        try:
            node.value.encode("utf-8")
        except UnicodeEncodeError as exc:
            raise self._refuse(mark, f"{node.value[exc.start]!r} is an unpaired surrogate, not Unicode text") from None
        if node.tag == _TAG + "int":
            # Python's int() refuses more than 4300 decimal digits, and 400 digits (decimal
            # or octal) are past any float already: those are out of range unread.
            digits = node.value.lstrip("+-").replace("_", "")
            try:
                value = math.inf if digits.isdigit() and len(digits) > 400 else self.construct_yaml_int(node)
            except Exception:  # noqa: BLE001 - e.g. !!int '' or !!int abc
                raise self._refuse(mark, f"cannot read {short_value(node.value)} as an integer") from None
            if abs(value) > sys.float_info.max:
                raise self._refuse(mark, f"integer {short_value(node.value)} is out of range; "
                                         "scenario numbers must fit a 64-bit float (|x| < 1.8e308)")

    def _refuse(self, mark, message: str, key_of: bool = False, key: str | None = None) -> _Refused:
        path = [p for p in self._path if p is not None]
        if key_of and self._path and self._path[-1] is None:
            path = path + ([key] if key is not None else [])
        return _Refused(mark, path, message)

    def construct_object(self, node, deep=False):
        # SafeConstructor raises bare ValueError, KeyError, IndexError, AttributeError ...
        # on values such as 2001-02-30 or !!bool maybe: give them their line.
        try:
            return super().construct_object(node, deep)
        except (yaml.YAMLError, RecursionError):
            raise
        except Exception:  # noqa: BLE001 - any failure here means "cannot read this value"
            what = short_value(node.value) if isinstance(node, yaml.ScalarNode) else "this value"
            raise yaml.constructor.ConstructorError(None, None, f"cannot read {what} as {node.tag.removeprefix(_TAG)}",
                                                    node.start_mark) from None


# YAML 1.1 (PyYAML) reads 1e9 or 2e-3 as strings; engineers write stiffnesses that way.
_LineLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)
                |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."),
)


def _load(text: str, where) -> tuple[Any, Any]:
    """Compose (with the caps) and construct one YAML document: (root node, data).

    ``where(line)`` is the location prefix of an error. Every failure is a ScenarioError.
    """
    loader = None
    try:
        loader = _LineLoader(text)  # the reader checks every character here
        node = loader.get_single_node()
        if node is None:
            return None, None
        return node, _unshared(loader.construct_document(node))
    except _Refused as exc:
        raise ScenarioError(f"{where(exc.line)}: {exc.field}: {exc.message}") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{where(_error_line(exc, text))}: not valid YAML: {_problem(exc)}") from None
    except RecursionError:  # the depth cap should come first; this keeps any miss clean
        raise ScenarioError(f"{where(1)}: nested too deeply to read; scenario files are limited to "
                            f"{MAX_DEPTH} levels") from None
    finally:
        if loader is not None:
            loader.dispose()


def _error_line(exc: yaml.YAMLError, text: str) -> int:
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    if mark is not None:
        return mark.line + 1
    position = getattr(exc, "position", None)  # ReaderError: a character offset
    return text.count("\n", 0, position) + 1 if isinstance(position, int) else 1


def _problem(exc: yaml.YAMLError) -> str:
    """PyYAML's description of a syntax error, on one line (its context, then its problem)."""
    if isinstance(exc, yaml.reader.ReaderError):
        text = f"character {chr(exc.character)!r}: {exc.reason}" if isinstance(exc.character, int) else exc.reason
    elif isinstance(exc, yaml.MarkedYAMLError):
        text = ", ".join(str(p) for p in (exc.context, exc.problem) if p) or str(exc)
    else:
        text = str(exc)
    return " ".join(str(text).split())


def _unshared(data):
    """The data with every alias use a copy of its own.

    The constructor shares one object between an anchor and its aliases, so ``--set
    a.0=1`` or a sweep case would also change every place that repeats ``a``.
    """
    if isinstance(data, dict):
        return {k: _unshared(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_unshared(v) for v in data]
    return data


def yaml_value(text: str, source: str = "<value>"):
    """One YAML value (e.g. a --set override) read the way scenario files are read, caps included.

    Raises ScenarioError naming ``source``.
    """
    return _load(text, lambda line: source)[1]


def _compose_lines(node, path=(), lines=None):
    lines = {} if lines is None else lines
    lines.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            sub = path + (key.value,)
            lines[sub] = key.start_mark.line + 1
            _compose_lines(value, sub, lines)
            lines[sub] = key.start_mark.line + 1
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _compose_lines(item, path + (i,), lines)
    return lines


def parse_text(text: str, source: str) -> tuple[dict, dict]:
    """Parse one file's text: (data, {field path: line}); ScenarioError names source:line."""
    node, data = _load(text, lambda line: f"{source}:{line}")
    if node is None or data is None:
        raise ScenarioError(f"{source}:1: the file is empty; a scenario needs at least name, duration_s, controller, trajectory")
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}:1: expected a mapping of scenario fields, got {type(data).__name__}")
    try:
        return data, _compose_lines(node)
    except RecursionError:  # cannot happen under MAX_DEPTH; kept so that it stays clean
        raise ScenarioError(f"{source}:1: nested too deeply to read; scenario files are limited to {MAX_DEPTH} levels") from None


# Blocks a child file replaces whole instead of merging: a different controller type


def read_text(path: Path) -> str:
    """The text of a scenario file (newlines read as \\n), refused past MAX_FILE_BYTES.

    The size is checked before anything is read (stat), and the read itself stops one
    byte past the cap, so that a device such as /dev/zero, or a growing file, is refused
    too rather than read to the end.
    """
    path = Path(path)
    try:
        st = path.stat()
        if stat.S_ISFIFO(st.st_mode) or stat.S_ISSOCK(st.st_mode):  # opening one can block for ever
            raise ScenarioError(f"{path}: is a pipe or socket, expected a scenario YAML file")
        size = st.st_size
        if size > MAX_FILE_BYTES:
            raise ScenarioError(_too_large(path, size))
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, expected a scenario YAML file") from None
    except (OSError, ValueError) as exc:  # ValueError: an embedded NUL in the name
        raise ScenarioError(f"{path}: cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(_too_large(path, None))
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ScenarioError(f"{path}:{line}: not valid YAML: the file is not UTF-8 text (byte {exc.start})") from None
    return text.replace("\r\n", "\n").replace("\r", "\n")  # as read_text() did


def _too_large(path: Path, size: int | None) -> str:
    """'<file>: 3.2 MB; scenario files are limited to 1 MiB' (size None: not known, a device)."""
    limit = f"{MAX_FILE_BYTES / 2**20:g} MiB"
    if size is None:
        return f"{path}: more than {limit}; scenario files are limited to {limit}"
    return f"{path}: {size / 1e6:.{1 if size >= 2e6 else 2}f} MB; scenario files are limited to {limit}"
