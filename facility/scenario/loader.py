"""Scenario files: YAML read under caps, with line numbers in every error.

Every error names the file, the line and the field path, all errors at once, one per
line::

    paper.yaml:12: controller.kp: expected 6 values, got 5

``extends: other.yaml`` (relative to the file that names it) merges this file over a
base file; ``overrides`` (the CLI's ``--set``) are applied last. What ran is recorded as
the resolved scenario (facility/scenario/record.py), which this loader reads back.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from facility.errors import ScenarioError
from facility.faults.config import FAULT_TYPES
from facility.scenario.controller import CONTROLLER_TYPES
from facility.scenario.schema import Scenario
from facility.scenario.yaml_file import (MAX_DEPTH, MAX_EXTENDS, MAX_FILE_BYTES, MAX_VALUES, dotted_field, parse_text,
                                         read_text, short_value, yaml_value)

__all__ = ["load_scenario", "scenario_from_text", "resolve_text", "split_dotted", "set_dotted", "yaml_value",
           "MAX_FILE_BYTES", "MAX_VALUES", "MAX_DEPTH", "MAX_EXTENDS"]

# has different fields, so merging two controller blocks would mix them.
_REPLACED_WHOLE = {("controller",)}


def _merge(base: dict, over: dict, path: tuple = ()) -> dict:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict) and path + (key,) not in _REPLACED_WHOLE:
            out[key] = _merge(out[key], value, path + (key,))
        else:
            out[key] = value
    return out


def _replaced_paths(base: dict, over: dict, path: tuple = ()):
    """Field paths where ``over`` replaces (rather than merges into) ``base``."""
    for key, value in over.items():
        sub = path + (key,)
        if isinstance(value, dict) and isinstance(base.get(key), dict) and sub not in _REPLACED_WHOLE:
            yield from _replaced_paths(base[key], value, sub)
        else:
            yield sub


def resolve_text(text: str, source: str, base_dir: Path, seen: tuple) -> tuple[dict, dict]:
    """Parse a scenario file and its ``extends`` chain.

    Returns the merged data and, for every field path, the (file, line) that set it.
    Each file of the chain is read and parsed under the loader's caps on its own; the
    chain itself is capped at MAX_EXTENDS files and may not come back to a file in it.
    """
    data, lines = parse_text(text, source)
    located = {k: (source, v) for k, v in lines.items()}
    if "extends" not in data:
        return data, located
    parent_name = data.pop("extends")
    line = lines.get(("extends",), 1)
    if not isinstance(parent_name, str):
        raise ScenarioError(f"{source}:{line}: extends: expected a file name, got {parent_name!r}")
    if len(seen) >= MAX_EXTENDS:
        raise ScenarioError(f"{source}:{line}: extends: more than {MAX_EXTENDS} files in the extends chain; "
                            f"chains are limited to {MAX_EXTENDS}")
    parent = base_dir / parent_name
    try:
        resolved = parent.resolve()
    except (OSError, ValueError, RuntimeError) as exc:  # e.g. an embedded NUL, a symlink loop
        raise ScenarioError(f"{source}:{line}: extends: {short_value(parent_name)} is not a usable file name ({exc})") from None
    if resolved in seen:
        raise ScenarioError(f"{source}:{line}: extends: {parent_name} forms a cycle")
    try:
        parent_text = read_text(parent)
    except ScenarioError as exc:
        raise ScenarioError(f"{source}:{line}: extends: {exc}") from None
    base_data, base_located = resolve_text(parent_text, str(parent), parent.parent, seen + (resolved,))
    replaced = list(_replaced_paths(base_data, data))
    # A replaced block's fields come from the child only: errors must point there.
    base_located = {k: v for k, v in base_located.items()
                    if not any(k[:len(r)] == r for r in replaced)}
    base_located.update(located)
    return _merge(base_data, data), base_located


def scenario_from_text(text: str, source: str = "<scenario>", base_dir: Path | None = None,
                       overrides: dict | None = None, _seen: tuple = ()) -> Scenario:
    """Validate scenario text; raise ScenarioError listing every problem, one per line."""
    data, all_lines = resolve_text(text, source, base_dir or Path("."), _seen)
    if overrides:
        for dotted, value in overrides.items():
            set_dotted(data, dotted, value)
            path = tuple(split_dotted(dotted))
            all_lines = {k: v for k, v in all_lines.items() if k[:len(path)] != path}
            all_lines[path] = ("--set " + dotted, 0)
    _resolve_plugin_path(data, all_lines, source, base_dir or Path("."))
    try:
        scn = Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError("\n".join(_in_line_order(_format_errors(exc, all_lines)))) from None
    if scn.controller.type == "plugin":
        from facility.plugins import PluginError, check_plugin

        try:
            check_plugin(scn)
        except PluginError as exc:
            raise ScenarioError("\n".join(_in_line_order([_located(loc, msg, all_lines)
                                                           for loc, msg in exc.problems]))) from None
    return scn


def _resolve_plugin_path(data: dict, all_lines: dict, source: str, base_dir: Path) -> None:
    """A plug-in's ``controller.path`` made absolute, relative to the file that names the
    controller block (like ``extends``); absent, that file's folder. Stored resolved so
    that the validated scenario finds its module wherever it is run from."""
    c = data.get("controller")
    if not isinstance(c, dict) or c.get("type") != "plugin" or not isinstance(c.get("path", ""), str):
        return
    src, line = all_lines.get(("controller", "path")) or all_lines.get(("controller",), (source, 1))
    folder = base_dir if line == 0 or src == source else Path(src).parent  # --set: the top file's folder
    try:
        data["controller"] = {**c, "path": str((folder / c.get("path", ".")).resolve())}
    except (OSError, ValueError, RuntimeError) as exc:  # an embedded NUL, a symlink loop
        raise ScenarioError(f"{src}:{line}: controller.path: {short_value(c.get('path'))} is not a usable folder name "
                            f"({exc})") from None


def _located(loc: tuple, msg: str, all_lines: dict) -> str:
    """One error line ``file:line: field: message`` for a field path."""
    src, line = _locate(loc, all_lines)
    return f"{src}:{line}: {dotted_field(loc)}: {msg}" if line else f"{src}: {dotted_field(loc)}: {msg}"


_WHERE = re.compile(r"^(?P<src>.*?):(?P<line>\d+): ")


def _in_line_order(lines: list[str]) -> list[str]:
    """Error lines sorted by line within each file, files (and --set) in the order they
    first appear: pydantic reports in schema order, a reader fixes top to bottom."""
    first: dict[str, int] = {}
    keyed = []
    for i, text in enumerate(lines):
        m = _WHERE.match(text)
        src, line = (m.group("src"), int(m.group("line"))) if m else (text.split(": ", 1)[0], 0)
        first.setdefault(src, i)
        keyed.append((first[src], line, i, text))
    return [k[-1] for k in sorted(keyed)]


_UNION_TAGS = frozenset(CONTROLLER_TYPES + tuple(FAULT_TYPES))


_FAULT_ENTRY = re.compile(r"faults\.(\d+) \(")


def _locate(loc: tuple, all_lines: dict) -> tuple[str, int]:
    """(source, line) of the deepest known part of ``loc``; an override (--set) below it wins."""
    for key, where in all_lines.items():
        if where[1] == 0 and key[:len(loc)] == loc and len(key) > len(loc):
            return where  # e.g. --set faults.0.type=... reported at "faults"
    key = loc
    while key and key not in all_lines:
        key = key[:-1]
    return all_lines.get(key, (next(iter(all_lines.values()), ("<scenario>", 1))[0], 1))


def _format_errors(exc: ValidationError, all_lines: dict) -> list[str]:
    out = []
    for err in exc.errors():
        # Drop the discriminated unions' tags: "controller.kp", "faults.0.std_Nm".
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p in _UNION_TAGS))
        src, line = _locate(loc, all_lines)
        field = dotted_field(loc)  # a key may hold a newline or be 1 MB long: one short line
        msg = " ".join(err["msg"].splitlines())
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        if loc == ("faults",) and _FAULT_ENTRY.match(msg):
            # Checks of the fault list against the scenario: one line per entry, at the entry.
            for part in re.split(r"; (?=faults[.:])", msg):
                m = _FAULT_ENTRY.match(part)
                esrc, eline = _locate(("faults", int(m.group(1))), all_lines) if m else (src, line)
                out.append(f"{esrc}:{eline}: {part}" if eline else f"{esrc}: {part}")
            continue
        if err["type"] == "extra_forbidden":
            msg = "unknown field"
        elif err["type"] == "missing":
            msg = "missing required field"
        elif err["type"] == "union_tag_invalid":
            msg = f"unknown type {short_value(err.get('input', {}).get('type'))}; choose one of {sorted(CONTROLLER_TYPES)}"
        elif err["type"] == "union_tag_not_found":
            msg = f"missing 'type'; choose one of {sorted(CONTROLLER_TYPES)}"
        where = f"{src}:{line}" if line else src
        out.append(f"{where}: {field}: {msg}")
    return out


def split_dotted(dotted: str) -> list:
    return [int(p) if p.isdigit() else p for p in dotted.split(".")]


def set_dotted(data: dict, dotted: str, value: Any) -> None:
    parts = split_dotted(dotted)
    node = data
    for i, p in enumerate(parts[:-1]):
        if isinstance(node, list) and isinstance(p, int) and p < len(node):
            node = node[p]
            continue
        if isinstance(p, int):  # an index into a list that does not have that entry
            head = ".".join(str(x) for x in parts[:i]) or dotted
            raise ScenarioError(f"--set {dotted}: {head} has no entry {p}; set the whole list instead, "
                                f"e.g. --set '{head}=[...]'")
        if not isinstance(node, dict):
            raise ScenarioError(f"--set {dotted}: {p!r} is not a mapping")
        node = node.setdefault(p, {})
    last = parts[-1]
    if isinstance(node, list) and isinstance(last, int) and last < len(node):
        node[last] = copy.deepcopy(value)  # the caller keeps its value unchanged
    elif isinstance(node, dict):
        node[last] = copy.deepcopy(value)
    else:
        raise ScenarioError(f"--set {dotted}: cannot set {last!r} here")



def load_scenario(path: str | Path, overrides: dict | None = None) -> Scenario:
    """Load and validate a scenario file (``extends`` resolved relative to it)."""
    path = Path(path)
    text = read_text(path)
    return scenario_from_text(text, str(path), base_dir=path.parent, overrides=overrides,
                              _seen=(path.resolve(),))
