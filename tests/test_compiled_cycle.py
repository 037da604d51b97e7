"""The compiled cycle (facility/compiled, issue 15) against the readable stages it replaces.

* MuJoCo's mj_step called from numba through its C function pointer is the same
  computation as the bindings' mujoco.mj_step: a compiled loop of steps leaves
  bit-identical states, and MjData's buffers (which the compiled cycle reads and writes
  as views) stay put across mj_step and mj_resetData; so do Pinocchio's Data.M / nle.
* Every scenario with a compiled form gives the readable stages' trace, bit for bit
  (every column but cycle_us, the wall time), including a safety stop and its
  controlled stop; the others fall back to the readable stages and the summary says why.
"""

from __future__ import annotations

import numpy as np
import mujoco
import pinocchio as pin
import pytest
from helpers import SCENARIO_DIR, assert_same_but_cycle_us, cycle_trace
from numba import njit

import facility.compiled.warmup as warmup
from facility.compiled.cfunc import call_void
from facility.compiled.mjc import mj_step_fn
from facility.errors import ModelError
from facility.run import run_scenario
from facility.scenario import load_scenario


@njit(cache=True)
def _steps(fn, m_addr, d_addr, n):
    for _ in range(n):
        fn(m_addr, d_addr)


def _scene(name: str):
    from facility.build import build

    return build(load_scenario(SCENARIO_DIR / f"{name}.yaml")).plant


