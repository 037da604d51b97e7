"""``facility compare``: sim vs hardware differences on a common time grid.

Invariants: a run against itself differs by exactly 0; a 2 % change of one channel is
found and named; linear interpolation onto A's grid reproduces linear signals; bad
input ends with exit code 2 and one line, never a traceback.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from facility.compare import GROUPS, RunData, compare_runs, load_run
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import TRACE_NAME
from helpers import assert_one_clear_line, cli

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
SHORT = {"duration_s": 1.5}  # covers the hold and the start of the move (it begins at 1 s)
CORE = [g for g in GROUPS if not g.optional]  # the paper's groups; the contact ones: tests/test_compare_contact.py
ALL_CHANNELS = [c for g in CORE for c in g.channels]
N_ROWS = len(ALL_CHANNELS) + sum(len(g.channels) > 1 for g in CORE)  # channels + group norms


@pytest.fixture(scope="module")
def ref_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref")
    assert run_scenario(load_scenario(SCENARIOS / "paper_sim_jt.yaml", SHORT), out, handle_sigint=False)["status"] == "ok"
    return out


@pytest.fixture(scope="module")
def fac_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fac")
    assert run_scenario(load_scenario(SCENARIOS / "paper_hil_jt.yaml", SHORT), out, handle_sigint=False)["status"] == "ok"
    return out


def _rewrite_column(src: Path, dst: Path, column: str, fn) -> None:
    """Copy run folder ``src`` to ``dst`` with ``column`` replaced by fn(column values)."""
    shutil.copytree(src, dst)
    table = pq.read_table(dst / TRACE_NAME)
    i = table.schema.get_field_index(column)
    new = pa.array(fn(table.column(column).to_numpy()))
    pq.write_table(table.set_column(i, table.schema.field(i), new), dst / TRACE_NAME)


def _rows(path: Path) -> dict[str, dict]:
    data = json.loads(path.read_text())
    return {f"{r['group']}/{r['channel']}": r for r in data["rows"]}


def test_run_against_itself_is_exactly_zero(ref_run, tmp_path):
    proc = cli("compare", ref_run, ref_run, "--out", tmp_path, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = _rows(tmp_path / "compare.json")
    assert len(rows) == N_ROWS
    for name, r in rows.items():
        assert r["max_abs"] == 0.0 and r["rms"] == 0.0, (name, r)
        assert r["passed"]
    assert "PASS: every difference within its tolerance" in proc.stdout


def test_reference_vs_facility_reports_every_channel(ref_run, fac_run, tmp_path):
    proc = cli("compare", ref_run, fac_run, cwd=tmp_path)
    assert proc.returncode in (0, 1), proc.stderr
    assert "Traceback" not in proc.stderr
    path = fac_run / "compare.json"  # default: RUN_B's folder
    data = json.loads(path.read_text())
    assert data["samples"] == 1500 and data["t_start_s"] == 0.0
    assert data["passed"] == (proc.returncode == 0)
    channels = {r["channel"] for r in data["rows"]}
    assert set(ALL_CHANNELS) <= channels
    for r in data["rows"]:
        assert r["max_abs"] is not None and np.isfinite(r["max_abs"]) and np.isfinite(r["rms"]), r
        assert 0.0 <= r["rms"] <= r["max_abs"], r
    # Different plants (flexible joints, friction): the joints cannot agree bit for bit.
    assert all(r["max_abs"] > 0 for r in data["rows"] if r["group"] == "joint_position")
    for c in ALL_CHANNELS:
        assert c in proc.stdout


def test_two_percent_on_one_channel_is_detected_and_named(ref_run, tmp_path):
    bad = tmp_path / "perturbed"
    _rewrite_column(ref_run, bad, "q_2", lambda x: 1.02 * x)
    proc = cli("compare", ref_run, bad, cwd=tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    rows = _rows(bad / "compare.json")
    q2 = rows["joint_position/q_2"]
    assert not q2["passed"]
    q2_ref = pq.read_table(ref_run / TRACE_NAME).column("q_2").to_numpy()
    assert q2["max_abs"] == pytest.approx(0.02 * np.abs(q2_ref).max(), rel=1e-9)  # ~14 mrad
    failed = {k for k, r in rows.items() if not r["passed"]}
    assert failed == {"joint_position/q_2", "joint_position/norm"}
    q2_line = next(line for line in proc.stdout.splitlines() if " q_2 " in f" {line} ")
    assert q2_line.rstrip().endswith("FAIL")
    assert "FAIL: 2 of" in proc.stdout and "q_2" in proc.stdout.splitlines()[-2]


def test_tolerance_override_of_channel_and_group(ref_run, tmp_path):
    bad = tmp_path / "perturbed"
    _rewrite_column(ref_run, bad, "q_2", lambda x: 1.02 * x)
    # A channel override loosens that channel only; the group's norm keeps its bound.
    proc = cli("compare", ref_run, bad, "--tolerance", "q_2=0.1", cwd=tmp_path)
    assert proc.returncode == 1
    rows = _rows(bad / "compare.json")
    assert rows["joint_position/q_2"]["passed"] and rows["joint_position/q_2"]["tolerance"] == 0.1
    assert not rows["joint_position/norm"]["passed"]
    proc = cli("compare", ref_run, bad, "--tolerance", "joint_position=0.1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout
    assert all(r["tolerance"] == 0.1 for k, r in _rows(bad / "compare.json").items() if k.startswith("joint_position/"))


def test_linear_interpolation_onto_a_grid_within_the_overlap():
    """B on a coarser, shifted grid: linear signals are reproduced on A's grid, and only
    the overlap of the two spans is compared."""
    def run(t_s: np.ndarray) -> RunData:
        trace = {"t_s": t_s}
        for k, c in enumerate(ALL_CHANNELS):
            if c != "base_quat":
                trace[c] = (k + 1) * 0.01 * t_s - 0.3
        half = np.deg2rad(5.0) * t_s / 2  # base rotating at 5 deg/s about z
        trace.update(base_quat_w=np.cos(half), base_quat_x=0 * t_s, base_quat_y=0 * t_s, base_quat_z=np.sin(half))
        return RunData(Path("synthetic"), trace, {})

    a = run(np.arange(0.0, 2.0, 0.001))
    b = run(np.arange(0.2007, 3.0, 0.003))
    cmp = compare_runs(a, b)
    assert cmp.t_start_s == pytest.approx(0.201) and cmp.t_end_s == pytest.approx(1.999)
    assert cmp.samples == 1799 and "interpolated" in cmp.grid
    rows = {r.channel: r for r in cmp.rows if r.channel != "norm"}
    for c in ALL_CHANNELS:
        if c != "base_quat":
            assert rows[c].max_abs < 1e-9, (c, rows[c])
    # Chord vs arc of a 5 deg/s rotation over 3 ms: (interpolated) angle error <= 1e-6 deg.
    assert rows["base_quat"].max_abs < 1e-6
    assert cmp.passed


def test_load_run_reads_summary_label(ref_run, fac_run):
    assert load_run(ref_run).label == "paper_sim_jt (reference)"
    assert load_run(fac_run).label == "paper_hil_jt (facility)"


def test_missing_folder(ref_run, tmp_path):
    assert_one_clear_line(cli("compare", ref_run, tmp_path / "nope", cwd=tmp_path), "nope", "no such run folder")


def test_folder_without_trace(ref_run, tmp_path):
    (tmp_path / "empty").mkdir()
    assert_one_clear_line(cli("compare", tmp_path / "empty", ref_run, cwd=tmp_path), "empty", "no trace.parquet")


def test_damaged_trace(ref_run, tmp_path):
    shutil.copytree(ref_run, tmp_path / "broken")
    (tmp_path / "broken" / TRACE_NAME).write_bytes(b"not parquet")
    assert_one_clear_line(cli("compare", ref_run, tmp_path / "broken", cwd=tmp_path), "broken", "not a readable Parquet")


def test_no_overlap(ref_run, tmp_path):
    later = tmp_path / "later"
    _rewrite_column(ref_run, later, "t_s", lambda t: t + 100.0)
    assert_one_clear_line(cli("compare", ref_run, later, cwd=tmp_path), "do not overlap")


@pytest.mark.parametrize("item, fragment", [
    ("q_9=0.1", "'q_9' is not a channel or group"),
    ("q_2=abc", "'abc' is not a number"),
    ("q_2=-1", "'-1' is not a number >= 0"),
    ("q_2", "expected CHANNEL=VALUE"),
])
def test_bad_tolerance(ref_run, tmp_path, item, fragment):
    assert_one_clear_line(cli("compare", ref_run, ref_run, "--tolerance", item, cwd=tmp_path), item, fragment)
