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
from helpers import SCENARIO_DIR
from numba import njit

import facility.compiled.warmup as warmup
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


def _trace(name: str, cycle: str, tmp_path, **update):
    scn = load_scenario(SCENARIO_DIR / f"{name}.yaml", update)
    out = tmp_path / cycle
    summary = run_scenario(scn, out, handle_sigint=False, cycle=cycle)
    import pyarrow.parquet as pq

    t = pq.read_table(out / "trace.parquet")
    return summary, {c: t.column(c).to_numpy() for c in t.column_names}


def _assert_same(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    assert len(a["t_s"]) == len(b["t_s"])
    differ = [c for c in a if c != "cycle_us" and not np.array_equal(a[c], b[c], equal_nan=True)]
    assert not differ, f"columns differing between the readable and the compiled cycle: {differ}"


# The move starts at t = 1 s: 2.5 s covers the rest phase and 1.5 s of motion (~5 mm).
@pytest.mark.parametrize("name", ["paper_sim_jt", "paper_sim_fl", "paper_sim_jt_flex", "paper_sim_fl_flex"])
def test_compiled_cycle_gives_the_readable_trace_bit_for_bit(name, tmp_path):
    s_r, a = _trace(name, "readable", tmp_path, duration_s=2.5)
    s_c, b = _trace(name, "compiled", tmp_path, duration_s=2.5)
    assert s_r["cycle"] == {"path": "readable", "why_readable": "asked for the readable stages"}
    assert s_c["cycle"] == {"path": "compiled"}
    assert s_r["status"] == s_c["status"] == "ok"
    assert np.ptp(a["ee_pos_x"]) > 2e-3 and np.any(a["err_pos_x"] != 0.0)  # the move did start
    _assert_same(a, b)


def test_a_safety_stop_on_the_compiled_cycle_is_the_readable_one(tmp_path):
    # 0.1 mm of tracking error stops the move (it reaches 0.26 mm by 2.5 s); the controlled stop then runs the readable stages.
    upd = {"duration_s": 2.5, "safety.max_tracking_error_m": 1e-4}
    s_r, a = _trace("paper_sim_jt", "readable", tmp_path, **upd)
    s_c, b = _trace("paper_sim_jt", "compiled", tmp_path, **upd)
    assert s_r["status"] == s_c["status"] == "safety_stop"
    assert s_c["cycle"]["path"] == "compiled"
    assert s_r["safety_stop"] == s_c["safety_stop"]
    assert s_c["safety_stop"]["rule"] == "tracking_position" and s_c["safety_stop"]["controlled_stop_rows"] > 0
    _assert_same(a, b)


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


def test_first_run_on_a_cold_cache_is_readable_and_compiles_in_the_background(monkeypatch):
    spawned = []
    monkeypatch.setattr(warmup, "_STATE", {"warmed": False})
    monkeypatch.setattr(warmup, "_cache_missing", lambda: True)
    monkeypatch.setattr(warmup, "_compile_in_background", lambda: spawned.append(1))
    scn = load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml", {"duration_s": 0.01})
    s = run_scenario(scn, None, handle_sigint=False)
    assert s["cycle"]["path"] == "readable" and "background" in s["cycle"]["why_readable"] and spawned == [1]
    s = run_scenario(scn, None, handle_sigint=False, cycle="compiled")  # asked for: compiled in the foreground
    assert s["cycle"] == {"path": "compiled"} and warmup.warmed()
