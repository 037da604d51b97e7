"""``facility report`` (paper-style figures) and ``facility export`` (.mat / .csv).

The figures' data are checked against independent computations (the trace's own
err_pos columns, Euler angles rebuilt into matrices through MuJoCo); the exports must
read back to the very same float64 values.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import scipy.io
from helpers import cli, quat_wxyz_to_rot

from controllers.trajectory import euler321_to_matrix
from facility.compare import load_run
from facility.export import matlab_name_problem
from facility.report import FIGURE_NAMES, base_series, build_figures, reference_series, tracking_series
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import TRACE_NAME

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
SHORT = {"duration_s": 1.5}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def ref_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ref")
    run_scenario(load_scenario(SCENARIOS / "paper_sim_jt.yaml", SHORT), out, handle_sigint=False)
    return out


@pytest.fixture(scope="module")
def fac_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fac")
    run_scenario(load_scenario(SCENARIOS / "paper_hil_jt.yaml", SHORT), out, handle_sigint=False)
    return out


def _data_lines(ax):
    return [line for line in ax.lines if not line.get_label().startswith("_")]


def test_report_figures_overlay_one_line_per_run(ref_run, fac_run):
    runs = [load_run(ref_run), load_run(fac_run)]
    window = runs[0].summary["tracking"]["move_window_s"]
    assert window == runs[1].summary["tracking"]["move_window_s"] == [1.0, 1.5]  # clipped to the run
    figs = build_figures(runs)
    assert tuple(figs) == FIGURE_NAMES
    for name, fig in figs.items():
        axes = fig.get_axes()
        assert len(axes) == 6, name
        for ax in axes:
            assert len(_data_lines(ax)) == 2, (name, ax.get_title())
            windows = [line for line in ax.lines if line.get_label() == "_move window"]
            assert sorted(line.get_xdata()[0] for line in windows) == window  # drawn once for both runs
            assert "[" in ax.get_ylabel() and ax.get_title()
        legend = [t.get_text() for t in fig.legends[0].get_texts()]
        assert "paper_sim_jt (reference)" in legend and "paper_hil_jt (facility)" in legend
        assert fig.get_suptitle()


def test_report_cli_writes_three_pngs(ref_run, fac_run, tmp_path):
    proc = cli("report", ref_run, fac_run, "--out", tmp_path / "figs", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for name in FIGURE_NAMES:
        png = tmp_path / "figs" / f"{name}.png"
        assert png.read_bytes()[:8] == PNG_MAGIC
        assert png.stat().st_size > 30_000, name  # six panels of curves, not a blank canvas


def test_report_default_folder_is_the_first_run(ref_run, tmp_path):
    proc = cli("report", ref_run, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert all((ref_run / f"{n}.png").is_file() for n in FIGURE_NAMES)


def test_report_missing_run_is_one_line(ref_run, tmp_path):
    proc = cli("report", ref_run, tmp_path / "nope", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [f"error: {tmp_path / 'nope'}: no such run folder"]


def test_tracking_series_is_eq6_and_euler_of_r_ee_r_ref_t(fac_run):
    run = load_run(fac_run)
    t, pos_mm, euler_deg = tracking_series(run)
    tr = run.trace
    err = np.column_stack([tr[f"err_pos_{a}"] for a in "xyz"])  # eq. (6), written by the controller
    np.testing.assert_allclose(pos_mm, 1e3 * err, atol=1e-9)
    for k in range(0, len(t), 97):
        r_ee = quat_wxyz_to_rot([tr[f"ee_quat_{a}"][k] for a in "wxyz"])
        r_ref = quat_wxyz_to_rot([tr[f"ref_quat_{a}"][k] for a in "wxyz"])
        np.testing.assert_allclose(euler321_to_matrix(*np.deg2rad(euler_deg[k])), r_ee @ r_ref.T, atol=1e-12)


def test_base_and_reference_series_are_relative_to_the_start(ref_run):
    run = load_run(ref_run)
    tr = run.trace
    for series, prefix in ((base_series, "base"), (reference_series, "ref")):
        t, _, euler_deg = series(run)
        np.testing.assert_array_equal(euler_deg[0], 0.0)
        r0 = quat_wxyz_to_rot([tr[f"{prefix}_quat_{a}"][0] for a in "wxyz"])
        k = len(t) - 1
        rk = quat_wxyz_to_rot([tr[f"{prefix}_quat_{a}"][k] for a in "wxyz"])
        np.testing.assert_allclose(euler321_to_matrix(*np.deg2rad(euler_deg[k])), rk @ r0.T, atol=1e-12)
    _, disp_mm, _ = base_series(run)
    assert np.all(disp_mm[0] == 0.0) and np.abs(disp_mm).max() > 1e-3  # the base has started to move
    # The scenario's waypoint is euler321_deg [0, 20, 0]: psi and phi of the reference stay 0.
    _, _, ref_euler = reference_series(run)
    assert np.abs(ref_euler[:, [0, 2]]).max() < 1e-9 and ref_euler[-1, 1] > 0.01


def test_trace_columns_are_matlab_identifiers(fac_run):
    names = pq.read_schema(fac_run / TRACE_NAME).names  # flexible joints + facility channels
    assert [n for n in names if matlab_name_problem(n)] == []
    for bad in ("1q", "q-1", "end", "_q", "x" * 64):
        assert matlab_name_problem(bad), bad


def test_export_mat_round_trips(fac_run, tmp_path):
    out = tmp_path / "fac.mat"
    proc = cli("export", fac_run, "--format", "mat", "--out", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    mat = scipy.io.loadmat(out, simplify_cells=True)
    table = pq.read_table(fac_run / TRACE_NAME)
    for field in table.schema:
        np.testing.assert_array_equal(mat[field.name], table.column(field.name).to_numpy())
        assert mat["meta"]["units"][field.name] == field.metadata[b"unit"].decode()
    assert mat["meta"]["scenario"] == "paper_hil_jt" and mat["meta"]["plant"] == "facility"
    assert mat["meta"]["dt_s"] == 0.001
    assert mat["meta"]["units"]["qd_3"] == "rad/s"


def test_export_csv_has_header_and_every_row(ref_run, tmp_path):
    proc = cli("export", ref_run, "--format", "csv", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    path = ref_run / "trace.csv"  # default: in the run folder
    table = pq.read_table(ref_run / TRACE_NAME)
    lines = path.read_text().splitlines()
    assert lines[0].split(",") == table.column_names
    assert len(lines) == 1 + table.num_rows == 1501
    values = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(values, np.column_stack([c.to_numpy() for c in table.columns]))


def test_export_bad_input_is_one_line(ref_run, tmp_path):
    proc = cli("export", tmp_path, "--format", "csv", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "no trace.parquet" in proc.stderr
    proc = cli("export", ref_run, "--format", "mat", "--out", tmp_path, cwd=tmp_path)
    assert proc.returncode == 2 and "is a folder" in proc.stderr
