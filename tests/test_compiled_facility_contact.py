"""The facility's compiled cycle with its contact side (facility/compiled/facility_contact.py, issue 15).

* contact_push_hil (client KUKA, wrist and flange F/T sensors, wrench feedback, the client
  port's observer) and bounce_1d_hil (the bumper) through the compiled cycle give the
  readable stages' trace bit for bit, through the first contact (every column but cycle_us).
* The passivity controller (facility.passivity.delay: true) too, and capture_tumbling_hil through
  its capture (the handle-relative reference and the hold-at-capture latch, sampled in Python).
* Safety stops in contact, with their controlled stops, are the readable ones: a row rule
  (safety.max_contact_force_N on the compensated wrist wrench) and the energy rule
  (a SafetyStop raised by a Python stage after the servicer's servo ran).
* Runs with a contact stage that has no compiled form fall back and say why.
* The summaries (which read the readable objects the compiled contact side shares its state with)
  agree but for the wall-clock figures.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import SCENARIO_DIR, assert_same_but_cycle_us
from test_compiled_facility import _both

import facility.compiled.warmup as warmup
from facility.errors import ModelError
from facility.run import run_scenario
from facility.scenario import load_scenario

# contact_push_hil: the probe first touches the client's plate at ~3.03 s (contact_push_sim's trajectory).
_PUSH_S = 3.5


def _first(trace: dict, column: str) -> float:
    on = np.nonzero(trace[column] > 0.5)[0]
    assert len(on), f"no {column} in the run"
    return float(trace["t_s"][on[0]])


def _flat(d: dict, pre: str = "") -> dict:
    out = {}
    for k, v in d.items():
        out.update(_flat(v, f"{pre}{k}.") if isinstance(v, dict) else {pre + k: v})
    return out


def _same_summary_but_timing(s_r: dict, s_c: dict) -> None:
    """The summaries agree but for the wall-clock figures and which cycle ran: the summary reads the
    readable objects (the contact impulse, the port's peaks and bound, the client's state), which the
    compiled contact side shares with its kernels (facility.compiled.facility_contact, bind and sync)."""
    skip = ("timing.", "cycle.", "_stage")
    a, b = ({k: v for k, v in _flat(s).items() if not k.startswith(skip)} for s in (s_r, s_c))
    assert set(a) == set(b)
    differ = [k for k in a if a[k] != b[k]]
    assert not differ, differ


def test_contact_push_on_the_compiled_facility_gives_the_readable_trace_bit_for_bit(tmp_path):
    s_r, a, s_c, b = _both("contact_push_hil", tmp_path, duration_s=_PUSH_S)
    assert s_r["status"] == s_c["status"] == "ok"
    assert _first(a, "in_contact") < _PUSH_S - 0.2  # the push is in the run, with some cycles of contact
    assert np.max(np.abs(a["ft_client_comp_fx"])) > 1.0  # the flange sensor felt it, the virtual client moved
    assert np.ptp(a["client_pos_x"]) > 0.0 and np.ptp(a["client_kuka_q_cmd_1"]) > 0.0
    assert np.ptp(a["port_energy_J"]) > 0.0  # the port's observer ran
    assert_same_but_cycle_us(a, b)
    assert s_r["contact"]["impulse_Ns"] > 0.0 and s_r["energy"]["port_peak_force_N"] > 0.0
    _same_summary_but_timing(s_r, s_c)


def test_the_passivity_controller_on_the_compiled_facility_gives_the_readable_trace(tmp_path):
    s_r, a, s_c, b = _both("contact_push_hil", tmp_path, duration_s=_PUSH_S, **{"facility.passivity.delay": True})
    assert s_r["status"] == s_c["status"] == "ok"
    assert _first(a, "in_contact") < _PUSH_S - 0.2
    assert_same_but_cycle_us(a, b)


def test_the_bumper_on_the_compiled_facility_gives_the_readable_trace_bit_for_bit(tmp_path):
    s_r, a, s_c, b = _both("bounce_1d_hil", tmp_path)  # its 2 s: the approach, the bounce, the way back
    assert s_r["status"] == s_c["status"] == "ok"
    assert np.max(a["bumper_penetration_m"]) > 1e-3 and np.max(np.abs(a["bumper_fx"])) > 1.0  # it bounced
    assert_same_but_cycle_us(a, b)


def test_a_capture_on_the_compiled_facility_gives_the_readable_trace_bit_for_bit(tmp_path):
    # capture_tumbling_hil: the handle-relative reference, the gripper closing at ~6.47 s (the weld in
    # the lab), the hold-at-capture latch after it: both Python references through the compiled cycle.
    s_r, a, s_c, b = _both("capture_tumbling_hil", tmp_path, duration_s=7.0)
    assert s_r["status"] == s_c["status"] == "ok"
    assert 6.0 < _first(a, "gripper_closed") < 6.9
    assert_same_but_cycle_us(a, b)
    assert s_r["contact"]["captured"] and s_r["contact"]["capture_t_s"] == s_c["contact"]["capture_t_s"]
    _same_summary_but_timing(s_r, s_c)


@pytest.mark.parametrize("update, rule", [
    ({"safety.max_contact_force_N": 2.0}, "contact_force"),
    ({"facility.passivity.max_emulation_energy_J": 1e-6}, "emulation_energy"),
], ids=["contact_force_row_rule", "energy_rule"])
def test_a_stop_in_contact_on_the_compiled_facility_is_the_readable_one(update, rule, tmp_path):
    s_r, a, s_c, b = _both("contact_push_hil", tmp_path, duration_s=_PUSH_S, **update)
    assert s_r["status"] == s_c["status"] == "safety_stop"
    assert rule in s_c["safety_stop"]["rule"]
    assert s_r["safety_stop"] == s_c["safety_stop"] and s_c["safety_stop"]["controlled_stop_rows"] > 0
    assert s_c["safety_stop"]["t_s"] > 2.9  # in the contact, not at the start
    assert_same_but_cycle_us(a, b)


def test_a_refusal_of_the_client_kuka_on_the_compiled_facility_is_the_readable_one(monkeypatch, tmp_path):
    """The client KUKA's IK and speed check run compiled at its send cycles (client_command_into): with its
    joint speed limits cut to 1/2000 (about 0.1-0.2 deg/s) the push's client motion needs more, and the
    compiled cycle's stop (its SafetyStop, message, time and controlled stop) is the readable one."""
    import dataclasses

    import facility.client_robot.rig as client_rig
    from facility.kuka_ik.kernels import pack_kuka
    from facility.kuka_ik.rig import KukaRig

    def slow_client_kuka(*args, **kwargs):
        rig = KukaRig(*args, **kwargs)
        rig.kin.limits = dataclasses.replace(rig.kin.limits, speed_radps=rig.kin.limits.speed_radps / 2000.0)
        rig.ik.P = pack_kuka(rig.kin, rig.ik.settings)  # the compiled IK's copy of the limits
        return rig

    monkeypatch.setattr(client_rig, "KukaRig", slow_client_kuka)
    s_r, a, s_c, b = _both("contact_push_hil", tmp_path, duration_s=_PUSH_S)
    assert s_r["status"] == s_c["status"] == "safety_stop"
    stop = s_c["safety_stop"]
    assert stop["rule"] == "kuka_joint_velocity_command", stop  # (only the client KUKA's limits were cut)
    assert s_r["safety_stop"] == stop and stop["controlled_stop_rows"] > 0
    assert stop["t_s"] > 2.9  # the client moves when the probe pushes it
    assert_same_but_cycle_us(a, b)


@pytest.mark.parametrize("name, update, why", [
    ("hil_jt_tool_push", {}, "faults"),
    ("contact_push_hil", {"facility.passivity.integrator": True}, "passive integrator"),
])
def test_contact_runs_without_a_compiled_form_fall_back_and_say_why(name, update, why):
    warmup.ensure_warm("facility")
    scn = load_scenario(SCENARIO_DIR / f"{name}.yaml", update)
    scn = scn.model_copy(update={"duration_s": 0.01})  # (hil_jt_tool_push's fault acts later: not validated again)
    s = run_scenario(scn, None, handle_sigint=False)
    assert s["cycle"]["path"] == "readable" and why in s["cycle"]["why_readable"]
    with pytest.raises(ModelError, match="no compiled cycle for this run"):
        run_scenario(scn, None, handle_sigint=False, cycle="compiled")
