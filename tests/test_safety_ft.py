"""F/T safety rules: sensor overload (wrist, client flange) and the scenario's contact-force bound.

Each stop is checked against the first row of the trace whose norm, computed here from
the recorded columns, exceeds the limit; the trace is kept through the controlled stop.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from facility.errors import ScenarioError
from facility.run import run_scenario
from facility.safety.config import FT_CLIENT_RATING, FT_WRIST_RATING
from facility.safety.supervisor import Supervisor
from facility.scenario import load_scenario
from facility.trace import read_trace
from helpers import SCENARIO_DIR, assert_stop_trace_complete, stop_row

TOOL_PUSH = SCENARIO_DIR / "hil_jt_tool_push.yaml"
SIM_JT = SCENARIO_DIR / "paper_sim_jt.yaml"
HIL_JT = SCENARIO_DIR / "paper_hil_jt.yaml"


def _push(force_N=(0.0, 0.0, 0.0), torque_Nm=(0.0, 0.0, 0.0), t_s=0.2, duration_s=0.2):
    return [{"type": "ee_wrench", "t_s": t_s, "duration_s": duration_s, "force_N": list(force_N),
             "torque_Nm": list(torque_Nm)}]


def _run(tmp_path, overrides, duration_s=0.6, path=TOOL_PUSH):
    scn = load_scenario(path, {"duration_s": duration_s, "safety.stop_ramp_s": 0.05, **overrides})
    out = tmp_path / "run"
    summary = run_scenario(scn, out, handle_sigint=False, keep_journal=True)
    trace, _ = read_trace(out)
    return summary, trace, out


def _norm(trace, prefix):
    return np.linalg.norm(np.column_stack([trace[f"{prefix}{a}"] for a in "xyz"]), axis=1)


def _assert_first(summary, trace, out, value, limit, rule, channel):
    assert summary["status"] == "safety_stop", summary.get("safety_stop")
    stop = summary["safety_stop"]
    assert (stop["rule"], stop["channel"]) == (rule, channel)
    first = int(np.flatnonzero(value > limit)[0])
    assert stop_row(summary, trace) == first
    assert stop["value"] == pytest.approx(value[first], rel=1e-12)
    assert stop["limit"] == limit
    assert_stop_trace_complete(summary, trace, out)
    return first


def test_wrist_sensor_overload_stops_at_its_rated_force(tmp_path):
    """700 N on the tool: above the Mini45's 580 N; the raw reading crosses it as the arm yields."""
    summary, trace, out = _run(tmp_path, {"faults": _push(force_N=(700.0, 0.0, 0.0))})
    f = _norm(trace, "ft_wrist_f")
    first = _assert_first(summary, trace, out, f, FT_WRIST_RATING.force_N, "ft_wrist_overload_force", "ft_wrist_f")
    assert 0.2 < trace["t_s"][first] < 0.4  # during the push, not before
    assert f[:first].max() <= FT_WRIST_RATING.force_N


def test_wrist_sensor_torque_limit_tightened(tmp_path):
    summary, trace, out = _run(tmp_path, {"faults": _push(torque_Nm=(0.0, 0.0, 4.0)),
                                          "safety.ft_wrist_max_torque_Nm": 3.0})
    t = _norm(trace, "ft_wrist_t")
    first = _assert_first(summary, trace, out, t, 3.0, "ft_wrist_overload_torque", "ft_wrist_t")
    assert trace["t_s"][first] > 0.2
    assert summary["safety"]["limits"]["ft_wrist_max_torque_Nm"] == 3.0


def test_contact_force_bound_on_the_facility_reads_the_compensated_sensor(tmp_path):
    """5 N push, bound 3 N: the facility sees it through ft_comp (tool gravity and inertia removed)."""
    summary, trace, out = _run(tmp_path, {"faults": _push(force_N=(5.0, 0.0, 0.0)), "safety.max_contact_force_N": 3.0})
    f = _norm(trace, "ft_comp_f")
    first = _assert_first(summary, trace, out, f, 3.0, "contact_force", "ft_comp_f")
    assert 0.2 <= trace["t_s"][first] < 0.25


