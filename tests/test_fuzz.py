"""Property-based fuzzing (hypothesis) of what a user can hand the ``facility`` CLI.

Two properties, each example a file in a temporary folder and the CLI called in-process:

* ``facility validate`` on any file (a real scenario mutated: wrong types, vector
  lengths, extreme and non-finite numbers, missing and unknown keys, deep values,
  odd text; or hostile YAML: alias bombs, deep nesting, big files, bad bytes, duplicate
  keys) ends within seconds with exit 0 or 2, never a traceback, and on 2 every stderr
  line names the file and the line (or, for --set, the override).
* ``facility run`` on a valid scenario whose numbers were mutated ends with status "ok"
  or "safety_stop" (exit 0 or 3): whatever the values, the run stops cleanly.

CI runs a fixed set (derandomized, no example database): 300 validations and 60 runs
of at most 50 cycles each, ~15 s in all. ``FACILITY_FUZZ_EXAMPLES=3000 pytest
tests/test_fuzz.py`` fuzzes longer (runs: a fifth as many), still on the fixed set;
``FACILITY_FUZZ_SEED=N`` searches fresh examples from seed N (``FACILITY_FUZZ_SEED=random``:
a new seed, printed, each time), so a find is reproduced by giving its seed again:

    FACILITY_FUZZ_SEED=random FACILITY_FUZZ_EXAMPLES=3000 pytest -q tests/test_fuzz.py -s
"""

from __future__ import annotations

import contextlib
import copy
import io
import itertools
import json
import math
import os
import re
import signal
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from helpers import SCENARIO_FILES
from hypothesis import HealthCheck, assume, event, example, given, seed, settings
from hypothesis import strategies as st

from facility.cli import main
from facility.errors import ScenarioError
from facility.scenario import MAX_FILE_BYTES, load_scenario

N_VALIDATE = int(os.environ.get("FACILITY_FUZZ_EXAMPLES", "300"))
N_RUN = max(60, N_VALIDATE // 5)
VALIDATE_LIMIT_S = 10.0  # per example; the slowest refusal (100 000 values in 1 MiB) takes 2-4 s here
RUN_LIMIT_S = 60.0  # per run of at most 50 steps, model build included


def _fuzz_seed() -> int | None:
    """FACILITY_FUZZ_SEED: None (unset: CI's fixed, derandomized set), an integer, or
    ``random`` (a fresh seed, printed so a find can be reproduced)."""
    text = os.environ.get("FACILITY_FUZZ_SEED", "").strip()
    if not text:
        return None
    value = int.from_bytes(os.urandom(4), "little") if text == "random" else int(text)
    print(f"\ntests/test_fuzz.py: FACILITY_FUZZ_SEED={value}")
    return value


FUZZ_SEED = _fuzz_seed()


def _seeded(test):
    """The test with hypothesis seeded from FACILITY_FUZZ_SEED, if given."""
    return test if FUZZ_SEED is None else seed(FUZZ_SEED)(test)


COMMON = dict(derandomize=FUZZ_SEED is None, database=None, deadline=None, print_blob=False,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                     HealthCheck.filter_too_much, HealthCheck.large_base_example])

# Every real scenario, extends resolved and defaults filled in: the starting points.
BASES = {p.stem: load_scenario(p).model_dump(mode="json") for p in SCENARIO_FILES}
PARENTS = {str(p) for p in SCENARIO_FILES}


# ------------------------------------------------------------------ running the CLI
class _Hang(BaseException):
    """Raised by the alarm; a BaseException so that no ``except Exception`` swallows it."""


@contextlib.contextmanager
def _time_limit(seconds: float, what: str):
    """Fail (not hang) if the body runs longer than ``seconds``: hypothesis' deadline only
    measures an example after it ends, and a hang never ends."""
    def _alarm(signum, frame):
        raise _Hang

    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    except _Hang:
        raise AssertionError(f"{what} took longer than {seconds:g} s") from None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _cli(argv: list[str], limit_s: float) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with _time_limit(limit_s, "facility " + " ".join(a[:60] for a in argv)):
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main(argv)
            except SystemExit as exc:  # argparse: a malformed argument, e.g. --set without '='
                rc = exc.code
    return rc, out.getvalue(), err.getvalue()


_counter = itertools.count()


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """One folder for every example (a fresh file name each), and the cwd (MUJOCO_LOG.TXT)."""
    path = tmp_path_factory.mktemp("fuzz")
    old = os.getcwd()
    os.chdir(path)
    yield path
    os.chdir(old)


