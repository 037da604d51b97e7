"""The report's contact figure: drawn from the trace's contact columns, only when they exist."""

from __future__ import annotations

import numpy as np
import pytest

from facility.compare import load_run
from facility.report import build_figures, write_report
from facility.report_contact import contact_intervals
from facility.run import run_scenario
from facility.scenario import load_scenario
from helpers import SCENARIO_DIR


@pytest.fixture(scope="module")
def contact_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("contact_report") / "run"
    run_scenario(load_scenario(SCENARIO_DIR / "contact_push_sim.yaml", {"duration_s": 3.5}), out, handle_sigint=False)
    return out


@pytest.fixture(scope="module")
def push_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("push_report") / "run"
    push = [{"type": "ee_wrench", "t_s": 0.2, "duration_s": 0.3, "force_N": [5.0, 0.0, 0.0]}]
    run_scenario(load_scenario(SCENARIO_DIR / "hil_jt_tool_push.yaml", {"duration_s": 0.7, "faults": push}), out,
                 handle_sigint=False)
    return out


def _lines(ax):
    return [ln for ln in ax.lines if not ln.get_label().startswith("_")]


def test_contact_figure_plots_the_force_norms_and_the_client_velocity(contact_run):
    run = load_run(contact_run)
    fig = build_figures([run])["contact"]
    a_f, a_t, a_raw, a_v, a_w, a_flag = fig.get_axes()
    tr = run.trace
    (force,) = _lines(a_f)  # the reference: the truth only, no sensor
    f = np.linalg.norm(np.column_stack([tr[f"contact_f{a}"] for a in "xyz"]), axis=1)
    np.testing.assert_allclose(force.get_ydata(), f)
    assert f.max() > 1.0  # the probe pushed the plate
    assert not _lines(a_raw)  # no F/T sensor in orbit
    np.testing.assert_allclose(a_v.lines[0].get_ydata(), 1e3 * tr["client_linvel_x"])
    bands = contact_intervals(tr["t_s"], tr["in_contact"])
    first = tr["t_s"][np.flatnonzero(tr["in_contact"] > 0.5)[0]]
    assert bands and bands[0][0] == first
    assert len(a_f.patches) == len(bands)


def test_contact_figure_on_the_facility_has_the_compensated_and_raw_readings(push_run, tmp_path):
    run = load_run(push_run)
    fig = build_figures([run])["contact"]
    a_f, _, a_raw, *_ = fig.get_axes()
    truth, comp = _lines(a_f)
    assert comp.get_linestyle() == "--"
    t = run.trace["t_s"]
    inside = (t > 0.25) & (t < 0.45)
    np.testing.assert_allclose(truth.get_ydata()[inside], 5.0, rtol=1e-6)  # the 5 N push
    assert np.abs(comp.get_ydata()[inside] - 5.0).max() < 0.2  # the compensated sensor sees it
    (raw,) = _lines(a_raw)
    assert raw.get_ydata()[:100].mean() == pytest.approx(2.0 * 9.81, rel=0.02)  # the 2 kg tool's weight
    paths = write_report([push_run], tmp_path, fmt="png")
    assert (tmp_path / "contact.png") in paths


def test_contact_intervals_merge_short_gaps():
    t = np.arange(10) * 0.01
    flag = np.array([0, 1, 1, 0, 1, 0, 0, 0, 0, 1])
    assert contact_intervals(t, flag, merge_gap_s=0.025) == [(0.01, 0.04), (0.09, 0.09)]
    assert contact_intervals(t, np.zeros(10)) == []