def test_contact_force_bound_on_the_reference_reads_the_truth(tmp_path):
    summary, trace, out = _run(tmp_path, {"plant": "reference", "faults": _push(force_N=(5.0, 0.0, 0.0)),
                                          "safety.max_contact_force_N": 3.0})
    assert "ft_wrist_fx" not in trace  # no sensor in orbit: the rule bounds the truth
    f = _norm(trace, "contact_f")
    first = _assert_first(summary, trace, out, f, 3.0, "contact_force", "contact_f")
    assert 0.2 <= trace["t_s"][first] < 0.25


def test_cli_exit_3_names_the_rule(tmp_path):
    out = tmp_path / "cli"
    faults = json.dumps(_push(force_N=(5.0, 0.0, 0.0)))
    proc = subprocess.run([sys.executable, "-m", "facility.cli", "run", str(TOOL_PUSH), "--out", str(out),
                           "--viewer", "none", "--set", "plant=reference", "--set", "duration_s=0.5",
                           "--set", f"faults={faults}", "--set", "safety.max_contact_force_N=3"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 3, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "[contact_force]" in proc.stdout
    assert json.loads((out / "summary.json").read_text())["safety_stop"]["rule"] == "contact_force"


@pytest.mark.parametrize("field, value", [
    ("ft_wrist_max_force_N", FT_WRIST_RATING.force_N + 1), ("ft_wrist_max_torque_Nm", FT_WRIST_RATING.torque_Nm * 2),
    ("ft_client_max_force_N", FT_CLIENT_RATING.force_N + 1), ("ft_client_max_torque_Nm", FT_CLIENT_RATING.torque_Nm + 1),
    ("max_contact_force_N", -1.0),
])
def test_ft_limits_can_be_tightened_but_never_loosened(tmp_path, field, value):
    text = SIM_JT.read_text() + f"\nsafety:\n  {field}: {value}\n"
    path = tmp_path / "loose.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    line = len(text.rstrip("\n").splitlines())
    assert str(err.value).startswith(f"{path}:{line}: safety.{field}: ")


def _groups(path, overrides=None):
    from facility.build import build
    from facility.trace import trace_columns

    scn = load_scenario(path, overrides or {})
    setup = build(scn)
    columns = trace_columns(setup.plant.joints == "flexible", setup.plant.extra_channels())
    return Supervisor(scn.safety, setup.plant, columns)


def test_rules_absent_without_a_sensor_or_a_bound():
    """The paper's scenarios have no F/T columns: no extra derived checks (no per-cycle cost)."""
    for path in (SIM_JT, HIL_JT):
        sup = _groups(path, {"safety.max_contact_force_N": 3.0})  # no tool: nothing to bound
        assert not any(k.startswith(("ft_", "max_contact")) for k in sup.limits), sup.limits
        assert 3 not in sup.groups[:, 0]


def test_client_flange_sensor_overload_tightened_below_the_mockups_weight(tmp_path):
    """The client robot's flange sensor carries the mockup (30 kg in contact_push_hil):
    a 100 N bound trips at the first reading, on the raw reading's force norm."""
    summary, trace, out = _run(tmp_path, {"safety.ft_client_max_force_N": 100.0}, duration_s=0.2,
                               path=SCENARIO_DIR / "contact_push_hil.yaml")
    f = _norm(trace, "ft_client_f")
    first = _assert_first(summary, trace, out, f, 100.0, "ft_client_overload_force", "ft_client_f")
    # Row 0's reading is not the mockup's weight yet (59 N; the F/T columns of row k + 1 describe t_k).
    assert first <= 1 and f[first] == pytest.approx(30.0 * 9.81, rel=0.05)