@pytest.mark.parametrize("name", ["paper_sim_jt", "paper_hil_jt"])  # the orbit's RK4 scene, the lab's implicitfast
def test_mj_step_through_its_c_pointer_is_bit_identical_to_the_bindings(name):
    plant = _scene(name)
    m = plant.model
    rng = np.random.default_rng(3)
    a, b = mujoco.MjData(m), mujoco.MjData(m)
    for d in (a, b):
        d.qpos[:] = plant.data.qpos
    a.qvel[:] = b.qvel[:] = rng.normal(0.0, 0.05, m.nv)
    a.ctrl[:] = b.ctrl[:] = rng.uniform(-1.0, 1.0, m.nu)
    qpos_ptr = a.qpos.ctypes.data
    _steps(mj_step_fn(), m._address, a._address, 200)
    for _ in range(200):
        mujoco.mj_step(m, b)
    assert a.time == b.time == pytest.approx(200 * m.opt.timestep)
    for field in ("qpos", "qvel", "qacc", "act", "sensordata", "xpos", "xmat"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert np.any(a.qpos != plant.data.qpos)  # it moved
    mujoco.mj_resetData(m, a)
    assert a.qpos.ctypes.data == qpos_ptr  # the views the compiled cycle holds stay valid


def test_pinocchio_writes_its_mass_matrix_and_bias_in_place():
    from facility.build import build

    setup = build(load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml"))
    fm = setup.controller.model
    M, nle = fm.data.M, fm.data.nle
    v = np.random.default_rng(1).normal(size=fm.model.nv)
    pin.computeAllTerms(fm.model, fm.data, fm.q, v)
    assert M.ctypes.data == fm.data.M.ctypes.data and nle.ctypes.data == fm.data.nle.ctypes.data
    assert np.array_equal(M, fm.data.M) and np.any(nle != 0.0)



@pytest.mark.parametrize("offset", [False, True])
def test_the_pass_places_the_tool_frame_and_its_jacobian_as_pinocchio_does(offset):
    """reference_pass._frame_terms against pin.updateFramePlacement and getFrameJacobian(LOCAL_WORLD_ALIGNED),
    bit for bit, on random configurations; with ``offset`` on a frame placed off its joint (rotated and
    translated: the scenarios' tool frame is the flange, placed at the identity), and on a frame of the
    arm's first joint (joint 2), whose Jacobian has columns outside its support (zero)."""
    from facility.build import build
    from facility.compiled import reference_pass as RP

    fm = build(load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml")).controller.model
    pm = fm.model.copy()
    fids = [fm.ee_frame_id]
    if offset:
        rng = np.random.default_rng(7)
        for joint in (pm.frames[fm.ee_frame_id].parentJoint, 2):
            placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(0.0, 0.2, 3))
            fids.append(pm.addFrame(pin.Frame(f"probe{joint}", joint, 0, placement, pin.FrameType.OP_FRAME)))
    pd = pm.createData()
    rng = np.random.default_rng(11)
    for fid in fids:
        fx, px = np.zeros(RP.X_SIZE, dtype=np.int64), np.zeros(RP.PX_SIZE)
        RP.bind_tables(fx, px, pm, pd, fid, np.zeros(4), np.zeros(4, dtype=np.int64))
        assert fx[RP.X_SUPPORT:RP.X_SUPPORT + RP.NV].sum() == (RP.NV if fid != fids[-1] or not offset else 6 + 1)  # joint 2: the arm's first
        for _ in range(50):
            q, v = pin.integrate(pm, pin.neutral(pm), rng.normal(size=pm.nv)), rng.normal(size=pm.nv)
            pin.computeAllTerms(pm, pd, q, v)
            RP._frame_terms(fx, px)
            oMf = pd.oMf[fid].copy()  # what the pass wrote into Data
            H = pin.updateFramePlacement(pm, pd, fid).homogeneous
            J = pin.getFrameJacobian(pm, pd, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            assert np.array_equal(px[RP.PX_H:RP.PX_H + 16].reshape(4, 4), H)
            assert np.array_equal(oMf.homogeneous, H)
            assert np.array_equal(px[RP.PX_J:RP.PX_J + 6 * RP.NV].reshape(6, RP.NV), J)

# The move starts at t = 1 s: 2.5 s covers the rest phase and 1.5 s of motion (~5 mm).
@pytest.mark.parametrize("name", ["paper_sim_jt", "paper_sim_fl", "paper_sim_jt_flex", "paper_sim_fl_flex"])
def test_compiled_cycle_gives_the_readable_trace_bit_for_bit(name, tmp_path):
    s_r, a = cycle_trace(name, "readable", tmp_path, duration_s=2.5)
    s_c, b = cycle_trace(name, "compiled", tmp_path, duration_s=2.5)
    assert s_r["cycle"] == {"path": "readable", "why_readable": "asked for the readable stages"}
    assert s_c["cycle"] == {"path": "compiled"}
    assert s_r["status"] == s_c["status"] == "ok"
    assert np.ptp(a["ee_pos_x"]) > 2e-3 and np.any(a["err_pos_x"] != 0.0)  # the move did start
    assert_same_but_cycle_us(a, b)


# The facility's arm on the orbit's plant (what the truth of paper_hil_jt runs): its Stribeck friction (coulomb from
# paper_hil_jt.yaml), rigid joints (M^-1 rows by mj_solveM) and flexible ones (the rotors' diagonal of M).
_STRIBECK = {"arm.friction.model": "stribeck", "arm.friction.coulomb_Nm": [0.55, 0.87, 0.64, 1.28, 0.84, 0.30, 0.56],
             "arm.friction.viscous_Nms_per_rad": [1.0, 1.0, 0.5, 0.5, 0.3, 0.1, 0.1]}


@pytest.mark.parametrize("joints", ["rigid", "flexible"])
def test_compiled_cycle_with_stribeck_friction_gives_the_readable_trace_bit_for_bit(joints, tmp_path):
    upd = {"duration_s": 2.5, "arm.joints": joints, **_STRIBECK}
    s_r, a = cycle_trace("paper_sim_jt", "readable", tmp_path, **upd)
    s_c, b = cycle_trace("paper_sim_jt", "compiled", tmp_path, **upd)
    assert s_c["cycle"] == {"path": "compiled"} and s_r["status"] == s_c["status"] == "ok"
    assert np.ptp(a["ee_pos_x"]) > 1e-3  # the move started (friction holds it back: 1.3 mm by 2.5 s, rigid)
    assert_same_but_cycle_us(a, b)
    # the friction acted: without it the same run's joints move differently
    s_0, z = cycle_trace("paper_sim_jt", "compiled", tmp_path / "nofric", duration_s=2.5, **{"arm.joints": joints})
    assert not np.array_equal(a["tau_cmd_1"], z["tau_cmd_1"])


def test_a_safety_stop_on_the_compiled_cycle_is_the_readable_one(tmp_path):
    # 0.1 mm of tracking error stops the move (it reaches 0.26 mm by 2.5 s); the controlled stop then runs the readable stages.
    upd = {"duration_s": 2.5, "safety.max_tracking_error_m": 1e-4}
    s_r, a = cycle_trace("paper_sim_jt", "readable", tmp_path, **upd)
    s_c, b = cycle_trace("paper_sim_jt", "compiled", tmp_path, **upd)
    assert s_r["status"] == s_c["status"] == "safety_stop"
    assert s_c["cycle"]["path"] == "compiled"
    assert s_r["safety_stop"] == s_c["safety_stop"]
    assert s_c["safety_stop"]["rule"] == "tracking_position" and s_c["safety_stop"]["controlled_stop_rows"] > 0
    assert_same_but_cycle_us(a, b)


def test_runs_without_a_compiled_form_fall_back_and_say_why(tmp_path):
    scn = load_scenario(SCENARIO_DIR / "hil_jt_sensor_faults.yaml", {"duration_s": 0.01})  # the facility's: test_compiled_facility.py
    s = run_scenario(scn, None, handle_sigint=False)
    assert s["cycle"]["path"] == "readable" and "faults" in s["cycle"]["why_readable"]
    with pytest.raises(ModelError, match="no compiled cycle for this run"):
        run_scenario(scn, None, handle_sigint=False, cycle="compiled")
    scn = load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml", {"duration_s": 0.01})
    warmup.ensure_warm()
    s = run_scenario(scn, None, handle_sigint=False, viewer_mode="none")
    assert s["cycle"] == {"path": "compiled"}


def test_a_patched_stage_keeps_the_run_readable(monkeypatch):
    from controllers.jacobian_transpose import JacobianTransposeController

    original = JacobianTransposeController.torque
    monkeypatch.setattr(JacobianTransposeController, "torque", lambda *a: original(*a))
    s = run_scenario(load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml", {"duration_s": 0.01}), None,
                     handle_sigint=False)
    assert s["cycle"]["path"] == "readable" and "torque is not its own" in s["cycle"]["why_readable"]


def test_a_patched_friction_keeps_the_run_readable(monkeypatch):
    from facility.friction import StribeckFriction

    original = StribeckFriction.apply
    monkeypatch.setattr(StribeckFriction, "apply", lambda *a: original(*a))
    s = run_scenario(load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml", {"duration_s": 0.01, **_STRIBECK}), None,
                     handle_sigint=False)
    assert s["cycle"]["path"] == "readable" and "Stribeck friction's apply" in s["cycle"]["why_readable"]


def test_first_run_on_a_cold_cache_is_readable_and_compiles_in_the_background(monkeypatch):
    spawned = []
    monkeypatch.setattr(warmup, "_STATE", {"warmed": False})
    monkeypatch.setattr(warmup, "_cache_missing", lambda *contact: True)
    monkeypatch.setattr(warmup, "_compile_in_background", lambda *contact: spawned.append(1))
    scn = load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml", {"duration_s": 0.01})
    s = run_scenario(scn, None, handle_sigint=False)
    assert s["cycle"]["path"] == "readable" and "background" in s["cycle"]["why_readable"] and spawned == [1]
    s = run_scenario(scn, None, handle_sigint=False, cycle="compiled")  # asked for: compiled in the foreground
    assert s["cycle"] == {"path": "compiled"} and warmup.warmed()


# ------------------------------------------------------------------ the contact stages (facility.compiled.contact)
# Each case runs through the stage it exercises: contact_push_sim's probe touches the plate at 2.67 s (3.2 s: 530
# rows in contact), bounce_1d_sim's client meets the bumper at ~0.2 s, capture_tumbling_sim's gripper closes at
# 6.47 s, and the tool alone (hil_jt_tool_push on the orbit's plant, without its fault, which has no compiled form,
# with its Stribeck friction) carries its 7 truth columns.
_CONTACT_CASES = {
    "contact_push": ("contact_push_sim", {"duration_s": 3.2}),
    "contact_push_flex_fl": ("contact_push_sim", {"duration_s": 3.2, "arm.joints": "flexible",
                                                  "controller.type": "feedback_linearization"}),
    "bounce": ("bounce_1d_sim", {"duration_s": 1.0}),
    # with the hold at capture (controllers/capture_hold.py, on by default with a gripper): 130 rows held after 6.47 s
    "capture": ("capture_tumbling_sim", {"duration_s": 6.6}),
    "capture_no_hold": ("capture_tumbling_sim", {"duration_s": 6.6, "trajectory.hold_at_capture": False}),
    # the facility's arm on the orbit's plant, as the truth of contact_push_hil runs it: flexible joints, Stribeck
    "contact_push_flex_stribeck": ("contact_push_sim", {"duration_s": 3.2, "arm.joints": "flexible", **_STRIBECK}),
    "tool_only": ("hil_jt_tool_push", {"duration_s": 2.5, "plant": "reference", "faults": []}),  # its own Stribeck
}


@pytest.mark.parametrize("case", list(_CONTACT_CASES))
def test_contact_stages_on_the_compiled_cycle_give_the_readable_trace_bit_for_bit(case, tmp_path):
    name, upd = _CONTACT_CASES[case]
    s_r, a = cycle_trace(name, "readable", tmp_path, **upd)
    s_c, b = cycle_trace(name, "compiled", tmp_path, **upd)
    assert s_c["cycle"] == {"path": "compiled"} and s_r["status"] == s_c["status"] == "ok"
    assert_same_but_cycle_us(a, b)
    # the stage did act within the run, so the comparison covers it
    if case.startswith("contact_push"):
        assert a["in_contact"].sum() > 100 and np.abs(a["contact_fx"]).max() > 1.0
    elif case == "bounce":
        assert np.abs(a["bumper_fx"]).max() > 10.0 and a["client_linvel_x"][-1] > 0.0  # pushed back: it bounced
    elif case.startswith("capture"):
        assert a["gripper_closed"][-1] == 1.0 and a["gripper_closed"][0] == 0.0
        if case == "capture":
            _assert_held_in_the_satellite_frame(a)
    else:
        assert "contact_fx" in a and "client_pos_x" not in a
    for key in ("contact", "energy"):  # what the summary reads back from the readable objects (impulse, capture)
        assert s_r.get(key) == s_c.get(key), key


def _quat_matrix(w, x, y, z):
    """Rotation matrices (n, 3, 3) of unit quaternions (wxyz columns), written out (independent of the code's)."""
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                     np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                     np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


def _assert_held_in_the_satellite_frame(a: dict) -> None:
    """From the closing row on, the reference is one fixed pose in the satellite's frame (the hold, capture_hold.py),
    the tool's own pose at the latching row (zero position error there), while it moved inertially before."""
    k = int(np.argmax(a["gripper_closed"] == 1.0))
    R_b = _quat_matrix(*(a[f"base_quat_{c}"] for c in "wxyz"))
    p_b = np.stack([a[f"base_pos_{c}"] for c in "xyz"], -1)
    p_r = np.stack([a[f"ref_pos_{c}"] for c in "xyz"], -1)
    p_e = np.stack([a[f"ee_pos_{c}"] for c in "xyz"], -1)
    rel = np.einsum("nji,nj->ni", R_b, p_r - p_b)  # R_b^T (p_ref - p_base)
    assert np.abs(rel[k:] - rel[k]).max() < 1e-9  # held in the satellite frame
    assert np.abs(rel[k - 100:k] - rel[k]).max() > 1e-4  # and not before: it followed the handle
    assert np.abs(p_r[k] - p_e[k]).max() < 1e-12  # latched at the tool's measured pose


def test_the_compiled_held_frame_is_pinocchios_quaternion_matrix_bit_for_bit():
    from controllers.free_floating import quat_wxyz_to_matrix
    from facility.compiled.contact_kernels import quat_wxyz_to_matrix_into

    rng = np.random.default_rng(7)
    R = np.zeros((3, 3))
    for i in range(20000):  # unit quaternions as MuJoCo keeps them (and off-unit ones: the normalization too)
        q = rng.normal(size=4)
        q /= np.linalg.norm(q) if i % 2 else 1.0
        quat_wxyz_to_matrix_into(q, R)
        assert np.array_equal(R, quat_wxyz_to_matrix(q)), q


def test_a_safety_stop_in_contact_on_the_compiled_cycle_is_the_readable_one(tmp_path):
    # The tracking error reaches 3.2 mm during the push (3.15 s): a 2 mm bound trips while touching; the controlled stop
    # (readable stages, from the compiled cycle's state and the client's columns) is recorded like the rest.
    upd = {"duration_s": 4.0, "safety.max_tracking_error_m": 2e-3}
    s_r, a = cycle_trace("contact_push_sim", "readable", tmp_path, **upd)
    s_c, b = cycle_trace("contact_push_sim", "compiled", tmp_path, **upd)
    assert s_r["status"] == s_c["status"] == "safety_stop" and s_c["cycle"]["path"] == "compiled"
    assert s_r["safety_stop"] == s_c["safety_stop"] and s_c["safety_stop"]["controlled_stop_rows"] > 0
    assert a["in_contact"][-1] == 1.0  # stopped while touching
    assert_same_but_cycle_us(a, b)
    assert s_r["contact"] == s_c["contact"]


def test_contact_runs_without_a_compiled_form_fall_back_and_say_why(monkeypatch):
    # faults stay readable (hil_jt_tool_push on the orbit's plant keeps its ee_wrench push and Stribeck friction)
    scn = load_scenario(SCENARIO_DIR / "hil_jt_tool_push.yaml",
                        {"duration_s": 0.01, "plant": "reference", "arm.friction.model": "mujoco_frictionloss",
                         "faults": [{"type": "ee_wrench", "t_s": 0.005, "duration_s": 0.002, "force_N": [1.0, 0, 0]}]})
    s = run_scenario(scn, None, handle_sigint=False)
    assert s["cycle"]["path"] == "readable" and "faults" in s["cycle"]["why_readable"]
    from facility.client.client_io import ClientIO

    original = ClientIO.sample
    monkeypatch.setattr(ClientIO, "sample", lambda *a: original(*a))
    s = run_scenario(load_scenario(SCENARIO_DIR / "contact_push_sim.yaml", {"duration_s": 0.01}), None,
                     handle_sigint=False)
    assert s["cycle"]["path"] == "readable" and "ClientIO.sample is not its own" in s["cycle"]["why_readable"]
    monkeypatch.undo()
    from controllers.capture_hold import HoldAtCapture

    original_latch = HoldAtCapture._latch
    monkeypatch.setattr(HoldAtCapture, "_latch", lambda *a: original_latch(*a))
    s = run_scenario(load_scenario(SCENARIO_DIR / "capture_tumbling_sim.yaml", {"duration_s": 0.01}), None,
                     handle_sigint=False)
    assert s["cycle"]["path"] == "readable" and "HoldAtCapture._latch is not its own" in s["cycle"]["why_readable"]


def test_the_contact_kernels_mujoco_constants_and_the_time_view_are_mujocos():
    from facility.compiled import contact_kernels as CK
    from facility.client.bumper import BUMPER_CHANNELS
    from facility.client.client_io import CLIENT_CHANNELS
    from facility.compiled.mjc import time_view

    assert CK._OBJ_XBODY == int(mujoco.mjtObj.mjOBJ_XBODY) and CK._OBJ_SITE == int(mujoco.mjtObj.mjOBJ_SITE)
    assert CK.N_CLIENT == len(CLIENT_CHANNELS) and CK.N_BUMPER == len(BUMPER_CHANNELS)
    plant = _scene("contact_push_sim")
    view = time_view(plant.data)
    mujoco.mj_step(plant.model, plant.data)
    assert view[0] == plant.data.time == plant.model.opt.timestep


@njit(cache=True)
def _object_velocity(addr, m_addr, d_addr, objtype, objid, res):
    call_void(addr, m_addr, d_addr, np.int32(objtype), np.int32(objid), res.ctypes.data, np.int32(0))


def test_a_c_function_called_by_its_address_is_the_bindings_call():
    from facility.compiled.cfunc import address_of
    from facility.compiled.mjc import mj_object_velocity_fn

    plant = _scene("capture_tumbling_sim")
    m, d = plant.model, plant.data
    d.qvel[:] = np.random.default_rng(2).normal(0.0, 0.1, m.nv)
    mujoco.mj_forward(m, d)
    for objtype, objid in ((mujoco.mjtObj.mjOBJ_SITE, plant._handle_site), (mujoco.mjtObj.mjOBJ_XBODY, plant.client.body)):
        got, want = np.zeros(6), np.zeros(6)
        _object_velocity(address_of(mj_object_velocity_fn()), m._address, d._address, int(objtype), objid, got)
        mujoco.mj_objectVelocity(m, d, objtype, objid, want, 0)
        assert np.array_equal(got, want) and np.any(want != 0.0)


@pytest.mark.parametrize("name", ["paper_hil_jt", "contact_push_hil", "capture_tumbling_hil"])
def test_the_orbit_truth_of_a_facility_run_takes_the_compiled_cycle(name, tmp_path):
    """The truth (facility/truth: the facility's arm, flexible joints and Stribeck friction, on the orbit's plant; the
    hold at capture with a gripper) has every stage compiled: RUN/truth/summary.json says so."""
    import json

    from facility.truth.run import run_truth

    scn = load_scenario(SCENARIO_DIR / f"{name}.yaml", {"duration_s": 0.3})
    summary = run_scenario(scn, tmp_path, handle_sigint=False, viewer_mode="none")
    warmup.ensure_warm("reference", True)  # as a warm cache leaves it (a cold one: readable, compiled in the background)
    run_truth(scn, tmp_path, summary)
    truth = json.loads((tmp_path / "truth" / "summary.json").read_text())
    assert truth["cycle"] == {"path": "compiled"}, truth["cycle"]
    assert summary["truth"]["cycle"] == "compiled"
