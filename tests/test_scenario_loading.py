"""The scenario loader's caps and rules, exactly: what a broken or hostile file gets.

Every refusal is a ScenarioError of one line per problem, ``file:line: field: message``
(a whole-file problem, such as the size, has no line), and the CLI turns it into exit
code 2 with no traceback. The caps (facility/scenario/yaml_file.py): 1 MiB per file, 100 000
values per document counted as a tree (every alias use in full), 50 levels of nesting,
20 files per extends chain.
"""

from __future__ import annotations

import contextlib
import math
import io
import time

import pytest
import yaml
from helpers import SCENARIO_DIR

from facility.scenario import yaml_file as scenario_module
from facility.cli import _parse_set, main
from facility.errors import ScenarioError
from facility.scenario import MAX_DEPTH, MAX_EXTENDS, MAX_FILE_BYTES, MAX_VALUES, load_scenario, yaml_value

JT = (SCENARIO_DIR / "paper_sim_jt.yaml").read_text()
HEAD = "extends: base.yaml\nname: child\n"  # a child of paper_sim_jt.yaml; line 3 is the first free one


@pytest.fixture
def base_dir(tmp_path):
    (tmp_path / "base.yaml").write_text(JT)
    return tmp_path


def _refusal(path, overrides=None) -> str:
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path, overrides)
    return str(exc.value)


def _write(dirpath, name: str, text: str):
    path = dirpath / name
    path.write_text(text)
    return path


def _laughs(levels: int = 9, width: int = 9) -> str:
    """The classic billion-laughs document: width ** levels values from a few lines."""
    rows = ["lol0: &l0 [lol]"]
    rows += [f"lol{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * width) + "]" for i in range(1, levels + 1)]
    return "\n".join(rows) + "\n"


def test_the_loader_is_a_safe_loader(base_dir):
    assert issubclass(scenario_module._LineLoader, yaml.SafeLoader)
    path = _write(base_dir, "evil.yaml", HEAD + 'description: !!python/object/apply:os.system ["touch pwned"]\n')
    assert _refusal(path) == f"{path}:3: not valid YAML: could not determine a constructor for the tag " \
                             "'tag:yaml.org,2002:python/object/apply:os.system'"
    assert not (base_dir / "pwned").exists()


# ------------------------------------------------------------------ alias expansion
def test_billion_laughs_is_refused_quickly(base_dir):
    path = _write(base_dir, "bomb.yaml", HEAD + "description: x\n" + _laughs())  # 9 ** 9 = 387 million values
    t0 = time.perf_counter()
    msg = _refusal(path)
    assert time.perf_counter() - t0 < 1.0
    assert msg.startswith(f"{path}:")
    assert f"expands to more than {MAX_VALUES} values" in msg and "alias" in msg
    assert len(msg.splitlines()) == 1


def test_the_expanded_count_is_exact(monkeypatch):
    # root 1 + key x 1 + [1, 2, 3] 4 + key y 1 + [*a, *a, *a] (1 + 3 x 4) = 20 values
    text = "x: &a [1, 2, 3]\ny: [*a, *a, *a]\n"
    monkeypatch.setattr(scenario_module, "MAX_VALUES", 20)
    assert yaml_value(text) == {"x": [1, 2, 3], "y": [[1, 2, 3]] * 3}
    monkeypatch.setattr(scenario_module, "MAX_VALUES", 19)
    with pytest.raises(ScenarioError, match=r"^<value>: y\.2: the document expands to more than 19 values"):
        yaml_value(text)


def test_a_recursive_alias_is_refused(base_dir):
    path = _write(base_dir, "loop.yaml", HEAD + "description: &d [1, *d]\n")
    assert _refusal(path) == f"{path}:3: description.1: alias *d repeats a value that contains it (a recursive structure)"


def test_a_real_alias_still_works_and_each_use_is_its_own_copy(base_dir):
    # the constructor shares one list between kp and kd: an override of kp.0 must not change kd
    text = JT.replace("kp: [1000, 1000, 1000, 200, 200, 200]", "kp: &g [30, 30, 30, 3, 3, 3]").replace(
        "kd: [25, 25, 25, 4, 4, 4]", "kd: *g")
    path = _write(base_dir, "alias.yaml", text)
    scn = load_scenario(path, {"controller.kp.0": 99})
    assert scn.controller.kp == (99.0, 30.0, 30.0, 3.0, 3.0, 3.0)
    assert scn.controller.kd == (30.0, 30.0, 30.0, 3.0, 3.0, 3.0)


