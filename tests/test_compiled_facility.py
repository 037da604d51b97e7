"""The facility plant's compiled cycle (facility/compiled/facility.py, issue 15) against the readable stages.

* Every free-motion facility scenario without faults gives the readable stages' trace,
  bit for bit (every column but cycle_us, the wall time): paper_hil_jt, paper_hil_fl and
  variants that take the other branches (rigid joints, a tumbling start with momentum,
  a command delay, no interpolation, no gravity compensation).
* A safety stop (a row rule, and the KUKA's own SafetyStop from the IK path) with its
  controlled stop is the readable one.
* Runs with a stage that has no compiled form fall back to the readable stages and say why.
* The Pinocchio results the cycle holds as views (data.com[0], the gravity Motion) are
  rewritten in place, so the views are the current values.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import SCENARIO_DIR, assert_same_but_cycle_us, cycle_trace

import facility.compiled.warmup as warmup
from facility.errors import ModelError
from facility.run import run_scenario
from facility.scenario import load_scenario


def _both(name, tmp_path, **update):
    s_r, a = cycle_trace(name, "readable", tmp_path, **update)
    s_c, b = cycle_trace(name, "compiled", tmp_path, **update)
    assert s_r["cycle"] == {"path": "readable", "why_readable": "asked for the readable stages"}
    assert s_c["cycle"] == {"path": "compiled"}
    return s_r, a, s_c, b


# The move starts at t = 1 s: 2.5 s covers the rest phase and 1.5 s of motion.
@pytest.mark.parametrize("name", ["paper_hil_jt", "paper_hil_fl"])
def test_paper_facility_runs_give_the_readable_trace_bit_for_bit(name, tmp_path):
    s_r, a, s_c, b = _both(name, tmp_path, duration_s=2.5)
    assert s_r["status"] == s_c["status"] == "ok"
    assert max(np.ptp(a[f"ee_pos_{x}"]) for x in "xyz") > 1e-3  # the arm moved (the move starts at 1 s)
    assert np.ptp(a["kuka_q_cmd_1"]) > 0.0  # the KUKA followed
    assert np.ptp(a["base_pos_x"]) > 0.0 and np.any(a["tau_joint_cmd_2"] != a["tau_cmd_2"])  # base floats, gravity comp.
    assert_same_but_cycle_us(a, b)


@pytest.mark.parametrize("update", [
    {"arm.joints": "rigid", "arm.friction.model": "mujoco_frictionloss"},  # saturation instead of the torque loop
    {"arm.joints": "rigid"},  # Stribeck friction on the links: its rows of M^-1 from mj_solveM
    {"facility.initial_momentum": [0.01, 0.0, 0.02, 0.0, 0.01, 0.005], "facility.kuka_delay_periods": 1},  # h != 0
    {"facility.kuka_interpolate": False, "facility.kuka_period_cycles": 3},
], ids=["rigid", "rigid_stribeck", "momentum_delay", "hold_period3"])
def test_facility_variants_give_the_readable_trace_bit_for_bit(update, tmp_path):
    s_r, a, s_c, b = _both("paper_hil_jt", tmp_path, duration_s=1.5, **update)
    assert s_r["status"] == s_c["status"] == "ok"
    assert_same_but_cycle_us(a, b)


def test_a_row_rule_stop_on_the_compiled_facility_is_the_readable_one(tmp_path):
    # Without gravity compensation the arm falls: a joint-speed rule stops it, and the controlled stop
    # (the readable stages, from the compiled cycle's state) ramps the torque down over 100 rows.
    s_r, a, s_c, b = _both("paper_hil_fl", tmp_path, duration_s=1.0, **{"facility.gravity_compensation": False})
    assert s_r["status"] == s_c["status"] == "safety_stop"
    assert s_r["safety_stop"] == s_c["safety_stop"]
    assert s_c["safety_stop"]["controlled_stop_rows"] > 0
    assert_same_but_cycle_us(a, b)


def test_a_kuka_ik_stop_on_the_compiled_facility_is_the_readable_one(monkeypatch, tmp_path):
    # The KUKA's commanded-speed check (KukaRig.solve_command, a Python call on both cycles) at a
    # limit of 0.05 deg/s, with a slowly turning start: the first send cycle refuses the command.
    import facility.kuka_ik.ik as ik

    monkeypatch.setattr(ik, "KUKA_SPEED_LIMITS_DEG_S", (0.05,) * 6)
    upd = {"duration_s": 1.0, "facility.feasibility_check": False, "facility.initial_momentum": [0, 0, 0, 0, 0, 0.5]}
    s_r, a, s_c, b = _both("paper_hil_jt", tmp_path, **upd)
    assert s_r["status"] == s_c["status"] == "safety_stop"
    assert s_c["safety_stop"]["rule"] == "kuka_joint_velocity_command"
    assert s_r["safety_stop"] == s_c["safety_stop"] and s_c["safety_stop"]["controlled_stop_rows"] > 0
    assert_same_but_cycle_us(a, b)


@pytest.mark.parametrize("name, update, why", [
    ("hil_jt_sensor_faults", {}, "faults"),
    ("contact_push_hil", {"faults": [{"type": "torque_sensor_noise", "std_Nm": 0.05}]}, "faults"),
    ("paper_hil_jt", {"facility.base_integrator": "acceleration"}, "acceleration form"),
])
def test_facility_runs_without_a_compiled_form_fall_back_and_say_why(name, update, why):
    warmup.ensure_warm("facility")
    scn = load_scenario(SCENARIO_DIR / f"{name}.yaml", {"duration_s": 0.01, **update})
    s = run_scenario(scn, None, handle_sigint=False)
    assert s["cycle"]["path"] == "readable" and why in s["cycle"]["why_readable"]
    with pytest.raises(ModelError, match="no compiled cycle for this run"):
        run_scenario(scn, None, handle_sigint=False, cycle="compiled")


def test_a_patched_facility_stage_keeps_the_run_readable(monkeypatch):
    from facility.kuka_ik.rig import KukaRig

    warmup.ensure_warm("facility")
    original = KukaRig.solve_command
    monkeypatch.setattr(KukaRig, "solve_command", lambda *a: original(*a))
    s = run_scenario(load_scenario(SCENARIO_DIR / "paper_hil_jt.yaml", {"duration_s": 0.01}), None,
                     handle_sigint=False)
    assert s["cycle"]["path"] == "readable" and "solve_command is not its own" in s["cycle"]["why_readable"]


def test_a_live_viewer_keeps_the_facility_readable():
    from facility.compiled.select import compiled_cycle

    assert compiled_cycle("auto", None, None, None, None, viewer_mode="spawn")[0] is None


def test_pinocchio_rewrites_the_views_the_facility_cycle_holds():
    from facility.build import build

    plant = build(load_scenario(SCENARIO_DIR / "paper_hil_jt.yaml")).plant
    im, idata = plant.integrator.model, plant.integrator.data
    q = pin.neutral(im)
    pin.computeCentroidalMap(im, idata, q)
    com0 = idata.com[0]
    before = com0.copy()
    q[7:] = np.linspace(0.2, 0.8, 7)
    pin.computeCentroidalMap(im, idata, q)
    assert np.all(com0 != before)  # the view moved with the joints, to the COM at the new joints:
    assert np.allclose(com0, pin.centerOfMass(im, im.createData(), q), rtol=0.0, atol=1e-15)
    # GravityCompensation sets the model's own gravity Motion in place: compare a fresh model per attitude
    gc = plant.gravity
    qa = np.linspace(-0.5, 0.5, 7)
    for ang in (0.0, 0.7):
        R = pin.utils.rpyToMatrix(ang, 0.3, 0.0)
        m2 = pin.Model(gc.model)
        m2.gravity.linear = R.T @ np.array([0.0, 0.0, -9.81])
        assert np.array_equal(gc(qa, R), pin.computeGeneralizedGravity(m2, m2.createData(), qa))


def test_after_a_compiled_run_the_readable_objects_hold_its_end_state():
    # The compiled cycle keeps its state in its workspace; at the end it hands it back, so what reads
    # the plant after a run (a summary, the orbit truth) sees the same as after the readable loop.
    from facility.build import build
    from facility.compiled import run_compiled_loop
    from facility.compiled.select import compiled_cycle
    from facility.rt_loop import run_loop
    from facility.rt_loop.clock import AsFastAsPossible
    from facility.safety.supervisor import Supervisor
    from facility.trace import TraceRecorder, trace_columns

    warmup.ensure_warm("facility")
    ends = []
    for compiled in (False, True):
        scn = load_scenario(SCENARIO_DIR / "paper_hil_jt.yaml", {"duration_s": 0.05})
        setup = build(scn)
        plant = setup.plant
        cols = trace_columns(True, plant.extra_channels())
        sv = Supervisor(scn.safety, plant, cols)
        rec = TraceRecorder(cols, None)
        if compiled:
            cyc, why = compiled_cycle("compiled", plant, setup.controller, setup.trajectory, sv)
            res = run_compiled_loop(cyc, 50, scn.dt_s, rec, AsFastAsPossible())
        else:
            res = run_loop(plant, setup.controller, setup.trajectory, 50, scn.dt_s, rec, AsFastAsPossible(),
                           supervisor=sv)
        st = plant.integrator.state
        # (the sensors, plant.meas and kuka.q, hold the compiled pass's reading after the last step: the
        # next cycle's, one step later than the readable loop's last reading)
        ends.append([st.base_pos_m.copy(), st.base_quat_wxyz.copy(), plant.integrator._vb.copy(),
                     plant.kuka._integral.copy(), plant.kuka.q_cmd.copy(), plant.kuka.cmd._last.copy(),
                     setup.controller.out.tau_Nm.copy(), np.array([plant.integrator._k]), plant.data.qpos.copy()])
        assert res.status == "ok" and res.path == ("compiled" if compiled else "readable")
    for a, b in zip(*ends):
        assert np.array_equal(a, b)
    assert ends[0][7][0] == 50 and np.any(ends[0][0] != 0.0)


def test_gravity_in_the_base_frame_is_numpys_and_gives_pinocchios_torques():
    """rotate_t_into (GravityCompensation and the compiled sensing pass) is numpy's R^T g bit for bit
    with lab gravity (0, 0, g_z), and to rounding for any g; the torques are Pinocchio's with the
    model's gravity set to R^T g by numpy."""
    from facility.gravity_comp import GravityCompensation
    from facility.kernels import rotate_t_into
    from facility.models import pinocchio_lwr

    gc = GravityCompensation(pinocchio_lwr())
    ref_model = pinocchio_lwr()
    ref_data = ref_model.createData()
    rng = np.random.default_rng(7)
    out = np.zeros(3)
    for _ in range(200):
        R = pin.SE3.Random().rotation.copy()
        rotate_t_into(R, gc.g_lab, out)
        assert np.array_equal(out, R.T @ gc.g_lab)
        g_any = rng.normal(size=3)
        rotate_t_into(R, g_any, out)
        np.testing.assert_allclose(out, R.T @ g_any, rtol=0, atol=1e-15 * np.abs(g_any).max() * 3)
        q = rng.uniform(-2.0, 2.0, 7)
        ref_model.gravity.linear = R.T @ gc.g_lab
        assert np.array_equal(gc(q, R), pin.computeGeneralizedGravity(ref_model, ref_data, q))


