"""The ``facility`` command line, through real subprocesses.

Bad input must end with exit code 2 and one clear line on stderr that names the file
(and the line and field where there is one), never a traceback.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from helpers import SCENARIO_DIR, SCENARIO_FILES, assert_one_clear_line, cli

from facility.trace import trace_columns

BASE_TEXT = (SCENARIO_DIR / "paper_sim_jt.yaml").read_text()


def _line_of(text: str, needle: str) -> int:
    """1-based line number of the first line containing ``needle``."""
    for i, line in enumerate(text.splitlines(), start=1):
        if needle in line:
            return i
    raise AssertionError(f"{needle!r} not in the text")


def _edit(old: str, new: str) -> str:
    assert BASE_TEXT.count(old) == 1, old
    return BASE_TEXT.replace(old, new)


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.name)
def test_validate_accepts_every_scenario(path, tmp_path):
    proc = cli("validate", path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert ": ok" in proc.stdout and path.stem in proc.stdout


def test_missing_file(tmp_path):
    assert_one_clear_line(cli("validate", "nope.yaml", cwd=tmp_path), "nope.yaml", "no such file")


def test_invalid_yaml(tmp_path):
    (tmp_path / "bad.yaml").write_text("name: x\nduration_s: 1: 2\n")
    assert_one_clear_line(cli("validate", "bad.yaml", cwd=tmp_path), "bad.yaml:2:", "not valid YAML")


def test_empty_file(tmp_path):
    (tmp_path / "empty.yaml").write_text("")
    assert_one_clear_line(cli("validate", "empty.yaml", cwd=tmp_path), "empty.yaml", "empty")


def test_not_a_mapping(tmp_path):
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    assert_one_clear_line(cli("validate", "list.yaml", cwd=tmp_path), "list.yaml:1:", "mapping")


def test_unknown_controller_type(tmp_path):
    text = _edit("type: jacobian_transpose", "type: pid")
    (tmp_path / "unk.yaml").write_text(text)
    line = assert_one_clear_line(cli("validate", "unk.yaml", cwd=tmp_path), "unk.yaml:", "controller", "'pid'")
    assert "jacobian_transpose" in line and "feedback_linearization" in line  # the valid choices
    # points at the controller block (its key or its type line)
    assert any(f"unk.yaml:{_line_of(text, key)}:" in line for key in ("controller:", "type: pid")), line


def test_wrong_vector_length(tmp_path):
    text = _edit("kp: [1000, 1000, 1000, 200, 200, 200]", "kp: [1000, 1000, 1000, 200, 200]")
    (tmp_path / "kp5.yaml").write_text(text)
    n = _line_of(text, "kp: [")
    assert_one_clear_line(cli("validate", "kp5.yaml", cwd=tmp_path),
                           f"kp5.yaml:{n}: controller.kp: expected 6 values, got 5")


def test_unknown_key(tmp_path):
    text = _edit("dt_s: 0.001\n", "dt_s: 0.001\nbogus_key: 3\n")
    (tmp_path / "unkkey.yaml").write_text(text)
    n = _line_of(text, "bogus_key")
    assert_one_clear_line(cli("validate", "unkkey.yaml", cwd=tmp_path), f"unkkey.yaml:{n}: bogus_key", "unknown")


def test_unknown_nested_key(tmp_path):
    text = _edit("  mass_kg: 150.0\n", "  mass_kg: 150.0\n  colour: red\n")
    (tmp_path / "nested.yaml").write_text(text)
    n = _line_of(text, "colour")
    assert_one_clear_line(cli("validate", "nested.yaml", cwd=tmp_path), f"nested.yaml:{n}: satellite.colour", "unknown")


def test_wrong_type(tmp_path):
    text = _edit("duration_s: 30.0", 'duration_s: "long"')
    (tmp_path / "wrongtype.yaml").write_text(text)
    n = _line_of(text, "duration_s")
    assert_one_clear_line(cli("validate", "wrongtype.yaml", cwd=tmp_path), f"wrongtype.yaml:{n}: duration_s:", "number")


def test_negative_mass(tmp_path):
    text = _edit("mass_kg: 150.0", "mass_kg: -150.0")
    (tmp_path / "negmass.yaml").write_text(text)
    n = _line_of(text, "mass_kg")
    assert_one_clear_line(cli("validate", "negmass.yaml", cwd=tmp_path), f"negmass.yaml:{n}: satellite.mass_kg:", "greater than or equal to 1")


def test_error_in_an_extending_file_names_that_file(tmp_path):
    (tmp_path / "base.yaml").write_text(BASE_TEXT)
    (tmp_path / "child.yaml").write_text("extends: base.yaml\nname: child\nsatellite:\n  mass_kg: -1\n")
    assert_one_clear_line(cli("validate", "child.yaml", cwd=tmp_path), "child.yaml:4: satellite.mass_kg:")


def test_bad_override(tmp_path):
    proc = cli("validate", SCENARIO_DIR / "paper_sim_jt.yaml", "--set", "controller.kp=[1, 2]", cwd=tmp_path)
    assert_one_clear_line(proc, "--set controller.kp", "expected 6 values, got 2")


def test_run_writes_the_output_contract(tmp_path):
    out = tmp_path / "run"
    proc = cli("run", SCENARIO_DIR / "paper_sim_jt.yaml", "--set", "duration_s=0.3", "--out", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    contract = {
        "scenario", "plant", "controller", "joints", "dt_s", "duration_s", "steps", "status",
        "tracking", "base", "momentum", "timing",
    }
    assert contract <= set(summary)
    assert {"max_position_error_m", "max_orientation_error_deg", "steady_position_error_m",
            "steady_orientation_error_deg"} <= set(summary["tracking"])
    assert {"max_displacement_m", "max_rotation_deg"} <= set(summary["base"])
    assert {"max_linear_drift_Ns", "max_angular_drift_Nms"} <= set(summary["momentum"])
    assert {"wall_s", "real_time_factor", "cycle_us_p50", "cycle_us_p99"} <= set(summary["timing"])
    assert summary["scenario"] == "paper_sim_jt" and summary["plant"] == "reference"
    assert summary["controller"] == "jacobian_transpose" and summary["joints"] == "rigid"
    assert summary["status"] == "ok"
    assert summary["duration_s"] == 0.3 and summary["dt_s"] == 0.001 and summary["steps"] == 300
    table = pq.read_table(out / "trace.parquet")
    assert table.column_names == trace_columns(False, [])
    assert table.num_rows == 300
    assert all(f.metadata and f.metadata.get(b"unit") for f in table.schema), "every column carries a unit"
    assert table.schema.metadata[b"status"] == b"ok"
    t = table.column("t_s").to_numpy()
    assert t[0] == 0.0 and abs(t[-1] - 0.299) < 1e-12


# ---------------------------------------------------------------- what ran is recorded
KP = [500.0, 500.0, 500.0, 100.0, 100.0, 100.0]


@pytest.fixture(scope="module")
def chain_runs(tmp_path_factory):
    """A run of a two-level extends chain with --set gains, and its re-run with --from.

    base/grand.yaml is paper_sim_jt; base/parent.yaml extends it (a path relative to
    base/, the folder of the file that names it) and changes the satellite mass; child.yaml
    extends base/parent.yaml and changes the name.
    """
    root = tmp_path_factory.mktemp("chain")
    (root / "base").mkdir()
    (root / "base" / "grand.yaml").write_text(BASE_TEXT)
    (root / "base" / "parent.yaml").write_text("extends: grand.yaml\nname: parent\nsatellite: {mass_kg: 210.0}\n")
    (root / "child.yaml").write_text("extends: base/parent.yaml\nname: child\n"  # a move within the 0.3 s run
                                     "trajectory: {waypoints: [{t_s: 0.0}, {t_s: 0.2, pos_offset_m: [0.01, 0, 0]}]}\n")
    kp = "controller.kp=[" + ",".join(f"{k:g}" for k in KP) + "]"
    first = cli("run", "child.yaml", "--set", "duration_s=0.3", "--set", kp, "--out", "r1", "--viewer", "none", cwd=root)
    again = cli("run", "--from", "r1", "--out", "r2", "--viewer", "none", cwd=root)
    return root, first, again


def test_the_run_folder_holds_the_resolved_scenario_with_overrides_and_parents(chain_runs):
    from facility.scenario import load_scenario
    from facility.scenario.record import RESOLVED_NAME

    root, first, _ = chain_runs
    assert first.returncode == 0, first.stderr
    text = (root / "r1" / RESOLVED_NAME).read_text()
    resolved = yaml.safe_load(text)
    assert "extends" not in resolved
    assert resolved["name"] == "child"  # the child's field
    assert resolved["satellite"]["mass_kg"] == 210.0  # the parent's
    grand = yaml.safe_load(BASE_TEXT)
    assert resolved["controller"]["kd"] == grand["controller"]["kd"]  # the grandparent's
    assert resolved["controller"]["kp"] == KP and resolved["duration_s"] == 0.3  # the overrides
    assert resolved["arm"]["torque_loop"] == {"kt": 2.0, "dt_s": 0.012}  # defaults filled in (schema.py)
    # What the loader reads back is the scenario the chain and the overrides make.
    want = load_scenario(root / "child.yaml", {"duration_s": 0.3, "controller.kp": KP})
    assert load_scenario(root / "r1" / RESOLVED_NAME) == want
    meta = pq.read_schema(root / "r1" / "trace.parquet").metadata
    assert meta[b"scenario_yaml"].decode() == text
    assert json.loads(meta[b"scenario_overrides"]) == {"duration_s": 0.3, "controller.kp": KP}
    assert meta[b"scenario_file_yaml"].decode() == (root / "child.yaml").read_text()


def test_run_from_reproduces_the_trace_but_for_timing(chain_runs):
    root, first, again = chain_runs
    assert first.returncode == 0 and again.returncode == 0, again.stderr
    a, b = pq.read_table(root / "r1" / "trace.parquet"), pq.read_table(root / "r2" / "trace.parquet")
    assert a.column_names == b.column_names and a.num_rows == b.num_rows == 300
    for name in a.column_names:
        if name != "cycle_us":
            assert np.array_equal(a.column(name).to_numpy(), b.column(name).to_numpy()), name
    for name in ("q_1", "qd_4", "tau_cmd_2", "base_pos_x", "err_pos_x"):  # the run moved: not a trivial trace
        assert np.ptp(a.column(name).to_numpy()) > 0, name


def test_a_short_run_says_why_its_move_and_steady_figures_are_blank(chain_runs):
    _, first, _ = chain_runs
    steady = [line for line in first.stdout.splitlines() if line.startswith("  max error (steady hold)")]
    assert len(steady) == 1 and steady[0].endswith("  -  -")
    # The child's last waypoint is at 0.2 s, metrics.settle_s 5 s; the run ends at 0.3 s.
    assert ("(no steady figures: the run ended at 0.3 s, before the steady window starts at 5.2 s;"
            in first.stdout)
    assert "no move" not in first.stdout


def test_run_from_a_folder_without_a_record_exits_2(tmp_path):
    (tmp_path / "old").mkdir()
    assert_one_clear_line(cli("run", "--from", "old", cwd=tmp_path), "old", "no scenario.resolved.yaml")


def test_run_needs_a_scenario_or_from(tmp_path):
    proc = cli("run", cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.startswith("usage: facility run")
    assert "give a scenario file or --from RUN_DIR" in proc.stderr


# ---------------------------------------------------------------- messages
def test_version_prints_the_version(tmp_path):
    from importlib.metadata import version

    proc = cli("--version", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.strip() == f"facility {version('oos-facility')}"


@pytest.mark.parametrize("args, why", [
    (["--set", "a", "b"], "argument --set: 'a' is not dotted.path=value"),
    (["--set", "a=1", "b"], "unrecognized arguments: b"),
])
def test_a_malformed_set_shows_the_subcommands_usage_and_what_is_wrong(tmp_path, args, why):
    proc = cli("validate", SCENARIO_DIR / "paper_sim_jt.yaml", *args, cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[0].startswith("usage: facility validate ")  # not the top level's "usage: facility [-h] ..."
    assert lines[-1].startswith(f"facility validate: error: {why}")


def test_every_option_of_every_subcommand_is_described():
    import argparse

    from facility.cli import build_parser
    from facility.cli_support import _subparsers

    subs = _subparsers(build_parser())
    assert {"run", "validate", "compare", "report", "export", "sweep", "recover", "schema"} <= set(subs)
    missing = [f"{name} {a.option_strings or a.dest}" for name, sub in subs.items() for a in sub._actions
               if not isinstance(a, argparse._HelpAction) and not (a.help and a.help.strip())]
    assert not missing, f"options without a --help description: {missing}"


def test_several_scenario_errors_each_get_an_error_line_in_line_order(tmp_path):
    text = _edit("mass_kg: 150.0", "mass_kg: -5") + "' ': null\n"
    text = text.replace("kp: [1000, 1000, 1000, 200, 200, 200]", "kp: [1, 2]")
    assert "kp: [1, 2]" in text
    (tmp_path / "bad.yaml").write_text(text)
    proc = cli("validate", "bad.yaml", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    want = [(_line_of(text, "mass_kg"), "satellite.mass_kg: Input should be greater than or equal to 1"),
            (_line_of(text, "kp: [1, 2]"), "controller.kp: expected 6 values, got 2"),
            (_line_of(text, "' ': null"), "' ': unknown field")]  # a key of blanks, quoted
    assert want == sorted(want)
    assert lines == [f"error: bad.yaml:{n}: {msg}" for n, msg in want]


def test_a_closed_output_pipe_ends_quietly(chain_runs):
    """`facility compare A B | head`: the reader goes away; no 'error: Broken pipe'."""
    import subprocess
    import sys

    root = chain_runs[0]
    proc = subprocess.Popen([sys.executable, "-m", "facility.cli", "compare", "r1", "r2", "--out", "cmp"], cwd=root,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # before the command has printed anything (it is still importing)
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 141, err  # 128 + SIGPIPE, as a shell reports a cut pipe
    assert err == ""


def test_paced_final_table_shows_the_clock_figures_and_the_progress_line_agrees(tmp_path):
    """The progress line's real-time factor counts from the loop's start, as the summary
    does; the final table carries the paced clock's overruns and lateness."""
    import io

    from facility.cli_table import _fmt, print_summary
    from facility.run import run_scenario
    from facility.scenario import load_scenario

    seen = []
    scn = load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml", {"duration_s": 1.0})
    summary = run_scenario(scn, None, paced=True, handle_sigint=False, progress=lambda k, n, info: seen.append(info))
    last = seen[-1]
    assert last["t_s"] >= 0.9
    rate_progress = last["t_s"] / last["wall_s"]
    assert rate_progress == pytest.approx(summary["timing"]["real_time_factor"], rel=0.05)
    assert last["overruns"] <= summary["clock"]["overruns"]
    out = io.StringIO()
    print_summary(summary, out)
    table = out.getvalue()
    clock = summary["clock"]
    assert re.search(rf"^  paced overruns +{clock['overruns']}  \(cycles late by > 500 us", table, re.M), table
    assert (f"{_fmt(clock['lateness_us_p50'], ' us')} / {_fmt(clock['lateness_us_p99'], ' us')} / "
            f"{_fmt(clock['lateness_us_max'], ' us')}") in table
    assert f"(x{_fmt(summary['timing']['real_time_factor'])} real time)" in table