# ------------------------------------------------------------------ nesting depth
def _nested(levels: int) -> str:
    """A value ``levels`` deep: levels - 1 lists around a scalar."""
    return "[" * (levels - 1) + "1" + "]" * (levels - 1)


def test_nesting_up_to_the_cap_is_read_one_more_level_is_refused():
    assert yaml_value(_nested(MAX_DEPTH)) is not None
    with pytest.raises(ScenarioError, match=rf"^<value>: 0\.0\.0.*: nested deeper than {MAX_DEPTH} levels"):
        yaml_value(_nested(MAX_DEPTH + 1))


def test_deep_nesting_in_a_file_is_refused_with_its_line(base_dir):
    path = _write(base_dir, "deep.yaml", HEAD + "description:\n  " + _nested(100_000) + "\n")
    t0 = time.perf_counter()
    msg = _refusal(path)
    assert time.perf_counter() - t0 < 2.0
    assert msg.startswith(f"{path}:4: description.0.0.0.0.0.0.0.0.0.(+")
    assert msg.endswith(f"nested deeper than {MAX_DEPTH} levels; scenario files are limited to {MAX_DEPTH}")


def test_aliases_cannot_nest_past_the_cap(base_dir):
    # each anchor is 2 levels deep in the file, but a60 expands 60 levels deep
    chain = "a0: &a0 [x]\n" + "".join(f"a{i}: &a{i} [*a{i - 1}]\n" for i in range(1, 60))
    path = _write(base_dir, "deepalias.yaml", HEAD + chain)
    line = 3 + MAX_DEPTH - 2  # a48 (file line 3 + 48) is the first with 51 levels
    assert _refusal(path).startswith(f"{path}:{line}: a{MAX_DEPTH - 2}.0: with its aliases expanded, nested deeper than {MAX_DEPTH}")


def test_a_recursion_error_becomes_a_scenario_error(monkeypatch):
    monkeypatch.setattr(scenario_module, "MAX_DEPTH", 10**9)  # take the cap away: Python's stack is the limit
    with pytest.raises(ScenarioError, match=r"^<value>: nested too deeply to read"):
        yaml_value(_nested(5_000))


# ------------------------------------------------------------------ file size
def test_a_large_file_is_refused_by_its_size(base_dir):
    path = _write(base_dir, "big.yaml", HEAD + "#" * (3_200_000 - len(HEAD) - 1) + "\n")
    assert path.stat().st_size == 3_200_000
    assert _refusal(path) == f"{path}: 3.2 MB; scenario files are limited to 1 MiB"


def test_the_size_is_read_before_the_file(base_dir):
    path = base_dir / "sparse.yaml"
    with path.open("wb") as f:
        f.truncate(50 * 10**9)  # 50 GB, no disk: a read of it would not end in time
    t0 = time.perf_counter()
    assert _refusal(path) == f"{path}: 50000.0 MB; scenario files are limited to 1 MiB"
    assert time.perf_counter() - t0 < 0.5


def test_the_size_cap_is_exact(base_dir):
    body = HEAD + "#\n"
    at_cap = _write(base_dir, "at_cap.yaml", body + "#" * (MAX_FILE_BYTES - len(body) - 1) + "\n")
    assert at_cap.stat().st_size == MAX_FILE_BYTES
    assert load_scenario(at_cap).name == "child"
    over = _write(base_dir, "over.yaml", at_cap.read_text() + "\n")
    assert _refusal(over) == f"{over}: 1.05 MB; scenario files are limited to 1 MiB"


def test_a_device_that_never_ends_is_refused():
    zero = scenario_module.Path("/dev/zero")
    if not zero.exists():
        pytest.skip("no /dev/zero")
    assert _refusal(zero) == "/dev/zero: more than 1 MiB; scenario files are limited to 1 MiB"


def test_bytes_that_are_not_utf8_name_their_line(base_dir):
    path = base_dir / "latin1.yaml"
    path.write_bytes(HEAD.encode() + "description: caf\xe9\n".encode("latin-1"))
    assert _refusal(path) == f"{path}:3: not valid YAML: the file is not UTF-8 text (byte {len(HEAD) + 16})"