def _write(workdir: Path, content: bytes) -> Path:
    path = workdir / f"case{next(_counter)}.yaml"
    path.write_bytes(content)
    return path


def _error_line_ok(line: str, path: Path, with_set: bool) -> bool:
    """``[error: ]FILE:LINE: ...`` (FILE: this one or a real scenario it extends), a
    whole-file size refusal, or ``--set KEY: ...`` when an override was given."""
    line = line.removeprefix("error: ")
    if with_set and line.startswith("--set "):
        return True
    if re.fullmatch(rf"{re.escape(str(path))}: (?:[0-9.]+ MB|more than 1 MiB); scenario files are limited to 1 MiB", line):
        return True
    return any(re.match(rf"{re.escape(src)}:[1-9][0-9]*: \S", line) for src in (str(path), *PARENTS))


def _assert_clean_validate(path: Path, extra: tuple[str, ...] = ()) -> int:
    rc, out, err = _cli(["validate", str(path), *extra], VALIDATE_LIMIT_S)
    assert "Traceback" not in out + err, err
    assert rc in (0, 2), (rc, out, err)
    (out + err).encode("utf-8")  # printable on a UTF-8 terminal (no lone surrogates)
    if rc == 0:
        assert out.startswith(f"{path}: ok") and err == "", (out, err)
    else:
        lines = err.splitlines()
        assert lines, "exit 2 without a message"
        if extra and lines[0].startswith("usage: facility validate"):
            # A --set item argparse refused (no '='): the subcommand's usage, then why.
            assert re.fullmatch(r"facility validate: error: argument --set: .+ is not dotted\.path=value.*",
                                lines[-1]), lines
            return rc
        bad = [ln for ln in lines if not _error_line_ok(ln, path, bool(extra))]
        assert not bad, f"stderr lines that do not name the file and line: {bad[:5]}"
        assert all(ln.startswith("error: ") for ln in lines), f"a problem without its own error: line: {lines[:5]}"
    return rc


# ------------------------------------------------------------------ values and mutations
EXTREME = [0, -0.0, 1, -1, 0.5, 1e-9, 1e9, 1e308, -1e308, 5e-324, -5e-324, 2**53 + 1, 2**63, -(2**64),
           10**400, -(10**400), math.nan, math.inf, -math.inf]
ODD_TEXT = ["", " ", "\t", "\x00", "\x07", "\u202e", "é", "日本", "🚀", "\ufeff", "yes", "no", "on", "null", "~",
            "1e3", "0x1F", "0o17", "1_000", "2001-02-30", "12:30:45", ".nan", "-.inf", "<<", "*a", "&a", "!!int",
            "\ud800", "a\nb", "../../etc/passwd", "CON", "a/b", "."]
SCALARS = st.one_of(
    st.none(), st.booleans(), st.sampled_from(EXTREME), st.sampled_from(ODD_TEXT),
    st.integers(), st.floats(), st.text(max_size=12),
    st.sampled_from([1000, 100_000]).map(lambda n: "x" * n),  # long text (printed short by hypothesis)
)


def _deep(n: int, kind: str):
    """A value n levels deep (the emitter recurses: keep n well under Python's limit)."""
    value = 1
    for _ in range(n):
        value = [value] if kind == "list" else {"k": value}
    return value


VALUES = st.one_of(
    SCALARS,
    st.recursive(SCALARS, lambda c: st.lists(c, max_size=8) | st.dictionaries(st.text(max_size=8), c, max_size=4),
                 max_leaves=16),
    st.lists(st.sampled_from(EXTREME) | st.floats(), min_size=0, max_size=12),  # a vector of another length
    st.builds(_deep, st.integers(1, 120), st.sampled_from(["list", "dict"])),
)
KEYS = st.one_of(st.text(max_size=12), st.sampled_from(ODD_TEXT), st.integers(), st.none(), st.booleans())