def _table(path, overrides):
    import io

    from facility.cli_table import print_summary
    from facility.run import run_scenario
    from facility.scenario import load_scenario

    summary = run_scenario(load_scenario(path, overrides), None, handle_sigint=False)
    out = io.StringIO()
    print_summary(summary, out)
    return summary, out.getvalue()


def test_final_table_says_drift_only_where_momentum_is_conserved():
    """Free motion: drift. A pushed tool: changed by the wrench. A client: the drift of
    servicer + client (momentum.total), the servicer's own change beside it."""
    from facility.cli_table import _fmt

    def figures(m):
        return f"{_fmt(m['max_linear_drift_Ns'], ' Ns')}  {_fmt(m['max_angular_drift_Nms'], ' Nms')}"

    summary, table = _table(SCENARIO_DIR / "paper_sim_jt.yaml", {"duration_s": 0.3})
    assert re.search(rf"^  momentum drift +{re.escape(figures(summary['momentum']))}$", table, re.M), table
    push = [{"type": "ee_wrench", "t_s": 0.1, "duration_s": 0.1, "force_N": [5.0, 0.0, 0.0]}]
    summary, table = _table(SCENARIO_DIR / "hil_jt_tool_push.yaml", {"plant": "reference", "duration_s": 0.3,
                                                                     "faults": push})
    assert "drift" not in table, table
    assert re.search(rf"^  momentum change \(external wrench\) +{re.escape(figures(summary['momentum']))}$", table, re.M)
    assert summary["momentum"]["max_linear_drift_Ns"] == pytest.approx(0.5, rel=0.01)  # F dt = 5 N x 0.1 s
    summary, table = _table(SCENARIO_DIR / "contact_push_sim.yaml", {"duration_s": 4.0})
    mom = summary["momentum"]
    assert summary["contact"]["first_contact_t_s"] is not None  # the probe touched the plate
    assert re.search(rf"^  momentum drift \(servicer \+ client\) +{re.escape(figures(mom['total']))}$", table, re.M), table
    assert re.search(rf"^  servicer momentum change \(by the client\) +{re.escape(figures(mom))}$", table, re.M), table
    assert mom["total"]["max_linear_drift_Ns"] < 1e-3 * mom["max_linear_drift_Ns"]  # conserved; the servicer's is not