# ------------------------------------------------------------------ mapping keys
def test_a_duplicate_key_is_refused_with_both_lines(base_dir):
    text = JT.replace("  mass_kg: 150.0\n", "  mass_kg: 150.0\n  mass_kg: 300.0\n")
    path = _write(base_dir, "dup.yaml", text)
    first = text.splitlines().index("  mass_kg: 150.0") + 1
    assert _refusal(path) == (f"{path}:{first + 1}: satellite.mass_kg: duplicate key (first at line {first}); "
                              "YAML would silently keep the last")


@pytest.mark.parametrize("body, line, message", [
    ("name: again\n", 3, "name: duplicate key (first at line 2)"),
    ("trajectory: {waypoints: [{t_s: 1, t_s: 2}]}\n", 3, "trajectory.waypoints.0.t_s: duplicate key (first at line 3)"),
    ("satellite:\n  mass_kg: 1\n  \"mass_kg\": 2\n", 5, "satellite.mass_kg: duplicate key (first at line 4)"),
])
def test_duplicate_keys_anywhere(base_dir, body, line, message):
    path = _write(base_dir, "dups.yaml", HEAD + body)
    assert _refusal(path).startswith(f"{path}:{line}: {message}")


def test_the_same_key_in_different_mappings_and_merge_keys_are_not_duplicates(base_dir):
    text = HEAD + "satellite: {mass_kg: 200.0}\nmount: {<<: {pos_m: [0, 0, 1]}, pos_m: [0, 0, 0.5]}\n"
    scn = load_scenario(_write(base_dir, "merge.yaml", text))
    assert scn.satellite.mass_kg == 200.0 and scn.mount.pos_m == (0.0, 0.0, 0.5)  # the explicit key wins


@pytest.mark.parametrize("body, line, message", [
    ("1: 2\n", 3, "(top level): key '1' reads as a number; keys are field names"),
    ("satellite:\n  true: 1\n", 4, "satellite: key 'true' reads as a boolean"),
    ("satellite:\n  ~: 1\n", 4, "satellite: key '~' reads as null"),
    ("satellite: {2001-01-01: 1}\n", 3, "satellite: key '2001-01-01' reads as a date"),
    ("? [a, b]\n: 1\n", 3, "(top level): a list cannot be a key; keys are field names"),
    ("arm:\n  ? {a: 1}\n  : 2\n", 4, "arm: a mapping cannot be a key; keys are field names"),
])
def test_keys_must_be_field_names(base_dir, body, line, message):
    path = _write(base_dir, "keys.yaml", HEAD + body)
    assert _refusal(path).startswith(f"{path}:{line}: {message}")


# ------------------------------------------------------------------ values PyYAML cannot construct
@pytest.mark.parametrize("value, message", [
    ("9" * 309, f"seed: integer {'9' * 40!r}... (309 characters) is out of range; scenario numbers must fit a 64-bit float"),
    ("-" + "1" * 5000, "seed: integer '-1111"),  # past Python's int() digit limit
    ("0x" + "f" * 300, "seed: integer '0xfff"),
    ("!!int ''", "seed: cannot read '' as an integer"),
    ("2001-02-30", "not valid YAML: cannot read '2001-02-30' as timestamp"),
    ("!!bool maybe", "not valid YAML: cannot read 'maybe' as bool"),
    ("!!float abc", "not valid YAML: cannot read 'abc' as float"),
    ('"\\ud800"', "seed: '\\ud800' is an unpaired surrogate, not Unicode text"),
])
def test_values_that_would_crash_the_constructor(base_dir, value, message):
    path = _write(base_dir, "value.yaml", HEAD + f"seed: {value}\n")
    assert _refusal(path).startswith(f"{path}:3: {message}")


def test_an_integer_a_float_can_hold_is_read(base_dir):
    assert load_scenario(_write(base_dir, "seed.yaml", HEAD + f"seed: {'1' * 308}\n")).seed == int("1" * 308)


def test_a_control_character_names_its_line(base_dir):
    path = _write(base_dir, "bell.yaml", HEAD + "description: ding\x07\n")
    assert _refusal(path) == f"{path}:3: not valid YAML: character '\\x07': special characters are not allowed"