def _paths(node, path=()):
    """Every path into a loaded scenario (dict keys and list indices), the root excluded."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in items:
        yield path + (key,)
        yield from _paths(value, path + (key,))


def _get(data, path):
    for p in path:
        data = data[p]
    return data


@dataclass(frozen=True)
class Case:
    """A scenario file to write: what was done (shown by hypothesis), and its bytes."""

    what: str
    content: bytes = b""
    set_args: tuple[str, ...] = ()

    def __repr__(self) -> str:
        return f"Case({self.what!r}, {len(self.content)} bytes, set={self.set_args!r})"


def _dump(data) -> str:
    return yaml.safe_dump(data, sort_keys=False, allow_unicode=False, width=120)


OPS = ["number", "number", "retype", "retype", "delete", "resize", "add", "add", "deep"]
ODD_KEYS = ["a\nb", "", " ", "\x00", "x" * 1000, "日本", "1", "null", "a.b", "<<", "name", "..", "-"]


def _targets(data, op: str) -> list[tuple]:
    """The paths an operation can apply to (the root counts as a mapping for "add")."""
    paths = list(_paths(data))
    if op == "number":
        return [p for p in paths if isinstance(_get(data, p), (int, float)) and not isinstance(_get(data, p), bool)]
    if op == "resize":
        return [p for p in paths if isinstance(_get(data, p), list)]
    if op == "add":
        return [()] + [p for p in paths if isinstance(_get(data, p), dict)]
    if op == "delete":
        return [p for p in paths if isinstance(_get(data, p[:-1]), dict)]
    return paths


@st.composite
def mutated_dicts(draw, max_ops: int = 3):
    """A real scenario as a dict, with 1..max_ops mutations: (data, ["what was done", ...]).

    number: an extreme or non-finite number where a number is; retype: any other type
    or value anywhere; delete: a key (required or not); resize: a vector's length;
    add: an unknown key, often an odd one; deep: a value 1..120 levels deep.
    """
    name = draw(st.sampled_from(sorted(BASES)))
    data = copy.deepcopy(BASES[name])
    ops = [name]
    for _ in range(draw(st.integers(1, max_ops))):
        op = draw(st.sampled_from(OPS))
        targets = _targets(data, op)
        if not targets:
            continue
        path = draw(st.sampled_from(targets))
        parent, key = (_get(data, path[:-1]), path[-1]) if path else (None, None)
        if op == "delete":
            del parent[key]
        elif op == "resize":
            n = draw(st.integers(0, 12))
            parent[key] = (parent[key] * 12)[:n] if parent[key] else [1.0] * n
            op += f" to {n}"
        elif op == "add":
            extra = draw(st.sampled_from(ODD_KEYS) | KEYS)
            (_get(data, path) if path else data)[extra] = draw(VALUES)
            op += f" {extra!r}"[:60]
        else:
            parent[key] = draw({"number": st.sampled_from(EXTREME), "retype": VALUES,
                                "deep": st.builds(_deep, st.integers(1, 120), st.sampled_from(["list", "dict"]))}[op])
            op += f" = {parent[key]!r}"[:80]
        ops.append(f"{'.'.join(map(str, path)) or '(top)'}: {op}")
    return data, ops


@st.composite
def mutated_files(draw):
    """A mutated scenario, as a whole file or as a child extending a real scenario."""
    data, ops = draw(mutated_dicts())
    if draw(st.booleans()):
        return Case(" | ".join(ops), _dump(data).encode())
    parent = draw(st.sampled_from(sorted(PARENTS)))
    keep = draw(st.lists(st.sampled_from(sorted(data, key=str)), unique=True, max_size=4))
    child = {"extends": parent, **{k: data[k] for k in keep}}
    return Case(f"extends {Path(parent).name}, keeps {keep}: " + " | ".join(ops), _dump(child).encode())


def _laughs(levels: int, width: int, key: str = "lol") -> str:
    rows = [f"{key}0: &{key}0 [lol]"]
    rows += [f"{key}{i}: &{key}{i} [" + ", ".join([f"*{key}{i - 1}"] * width) + "]" for i in range(1, levels + 1)]
    return "\n".join(rows) + "\n"


# Scalars as written in YAML (a dump would quote most of them): tags, dates, aliases, ...
RAW_SCALARS = ["2001-02-30", "2001-01-01", "12:30:45", "!!bool maybe", "!!int ''", "!!int abc", "!!float x",
               "!!timestamp 1", "!!binary ===", "!!binary aGk=", "!!set {a, b}", "!!omap [a: 1]", "!!pairs [a: 1]",
               "!!python/object/apply:os.getpid []", "!foo x", "!<tag:x> 1", "*undefined", "&a 1", "1e999",
               "-1e999", "0b102", "0x_", "0o8", "1:60:70", "9" * 400, "9" * 5000, "0x" + "f" * 300, '"\\ud800"',
               '"\\x00"', "'a\nb'", "? [a]", "{? [a]: 1}", "{1: 2}", "{a: 1, a: 2}", "[1, 2", "{a", "@x", "`x",
               "%TAG", "<<", "<<: 1", "{<<: 1}", "{<<: [1]}", ".NaN", "-.INF", "+.inf", "1_0.5e-3", "1e-400",
               "-0", "0.", ".5", "1.7976931348623159e308", "4.9e-324", "~", "null", "Null", "NULL", "y", "Off"]
TEXT_EDITS = ["raw scalar", "raw scalar", "raw scalar", "duplicate a line", "drop a line", "truncate",
              "insert bytes", "bom+crlf", "tabs", "alias bomb", "deep nesting", "unclosed nesting", "pad to size",
              "recursive alias", "anchor reuse"]


@st.composite
def hostile_files(draw):
    """A dumped real or mutated scenario with an edit at the level of the YAML text."""
    data, ops = draw(mutated_dicts(max_ops=1)) if draw(st.booleans()) else (BASES["paper_sim_jt"], ["paper_sim_jt"])
    lines = _dump(data).splitlines(keepends=True)
    edit = draw(st.sampled_from(TEXT_EDITS))
    i = draw(st.integers(0, len(lines) - 1))
    text, raw = "".join(lines), None
    if edit == "raw scalar":
        values = [k for k, ln in enumerate(lines) if re.match(r"^\s*(?:- |[^:#]+: )\S", ln)] or [0]
        k = values[i % len(values)]
        head = re.match(r"^\s*(?:- |[^:#]+: )?", lines[k]).group(0)
        lines[k] = head + draw(st.sampled_from(RAW_SCALARS)) + "\n"
        text = "".join(lines)
    elif edit == "duplicate a line":
        text = "".join(lines[:i + 1] + lines[i:])
    elif edit == "drop a line":
        text = "".join(lines[:i] + lines[i + 1:])
    elif edit == "truncate":
        text = text[:draw(st.integers(0, len(text)))]
    elif edit == "insert bytes":
        at = draw(st.integers(0, len(text)))
        raw = text[:at].encode() + draw(st.binary(min_size=1, max_size=8)) + text[at:].encode()
    elif edit == "bom+crlf":
        text = "\ufeff" + text.replace("\n", "\r\n")
    elif edit == "tabs":
        text = text.replace("  ", "\t", draw(st.integers(1, 3)))
    elif edit == "alias bomb":
        text += _laughs(draw(st.integers(1, 12)), draw(st.integers(1, 12)))
    elif edit in ("deep nesting", "unclosed nesting"):
        n = draw(st.integers(1, 3000))
        opener, closer = draw(st.sampled_from([("[", "]"), ("{a: ", "}"), ("- ", "")]))
        body = opener * n + "1" + (closer * n if edit == "deep nesting" else "")
        text += f"description: {body}\n" if opener != "- " else "description:\n" + "".join(
            "  " * (k + 1) + "-\n" for k in range(min(n, 400)))
    elif edit == "pad to size":
        size = draw(st.sampled_from([MAX_FILE_BYTES - 1, MAX_FILE_BYTES, MAX_FILE_BYTES + 1, 2 * MAX_FILE_BYTES]))
        filler = draw(st.sampled_from(["comment", "string"]))
        pad = max(0, size - len(text.encode()) - 16)
        text += ("#" * pad + "\n") if filler == "comment" else f"description: {'x' * pad}\n"
    elif edit == "recursive alias":
        text += "description: &r [1, [2, *r]]\n"
    elif edit == "anchor reuse":  # legal aliases: kd repeats kp; the run must see two equal lists
        text = text.replace("  kp:", "  kp: &g", 1).replace("  kd:", "  kd: *g\n  kd_was:", 1)
    content = raw if raw is not None else text.encode("utf-8", "surrogatepass")
    return Case(f"{' | '.join(ops)} + {edit}", content)


@st.composite
def set_overrides(draw):
    """A real scenario, unchanged, with --set overrides of any path and any YAML text."""
    name = draw(st.sampled_from(sorted(BASES)))
    paths = [".".join(map(str, p)) for p in _paths(BASES[name])] + ["", "nope", "a..b", "a\nb", "controller.kp.99"]
    items = []
    for _ in range(draw(st.integers(1, 2))):
        value = draw(st.one_of(st.text(max_size=20), VALUES.map(lambda v: _dump(v).strip()),
                               st.builds(_laughs, st.integers(1, 10), st.integers(1, 10)).map(
                                   lambda t: "{" + t.strip().replace("\n", ", ") + "}")))
        items.append(f"{draw(st.sampled_from(paths))}={value}")
    return Case(f"{name} with --set", _dump(BASES[name]).encode(), tuple(items))


@_seeded
@given(case=st.one_of(mutated_files(), hostile_files(), set_overrides()))
@example(case=Case("billion laughs", (_dump(BASES["paper_sim_jt"]) + _laughs(9, 9)).encode()))
@example(case=Case("3.2 MB", b"name: x\n" + b"#" * 3_200_000 + b"\n"))
@example(case=Case("120 000 values in 0.24 MB", ("description: [" + ",1" * 120_000 + "]\n").encode()))
@example(case=Case("100 000 levels", b"description: " + b"[" * 100_000 + b"]" * 100_000 + b"\n"))
@example(case=Case("only a comment", b"# nothing\n"))
@example(case=Case("not UTF-8", b"name: caf\xe9\n"))
@example(case=Case("a key of blanks", (_dump(BASES["paper_sim_jt"]) + "' ': null\n'': 1\n").encode()))
@settings(max_examples=N_VALIDATE, **COMMON)
def test_validate_never_crashes_or_hangs(workdir, case):
    path = _write(workdir, case.content)
    extra = tuple(itertools.chain.from_iterable(("--set", s) for s in case.set_args))
    event(f"exit {_assert_clean_validate(path, extra)}")


# ------------------------------------------------------------------ runs
NUMBERS = st.one_of(
    st.sampled_from([0, -0.0, 5e-324, 1e-300, 1e-9, 1e-3, 0.5, 2.0, 1e3, 1e6, 1e9, 1e15, 1e300, 1e308,
                     -1.0, -1e3, -1e308]),
    st.floats(allow_nan=False, allow_infinity=False),
    st.integers(-1000, 1000),
)
CHOICES = {("plant",): ["reference", "facility"], ("arm", "joints"): ["rigid", "flexible"],
           ("facility", "kuka_period_cycles"): [1, 4, 12],
           ("facility", "base_integrator"): ["momentum", "acceleration"]}
RUN_STEPS = 50


def _numeric(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@st.composite
def valid_value_mutations(draw):
    """A real scenario with 1..4 of its numbers, switches or choices changed; mostly valid."""
    name = draw(st.sampled_from(sorted(BASES)))
    data = copy.deepcopy(BASES[name])
    ops = [name]
    for _ in range(draw(st.integers(1, 4))):
        paths = [p for p in _paths(data) if p in CHOICES or _numeric(_get(data, p)) or _get(data, p) in (True, False)]
        path = draw(st.sampled_from(paths))
        parent, key, old = _get(data, path[:-1]), path[-1], _get(data, path)
        if path in CHOICES:
            new = draw(st.sampled_from(CHOICES[path]))
        elif isinstance(old, bool):
            new = not old
        elif draw(st.booleans()):
            new = draw(NUMBERS)
        else:
            new = old * draw(st.sampled_from([0.0, 1e-6, 1e-3, 0.1, 0.5, 2.0, 10.0, 1e3, 1e6, -1.0]))
        parent[key] = new
        ops.append(f"{'.'.join(map(str, path))}={new!r}")
    # The property is about robustness to values, not to run length: every run is cut to
    # at most RUN_STEPS cycles (duration_s lowered, never raised; the trajectory is kept).
    dt, duration = data.get("dt_s"), data.get("duration_s")
    if _numeric(dt) and _numeric(duration) and dt > 0:
        data["duration_s"] = min(duration, 0.05, RUN_STEPS * dt)
    return Case(" | ".join(ops), _dump(data).encode())


def _is_valid(path: Path) -> bool:
    try:
        load_scenario(path)
    except ScenarioError:
        return False
    return True


@_seeded
@given(case=valid_value_mutations())
@settings(max_examples=N_RUN, **COMMON)
def test_a_valid_scenario_runs_to_ok_or_a_safety_stop(workdir, case):
    path = _write(workdir, case.content)
    assume(_is_valid(path))
    out = workdir / f"{path.stem}_run"  # a fresh folder per example
    rc, stdout, stderr = _cli(["run", str(path), "--out", str(out), "--viewer", "none"], RUN_LIMIT_S)
    assert "Traceback" not in stdout + stderr, stderr
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    status = summary.get("status")
    if rc == 3 and not out.exists():  # refused before the start by the feasibility check: one line, nothing written
        event("exit 3, refused before the start")
        lines = [ln for ln in stdout.splitlines() if "SAFETY STOP" in ln]
        assert len(lines) == 1 and "[kuka_feasibility]" in lines[0], (case.what, stdout[-300:])
        return
    event(f"exit {rc}, status {str(status)[:40]}")
    assert rc in (0, 3) and status in ("ok", "safety_stop"), (
        f"{case.what}: exit {rc}, status {status!r}, stderr {stderr.strip()[-300:]!r}")
    assert (rc == 3) == (status == "safety_stop"), (rc, status)