def test_the_tool_frame_kernels_are_pinocchios_own_calls_bit_for_bit():
    """law_into reads the tool's placement, LOCAL_WORLD_ALIGNED Jacobian and classical acceleration from
    Pinocchio's Data after computeAllTerms instead of calling updateFramePlacement, getFrameJacobian and
    forwardKinematics + getFrameClassicalAcceleration: on random states and random tool placements they are
    Pinocchio's numbers bit for bit (Eigen's summation order of this build), and the Data views they read by
    address are Pinocchio's memory, rewritten in place by the next computeAllTerms."""
    from facility.build import build
    from facility.compiled.pin_frame import check_against_pinocchio

    fm = build(load_scenario(SCENARIO_DIR / "paper_hil_jt.yaml")).model
    assert check_against_pinocchio(fm.model, fm.ee_frame_id, trials=200, seed=3) is None
    pm, pd = fm.model, fm.data
    jid = pm.frames[fm.ee_frame_id].parentJoint
    views = (pd.J, pd.oMi[jid].rotation, pd.a[jid].linear)
    addresses = [v.ctypes.data for v in views]
    before = [v.copy() for v in views]
    q = pin.neutral(pm)
    q[7:] = np.linspace(0.3, 0.9, 7)
    pin.computeAllTerms(pm, pd, q, np.linspace(-0.2, 0.3, pm.nv))
    assert all(not np.array_equal(v, b) for v, b in zip(views, before))  # the same memory, new values
    assert [v.ctypes.data for v in (pd.J, pd.oMi[jid].rotation, pd.a[jid].linear)] == addresses


def test_a_tool_frame_off_the_chains_last_joint_keeps_the_facility_readable():
    # law_into's frame Jacobian takes every column of data.J: a tool on an inner joint (whose Jacobian has
    # zero columns past it) is not its case, so the run says why and runs the readable stages.
    from facility.build import build
    from facility.compiled.facility import facility_cycle
    from facility.safety.supervisor import Supervisor
    from facility.trace import trace_columns

    scn = load_scenario(SCENARIO_DIR / "paper_hil_jt.yaml")
    setup = build(scn)
    plant, fm = setup.plant, setup.model
    sv = Supervisor(scn.safety, plant, trace_columns(True, plant.extra_channels()))
    assert not isinstance(facility_cycle(plant, setup.controller, setup.trajectory, sv), str)
    inner = next(i for i, f in enumerate(fm.model.frames) if 0 < f.parentJoint < fm.model.njoints - 1)
    fm.ee_frame_id = inner
    why = facility_cycle(plant, setup.controller, setup.trajectory, sv)
    assert isinstance(why, str) and "last joint of a chain" in why
