"""The safety supervisor: each rule stops the run at the first row that violates it
(found independently from the trace), in a controlled way, with the trace kept."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from facility.errors import ScenarioError
from facility.plants.reference import ReferencePlant
from facility.run import run_scenario
from facility.safety.config import SafetyCfg
from facility.safety.limits import model_limits
from facility.safety.supervisor import Supervisor
from facility.scenario import load_scenario
from facility.trace import read_trace, trace_columns
from helpers import SCENARIO_DIR, WXYZ, XYZ, assert_stop_trace_complete, stop_row

SIM_JT = SCENARIO_DIR / "paper_sim_jt.yaml"
SIM_FL = SCENARIO_DIR / "paper_sim_fl.yaml"
SIM_JT_FLEX = SCENARIO_DIR / "paper_sim_jt_flex.yaml"
HIL_JT = SCENARIO_DIR / "paper_hil_jt.yaml"
RAMP_S = 0.05


def _run(tmp_path, path, overrides, duration_s=3.0):
    scn = load_scenario(path, {"duration_s": duration_s, "safety.stop_ramp_s": RAMP_S, **overrides})
    out = tmp_path / "run"
    summary = run_scenario(scn, out, handle_sigint=False, keep_journal=True)  # assert_stop_trace_complete reads it
    trace, _ = read_trace(out)
    return summary, trace, out


def _cols(trace, prefix, names):
    return np.column_stack([trace[f"{prefix}_{a}"] for a in names])


def _assert_first_violation(summary, trace, excess: np.ndarray, rule: str):
    """The stop is at the first row where ``excess`` (> 0 = violated) is positive, with this rule."""
    assert summary["status"] == "safety_stop"
    assert summary["safety_stop"]["rule"] == rule
    first = int(np.flatnonzero(excess > 0)[0])
    assert stop_row(summary, trace) == first
    return first


def test_tracking_bound_stops_at_the_first_row_beyond_it_then_ramps_torque_to_zero(tmp_path):
    bound = 0.002
    summary, trace, out = _run(tmp_path, HIL_JT, {"safety.max_tracking_error_m": bound})
    err = np.linalg.norm(_cols(trace, "ee_pos", XYZ) - _cols(trace, "ref_pos", XYZ), axis=1)
    i = _assert_first_violation(summary, trace, err - bound, "tracking_position")
    assert summary["safety_stop"]["value"] == pytest.approx(err[i], rel=1e-12)
    assert summary["safety_stop"]["limit"] == bound
    assert_stop_trace_complete(summary, trace, out)
    # Controlled stop: RAMP_S of rows; the controller's torque goes linearly to zero from
    # the last applied one (row i-1: row i's command was refused, never applied) ...
    n = int(round(RAMP_S / 1e-3))
    assert summary["safety_stop"]["controlled_stop_rows"] == n
    tau = _cols(trace, "tau_cmd", range(1, 8))
    ramp = tau[i + 1:]
    expected = tau[i - 1] * (1.0 - np.arange(1, n + 1)[:, None] / n)
    np.testing.assert_allclose(ramp, expected, rtol=0, atol=1e-12)
    assert np.all(ramp[-1] == 0.0)
    # ... and the KUKA holds: its command no longer changes.
    kcmd = _cols(trace, "kuka_q_cmd", range(1, 7))
    assert np.ptp(kcmd[i + 1:], axis=0).max() < 1e-12
    assert np.ptp(kcmd[: i], axis=0).max() > 1e-5  # it was following the base before


def test_lwr_speed_limit_trips_on_the_sensed_joint_velocity(tmp_path):
    limit_deg_s = 5.0
    summary, trace, out = _run(tmp_path, SIM_JT, {"safety.lwr_speed_limit_deg_s": [limit_deg_s] * 7})
    qd = np.abs(_cols(trace, "qd", range(1, 8)))
    i = _assert_first_violation(summary, trace, qd.max(axis=1) - math.radians(limit_deg_s), "lwr_joint_velocity")
    j = int(np.argmax(qd[i]))
    assert summary["safety_stop"]["channel"] == f"qd_{j + 1}"
    assert abs(summary["safety_stop"]["limit"]) == pytest.approx(math.radians(limit_deg_s))
    assert_stop_trace_complete(summary, trace, out)


def test_commanded_torque_limit_refuses_a_runaway_controller(tmp_path):
    # FL with absurd gains: the first command after the move starts is far beyond 176 Nm.
    summary, trace, out = _run(tmp_path, SIM_FL, {"controller.kp": [1e12] * 6})
    tau = np.abs(_cols(trace, "tau_cmd", range(1, 8)))
    limit = model_limits().lwr_torque_Nm
    i = _assert_first_violation(summary, trace, (tau - limit).max(axis=1), "lwr_torque_commanded")
    # The refused command was never applied: the joints move no faster afterwards than
    # the last applied torque can make them in one step (no 1e6 Nm kick).
    qd = _cols(trace, "qd", range(1, 8))
    assert np.abs(qd[i + 1]).max() < 0.5
    assert_stop_trace_complete(summary, trace, out)


def test_facility_torque_limit_counts_gravity_compensation(tmp_path):
    # Joint 4 holds the forearm against gravity in the lab (~20 Nm, the controller asks
    # almost nothing at rest): a 15 Nm limit trips at once, on the sensor first (earlier
    # in the row) or on the commanded total, never on the controller's share alone.
    summary, trace, out = _run(tmp_path, HIL_JT, {"safety.lwr_torque_limit_Nm": [176, 176, 100, 15, 100, 38, 38]},
                               duration_s=0.5)
    assert_stop_trace_complete(summary, trace, out)
    assert summary["status"] == "safety_stop"
    # The sensor columns come before the command columns in the row: the sensed rule reports.
    assert (summary["safety_stop"]["rule"], summary["safety_stop"]["channel"]) == ("lwr_torque_sensed", "tau_sensor_4")
    assert summary["safety_stop"]["t_s"] == 0.0
    assert abs(trace["tau_joint_cmd_4"][0]) > 15.0 and abs(trace["tau_cmd_4"][0]) < 1.0


def test_position_margins_trip_at_the_start_for_joints_already_inside_them(tmp_path):
    # q0 of LWR joint 4 is 90 deg of a 120 deg range: a 31 deg margin puts it outside.
    summary, trace, out = _run(tmp_path, SIM_JT, {"safety.lwr_position_margin_deg": 31.0}, duration_s=0.2)
    assert_stop_trace_complete(summary, trace, out)
    stop = summary["safety_stop"]
    assert (stop["rule"], stop["channel"], stop["t_s"]) == ("lwr_joint_position", "q_4", 0.0)
    assert stop["limit"] == pytest.approx(model_limits().lwr_upper_rad[3] - math.radians(31), abs=1e-12)
    # KUKA A2 is at -80 deg at home, its range is [-155, 35] deg: a 76 deg margin trips.
    summary, _, _ = _run(tmp_path / "k", HIL_JT, {"safety.kuka_position_margin_deg": 76.0}, duration_s=0.2)
    stop = summary["safety_stop"]
    assert (stop["rule"], stop["channel"], stop["t_s"]) == ("kuka_joint_position", "kuka_q_2", 0.0)


def test_workspace_box_trips_when_the_flange_leaves_it(tmp_path):
    # The base drifts up a few mm during the move (the flange follows it): a box whose
    # top is 2 mm above the start is left during the move.
    scn = load_scenario(HIL_JT, {"duration_s": 0.01})
    z0 = read_flange_z0(tmp_path, scn)
    summary, trace, out = _run(tmp_path / "b", HIL_JT, {"safety.workspace_max_m": [2.6, 1.5, z0 + 0.002]})
    z = trace["kuka_flange_pos_z"]
    _assert_first_violation(summary, trace, z - (z0 + 0.002), "kuka_workspace")
    assert summary["safety_stop"]["channel"] == "kuka_flange_pos_z"
    assert_stop_trace_complete(summary, trace, out)


def read_flange_z0(tmp_path, scn) -> float:
    run_scenario(scn, tmp_path / "z0", handle_sigint=False)
    return float(read_trace(tmp_path / "z0")[0]["kuka_flange_pos_z"][0])


def test_kuka_speed_limit_trips_on_the_sensed_axis_speed(tmp_path):
    limit = 0.05  # deg/s: the KUKA follows the base at about 0.1 deg/s
    summary, trace, out = _run(tmp_path, HIL_JT, {"safety.kuka_speed_limit_deg_s": [limit] * 6})
    kqd = np.abs(_cols(trace, "kuka_qd", range(1, 7)))
    _assert_first_violation(summary, trace, kqd.max(axis=1) - math.radians(limit), "kuka_joint_velocity")
    assert_stop_trace_complete(summary, trace, out)


def test_emulation_bound_trips_when_the_lab_base_lags_the_virtual_base(tmp_path):
    # A slow KUKA interface (12 ms period, one period of delay) lags the virtual base.
    bound = 2e-5
    summary, trace, out = _run(tmp_path, HIL_JT, {"safety.max_emulation_error_m": bound,
                                                  "facility.kuka_period_cycles": 12, "facility.kuka_delay_periods": 1})
    err = np.linalg.norm(_cols(trace, "base_pos", XYZ) - _cols(trace, "lab_base_pos", XYZ), axis=1)
    _assert_first_violation(summary, trace, err - bound, "emulation_position")
    assert_stop_trace_complete(summary, trace, out)


def test_orientation_bounds_use_the_quaternion_angle(tmp_path):
    bound_deg = 0.05
    summary, trace, out = _run(tmp_path, HIL_JT, {"safety.max_tracking_error_deg": bound_deg})
    assert summary["safety_stop"]["rule"] == "tracking_orientation"
    qa, qb = _cols(trace, "ee_quat", WXYZ), _cols(trace, "ref_quat", WXYZ)
    dot = np.clip(np.abs(np.sum(qa * qb, axis=1)), 0.0, 1.0)
    angle_deg = np.rad2deg(2.0 * np.arccos(dot))  # the textbook formula, not the kernel's
    i = stop_row(summary, trace)
    tol = 1e-6  # arccos near 1 is good to ~1e-8 rad
    assert angle_deg[i] > bound_deg - tol and np.all(angle_deg[:i] < bound_deg + tol)
    assert math.degrees(summary["safety_stop"]["value"]) == pytest.approx(angle_deg[i], abs=tol)
    assert_stop_trace_complete(summary, trace, out)


# The command path (IK at each KUKA period) is a backstop: in physical runs the sensed
# rules (workspace, axis range, emulation error) trip first, so these tests narrow the
# command path's own limits to reach its real raise sites, and check the loop's answer.
def _narrow_kuka_position_limits(monkeypatch, half_width_rad):
    import facility.kuka_ik.ik as ik

    original = ik.KukaKinematics.__init__

    def narrowed(self, *args, **kwargs):
        original(self, *args, **kwargs)
        home = self.home_q
        self.limits = ik.JointLimits(self.limits.names, home - half_width_rad, home + half_width_rad,
                                     self.limits.speed_radps)

    monkeypatch.setattr(ik.KukaKinematics, "__init__", narrowed)


def test_a_kuka_command_beyond_an_axis_range_is_refused_and_stopped(tmp_path, monkeypatch):
    _narrow_kuka_position_limits(monkeypatch, 2e-4)  # the paper move turns some axis > 2e-4 rad
    summary, trace, out = _run(tmp_path, HIL_JT, {"facility.feasibility_check": False})
    stop = summary["safety_stop"]
    assert stop["rule"] == "kuka_joint_position_command" and stop["channel"].startswith("kuka_a")
    assert abs(stop["value"] - stop["limit"]) > 0 and stop["t_s"] > 1.0  # during the move
    assert_stop_trace_complete(summary, trace, out)
    # The refused command never reached the servo: up to the stop the KUKA's command stays
    # inside the band (afterwards it holds where the axis is).
    j, i = int(stop["channel"][-1]), stop_row(summary, trace)
    cmd = trace[f"kuka_q_cmd_{j}"][: i + 1]
    assert np.all(np.abs(cmd - cmd[0]) <= 2e-4 + 1e-12) and np.abs(cmd - cmd[0]).max() > 1e-4


def test_a_kuka_command_too_fast_is_refused_and_stopped(tmp_path, monkeypatch):
    from facility.kuka_ik.limits import JointLimits

    original = JointLimits.check_velocity
    monkeypatch.setattr(JointLimits, "check_velocity",
                        lambda self, a, b, dt, speed_fraction=1.0: original(self, a, b, dt, 1e-4))
    summary, trace, out = _run(tmp_path, HIL_JT, {"facility.feasibility_check": False})
    stop = summary["safety_stop"]
    assert stop["rule"] == "kuka_joint_velocity_command" and stop["value"] > stop["limit"]
    assert_stop_trace_complete(summary, trace, out)


def test_an_unreachable_flange_target_is_refused_and_stopped(tmp_path, monkeypatch):
    import pinocchio as pin

    import facility.kuka_ik.ik as ik

    original, calls = ik.KukaIK.solve, []

    def far_after_a_while(self, target, q_warm):  # from the 300th solve on, 10 m away
        calls.append(1)
        if len(calls) >= 300:
            target = pin.SE3(target.rotation, target.translation + np.array([10.0, 0, 0]))
        return original(self, target, q_warm)

    monkeypatch.setattr(ik.KukaIK, "solve", far_after_a_while)
    summary, trace, out = _run(tmp_path, HIL_JT, {"facility.feasibility_check": False})
    stop = summary["safety_stop"]
    assert stop["rule"] == "kuka_ik_unreachable" and stop["value"] > stop["limit"]
    assert stop["t_s"] == pytest.approx(299 * 4e-3)  # the 300th KUKA period (4 ms)
    assert_stop_trace_complete(summary, trace, out)
    kcmd = _cols(trace, "kuka_q_cmd", range(1, 7))
    assert np.ptp(kcmd[stop_row(summary, trace) + 1:], axis=0).max() < 1e-12  # the KUKA holds


def test_a_base_the_kuka_cannot_follow_stops_the_run(tmp_path):
    # 300 N s of initial momentum and the feasibility check off: the satellite leaves at
    # ~1 m/s; the KUKA lags it at once and the emulation bound stops the run.
    summary, trace, out = _run(tmp_path, HIL_JT, {"facility.feasibility_check": False,
                                                  "facility.initial_momentum": [300.0, 0, 0, 0, 0, 0]}, duration_s=2.0)
    err = np.linalg.norm(_cols(trace, "base_pos", XYZ) - _cols(trace, "lab_base_pos", XYZ), axis=1)
    _assert_first_violation(summary, trace, err - 0.005, "emulation_position")
    assert_stop_trace_complete(summary, trace, out)


def test_a_non_finite_controller_output_stops_the_run(tmp_path):
    # FL with gains of 1e308 and a reference that starts 5 m away: K_p e overflows and the
    # first command is NaN. The physics is still fine, so the stop ramps from the last
    # applied torque (none yet: zero).
    summary, trace, out = _run(tmp_path, SIM_FL, {"controller.kp": [1e308] * 6,
                                                  "trajectory.waypoints": [{"t_s": 0.0, "pos_offset_m": [5.0, 0, 0]}]})
    tau = _cols(trace, "tau_cmd", range(1, 8))
    i = _assert_first_violation(summary, trace, (~np.isfinite(tau)).any(axis=1).astype(float), "non_finite")
    assert summary["safety_stop"]["channel"].startswith("tau_cmd_")
    assert summary["safety_stop"]["value"] is None and summary["safety_stop"]["value_text"] in ("nan", "inf", "-inf")
    assert np.isfinite(tau[i + 1:]).all() and summary["safety_stop"]["controlled_stop_rows"] == int(RAMP_S / 1e-3)
    assert_stop_trace_complete(summary, trace, out)


def test_a_simulator_reset_during_the_stop_cuts_it_short_and_says_so(tmp_path):
    # Joint springs of 1e13 Nm/rad at 1 ms: the first loaded step blows up; the supervisor
    # stops on the sensed torque, and MuJoCo resets the state in the stop's first step.
    # No row is recorded from the reset state.
    summary, trace, out = _run(tmp_path, SIM_JT_FLEX, {"arm.stiffness_Nm_per_rad": [1e13] * 7})
    stop = summary["safety_stop"]
    assert summary["status"] == "safety_stop" and stop["controlled_stop_rows"] == 0
    assert "reset the state" in stop["controlled_stop_note"]
    assert any(w.startswith("mjWARN_BADQACC") for w in summary["mujoco_warnings"])
    assert_stop_trace_complete(summary, trace, out)


def test_a_refused_run_says_why_in_one_line_writes_nothing_and_exits_3(tmp_path):
    out = tmp_path / "refused"
    proc = subprocess.run([sys.executable, "-m", "facility.cli", "run", str(HIL_JT), "--viewer", "none", "--out", str(out),
                           "--set", "facility.initial_momentum=[30,0,0,0,0,0]"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 3, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    assert [ln for ln in proc.stdout.splitlines() if "SAFETY STOP" in ln and "kuka_feasibility" in ln]
    assert not out.exists() and not any(tmp_path.iterdir())  # nothing written


def test_a_safety_stop_exits_3_from_the_cli(tmp_path):
    out = tmp_path / "stop"
    proc = subprocess.run([sys.executable, "-m", "facility.cli", "run", str(SIM_JT), "--viewer", "none", "--out", str(out),
                           "--set", "duration_s=2", "--set", "safety.max_tracking_error_m=0.00005"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 3, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["safety_stop"]["rule"] == "tracking_position"
    assert summary["safety"]["limits"]["max_tracking_error_m"] == 0.00005


@pytest.mark.parametrize("field, value, words", [
    ("lwr_torque_limit_Nm", [177, 176, 100, 100, 100, 38, 38], "joint 1: 177 Nm is looser than the model's limit 176 Nm"),
    ("lwr_speed_limit_deg_s", [110, 110, 128, 128, 204, 184, 200], "joint 7: 200 deg/s is looser"),
    ("kuka_speed_limit_deg_s", [156, 156, 156, 330, 331, 615], "joint 5: 331 deg/s is looser"),
    ("workspace_max_m", [2.7, 1.5, 2.4], "outside the cell's box"),
    ("lwr_position_margin_deg", -1.0, "greater than or equal to 0"),
    ("torque_sensor_plausibility_Nm", [17.6, 17.6, 10, 10, 10, 3.8, 4.0], "joint 7: 4 Nm is looser"),
    ("max_emulation_error_m", 0.006, "less than or equal to 0.005"),
    ("max_emulation_error_deg", 180, "less than or equal to 0.5"),
])
def test_limits_can_be_tightened_but_never_loosened(tmp_path, field, value, words):
    text = SIM_JT.read_text() + f"\nsafety:\n  {field}: {json.dumps(value)}\n"
    path = tmp_path / "loose.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    line = len(text.rstrip("\n").splitlines())
    assert str(err.value).startswith(f"{path}:{line}: safety.{field}: ")
    assert words in str(err.value)


def test_equal_to_the_model_is_allowed():
    lim = model_limits()
    cfg = SafetyCfg(lwr_torque_limit_Nm=tuple(lim.lwr_torque_Nm), kuka_speed_limit_deg_s=(156, 156, 156, 330, 330, 615))
    assert cfg.lwr_torque_limit_Nm == (176, 176, 100, 100, 100, 38, 38)


# ---------------------------------------------------------------- unit level
@pytest.fixture(scope="module")
def flexible_reference():
    from facility.build import servicer_params

    scn = load_scenario(SIM_JT_FLEX)
    sat, mount, joints = servicer_params(scn)
    plant = ReferencePlant(sat, mount, joints, np.deg2rad(scn.arm.q0_deg))
    columns = trace_columns(True, plant.extra_channels())
    return plant, columns


def _valid_row(columns):
    row = np.zeros(len(columns))
    for q in ("ee_quat_w", "ref_quat_w", "base_quat_w"):
        row[columns.index(q)] = 1.0
    return row


def test_mujoco_warnings_stop_and_a_reset_state_is_not_ramped(flexible_reference):
    plant, columns = flexible_reference
    sup = Supervisor(SafetyCfg(), plant, columns)
    row = _valid_row(columns)
    assert sup.check(row) == -1
    w = int(mujoco.mjtWarning.mjWARN_BADQACC)
    plant.data.warning[w].number = 1  # the supervisor holds a live view of the counters
    try:
        v = sup.violation(sup.check(row), 1.5)
    finally:
        plant.data.warning[w].number = 0
    assert (v.rule, v.channel, v.rampable) == ("mujoco_warning", "mjWARN_BADQACC", False)
    assert sup.check(row) == -1


def test_non_finite_values_anywhere_stop(flexible_reference):
    plant, columns = flexible_reference
    sup = Supervisor(SafetyCfg(), plant, columns)
    for name, value in (("cycle_us", math.nan), ("err_ori_y", math.inf), ("q_3", -math.inf)):
        row = _valid_row(columns)
        row[columns.index(name)] = value
        v = sup.violation(sup.check(row), 0.0)
        assert (v.rule, v.channel) == ("non_finite", name)
        assert v.rampable == (name != "q_3")  # a non-finite joint state cannot be driven to a stop


def test_torque_sensor_plausibility_compares_the_sensor_with_the_spring(flexible_reference):
    plant, columns = flexible_reference
    sup = Supervisor(SafetyCfg(), plant, columns)
    K = plant.lwr.K
    row = _valid_row(columns)
    row[columns.index("q_5")], row[columns.index("theta_5")] = 0.3, 0.3 + 3e-3
    row[columns.index("tau_sensor_5")] = K[4] * 3e-3  # consistent: 15 Nm with K = 5000
    assert sup.check(row) == -1
    row[columns.index("tau_sensor_5")] = 0.0  # a dead channel while the spring carries 15 Nm
    v = sup.violation(sup.check(row), 0.0)
    assert (v.rule, v.channel) == ("torque_sensor_plausibility", "tau_sensor_5")
    assert v.value == pytest.approx(K[4] * 3e-3) and v.limit == pytest.approx(10.0)


def test_a_cycle_that_fails_on_a_reset_state_is_a_safety_stop_not_a_fault(tmp_path, monkeypatch):
    # MuJoCo resets the state in a step, and the next cycle's controller fails on it
    # before the row can be checked: still the mujoco_warning rule, with no controlled stop.
    from controllers.jacobian_transpose import JacobianTransposeController

    calls = {"n": 0}
    original = JacobianTransposeController.__call__

    def failing_after_500(self, state, ref):
        calls["n"] += 1
        if calls["n"] > 500:
            raise ValueError("matrix is not positive definite")
        return original(self, state, ref)

    monkeypatch.setattr(JacobianTransposeController, "__call__", failing_after_500)
    monkeypatch.setattr(ReferencePlant, "instability",
                        lambda self: "MuJoCo found non-finite or huge accelerations (at DOF 3) and reset the state"
                        if calls["n"] > 500 else None)
    summary, trace, _ = _run(tmp_path, SIM_JT, {}, duration_s=1.0)
    stop = summary["safety_stop"]
    assert summary["status"] == "safety_stop" and stop["rule"] == "mujoco_warning"
    assert "reset the state" in stop["message"] and "ValueError" in stop["message"]
    assert len(trace["t_s"]) == summary["steps"] == 500 and stop["controlled_stop_rows"] == 0


def test_plausibility_stop_message_says_what_the_sensor_read_and_what_the_model_expected(flexible_reference):
    """A dead channel reads 0 while the spring carries 15 Nm: the message gives the reading
    (0 Nm), the spring model's torque (15 Nm) and the mismatch against the bound, so it does
    not read as if the sensor had shown 15 Nm."""
    plant, columns = flexible_reference
    sup = Supervisor(SafetyCfg(), plant, columns)
    K = plant.lwr.K
    row = _valid_row(columns)
    row[columns.index("q_5")], row[columns.index("theta_5")] = 0.3, 0.3 - 2e-3  # spring: -10 Nm at K = 5000
    row[columns.index("tau_sensor_5")] = 4.0  # the sensor says +4 Nm: 14 Nm off
    v = sup.violation(sup.check(row), 2.5)
    expected = K[4] * -2e-3
    assert v.value == pytest.approx(4.0 - expected)
    assert v.message == (f"torque_sensor_plausibility: tau_sensor_5 read 4 Nm, the joint spring K_m (theta - q) "
                         f"says {expected:.4g} Nm: they differ by {4.0 - expected:.4g} Nm, beyond the bound 10 Nm "
                         f"at t=2.500 s")