def test_a_long_or_multiline_unknown_key_stays_one_short_line(base_dir):
    path = _write(base_dir, "odd.yaml", HEAD + '"a\\nb": 1\n' + "k" * 500 + ": 1\n")
    lines = _refusal(path).splitlines()
    assert lines == [f"{path}:3: 'a\\nb': unknown field",
                     f"{path}:4: {'k' * 40!r}... (500 characters): unknown field"]


# ------------------------------------------------------------------ extends chains
def test_the_caps_apply_to_every_file_of_a_chain(base_dir):
    _write(base_dir, "mid.yaml", "extends: base.yaml\nname: mid\nname: twice\n")
    child = _write(base_dir, "child.yaml", "extends: mid.yaml\nname: child\n")
    assert _refusal(child) == f"{base_dir / 'mid.yaml'}:3: name: duplicate key (first at line 2); YAML would silently keep the last"
    _write(base_dir, "huge.yaml", "#" * (2 * MAX_FILE_BYTES))
    child = _write(base_dir, "child2.yaml", "extends: huge.yaml\nname: child\n")
    assert _refusal(child) == f"{child}:1: extends: {base_dir / 'huge.yaml'}: 2.1 MB; scenario files are limited to 1 MiB"


def test_a_cycle_is_refused(base_dir):
    _write(base_dir, "a.yaml", "extends: b.yaml\nname: a\n")
    _write(base_dir, "b.yaml", "extends: a.yaml\nname: b\n")
    assert _refusal(base_dir / "a.yaml") == f"{base_dir / 'b.yaml'}:1: extends: a.yaml forms a cycle"


def test_an_extends_chain_is_capped(base_dir):
    prev = "base.yaml"
    for i in range(1, MAX_EXTENDS):  # base.yaml + 19 children: 20 files
        prev = _write(base_dir, f"c{i}.yaml", f"extends: {prev}\nname: c{i}\n").name
    assert load_scenario(base_dir / prev).name == f"c{MAX_EXTENDS - 1}"
    top = _write(base_dir, "top.yaml", f"extends: {prev}\nname: top\n")  # 21 files
    msg = _refusal(top)
    assert msg == (f"{base_dir / 'c1.yaml'}:1: extends: more than {MAX_EXTENDS} files in the extends chain; "
                   f"chains are limited to {MAX_EXTENDS}")


def test_an_unusable_extends_name_is_clean(base_dir):
    path = _write(base_dir, "nul.yaml", 'extends: "base\\0.yaml"\nname: x\n')
    assert _refusal(path).startswith(f"{path}:1: extends: 'base\\x00.yaml' is not a usable file name")


# ------------------------------------------------------------------ --set goes through the same loader
def test_set_values_are_read_under_the_same_caps():
    bomb = "{" + _laughs().strip().replace("\n", ", ") + "}"
    with pytest.raises(ScenarioError, match=rf"^--set description: lol\d\.\d+: the document expands to more than {MAX_VALUES}"):
        _parse_set([f"description={bomb}"])
    with pytest.raises(ScenarioError, match=r"^--set controller\.kp: not valid YAML: while parsing a flow sequence"):
        _parse_set(["controller.kp=[1, 2"])
    for item in ("=1", "a..b=1", "controller.=1", "no_equals_sign", "a\nb=1"):
        with pytest.raises(ScenarioError, match=r"expected dotted\.path=value"):
            _parse_set([item])
    assert _parse_set(["controller.kp=[1, 2e3]", " seed =7"]) == {"controller.kp": [1, 2000.0], "seed": 7}


# ------------------------------------------------------------------ the CLI: exit 2, no traceback
@pytest.mark.parametrize("body, fragment", [
    (_laughs(), "values"),
    ("description: " + _nested(200) + "\n", "nested deeper"),
    ("name: twice\n", "duplicate key"),
    ("? [a, b]\n: 1\n", "cannot be a key"),
    ("seed: " + "9" * 5000 + "\n", "out of range"),
    ("description: &d [*d]\n", "recursive"),
])
@pytest.mark.parametrize("command", ["validate", "run"])
def test_the_cli_exits_2_with_one_line_and_no_traceback(base_dir, body, fragment, command):
    path = _write(base_dir, "bad.yaml", HEAD + body)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([command, str(path), "--out", str(base_dir / "run")] if command == "run" else [command, str(path)])
    assert rc == 2, (out.getvalue(), err.getvalue())
    assert "Traceback" not in out.getvalue() + err.getvalue()
    lines = err.getvalue().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}:") and fragment in lines[0], lines
    assert not (base_dir / "run").exists()


def test_a_pipe_is_refused_not_waited_on(tmp_path):
    import os

    fifo = tmp_path / "p.yaml"
    os.mkfifo(fifo)  # opening it for reading would block until a writer comes
    with pytest.raises(ScenarioError, match=r"p\.yaml: is a pipe or socket"):
        load_scenario(fifo)


def test_set_into_a_missing_list_entry_is_one_clear_error():
    with pytest.raises(ScenarioError, match=r"^--set faults\.0\.type: faults has no entry 0; set the whole list"):
        load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml", {"faults.0.type": "encoder_noise"})


# ---------------------------------------------------------------- the run record reads back
def _roundtrip(scn):
    from facility.scenario import scenario_from_text
    from facility.scenario.record import resolved_yaml

    return scenario_from_text(resolved_yaml(scn, "somewhere.yaml", {"a.b": [1, 2]}), "scenario.resolved.yaml")


@pytest.mark.parametrize("path", sorted(SCENARIO_DIR.glob("*.yaml")), ids=lambda p: p.name)
def test_the_resolved_scenario_of_every_shipped_file_loads_back_to_the_same_scenario(path):
    scn = load_scenario(path)
    assert _roundtrip(scn) == scn


def _numeric_paths(data, path=()):
    if isinstance(data, dict):
        for k, v in data.items():
            yield from _numeric_paths(v, path + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from _numeric_paths(v, path + (i,))
    elif isinstance(data, (int, float)) and not isinstance(data, bool):
        yield path


def test_the_resolved_scenario_loads_back_for_random_valid_overrides():
    """Property (hypothesis): any valid scenario made from a shipped one by changing some
    numbers (e.g. a gain study's --set) is recorded as YAML that loads back to it exactly,
    floats bit for bit, infinities included."""
    from hypothesis import HealthCheck, assume, given, settings
    from hypothesis import strategies as st

    from facility.scenario.record import scenario_data

    bases = {p.stem: scenario_data(load_scenario(p)) for p in sorted(SCENARIO_DIR.glob("*.yaml"))}

    @st.composite
    def overridden(draw):
        name = draw(st.sampled_from(sorted(bases)))
        data = scenario_data(load_scenario(SCENARIO_DIR / f"{name}.yaml"))
        paths = list(_numeric_paths(data))
        overrides = {}
        for _ in range(draw(st.integers(1, 4))):
            path = draw(st.sampled_from(paths))
            old = data
            for p in path:
                old = old[p]
            new = draw(st.one_of(st.floats(allow_nan=False, width=64, min_value=-1e6, max_value=1e6),
                                 st.sampled_from([old * 2.0, old * 0.5, old + 1e-9, 1 / 3, math.inf, 5e-324])))
            overrides[".".join(map(str, path))] = new
        return name, overrides

    @given(case=overridden())
    @settings(max_examples=40, derandomize=True, database=None, deadline=None,
              suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
    def check(case):
        name, overrides = case
        try:
            scn = load_scenario(SCENARIO_DIR / f"{name}.yaml", overrides)
        except ScenarioError:
            assume(False)
        assert _roundtrip(scn) == scn

    check()


def test_a_kuka_integral_time_below_one_control_period_is_refused(base_dir):
    """Found by a fresh-seed fuzz search (FACILITY_FUZZ_SEED): 5e-324 s passed gt=0 and
    overflowed ki = kp / T_i at build time."""
    (base_dir / "ti.yaml").write_text(HEAD + "facility:\n  kuka_servo: {integral_time_s: 5.0e-324}\n")
    assert _refusal(base_dir / "ti.yaml") == (f"{base_dir / 'ti.yaml'}:4: facility.kuka_servo.integral_time_s: "
                                              "Input should be greater than or equal to 0.001")
    (base_dir / "ok.yaml").write_text(HEAD + "facility:\n  kuka_servo: {integral_time_s: 1.0e-3}\n")
    assert load_scenario(base_dir / "ok.yaml").facility.kuka_servo.integral_time_s == 1e-3
