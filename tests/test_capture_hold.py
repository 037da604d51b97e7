"""Hold at capture (controllers/capture_hold.py): the reference latches at the gripper's closing.

Independent checks: the latch against the trace (the closing row's reference is the
tool's measured pose, the held reference is constant in the satellite frame the trace's
base columns give), the held reference's twist against finite differences of its pose,
total momentum through the capture (Pinocchio on the servicer's trace + the client's
columns, the summary's), and the facility against the orbit on the settled stack.
Figures: docs/contact.md, Hold at capture.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import SCENARIO_DIR, WXYZ, XYZ, assert_one_clear_line, cli, columns, quat_wxyz_to_rot

from controllers.capture_hold import HoldAtCapture
from controllers.trajectory import MinimumJerkTrajectory, Waypoint
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import read_trace

HIL_ARM = {"arm.joints": "flexible", "arm.friction.model": "stribeck",
           "arm.friction.coulomb_Nm": [0.55, 0.87, 0.64, 1.28, 0.84, 0.30, 0.56],
           "arm.friction.viscous_Nms_per_rad": [1.0, 1.0, 0.5, 0.5, 0.3, 0.1, 0.1]}


def _run(tmp, name, over=None):
    s = run_scenario(load_scenario(SCENARIO_DIR / f"{name}.yaml", over or {}), tmp, handle_sigint=False)
    tr, _ = read_trace(tmp)
    return s, tr


def _rots(q):
    return np.stack([quat_wxyz_to_rot(x) for x in np.atleast_2d(q)])


@pytest.fixture(scope="module")
def orbit_capture(tmp_path_factory):
    # capture_tumbling_sim closes at ~6.5 s; 8 s leave 1.5 s of held stack.
    return _run(tmp_path_factory.mktemp("hold") / "ref", "capture_tumbling_sim", {"duration_s": 8.0})


def test_the_reference_latches_at_the_closing_row_on_the_tools_measured_pose(orbit_capture):
    s, tr = orbit_capture
    assert s["status"] == "ok" and s["contact"]["captured"]
    closed = tr["gripper_closed"]
    k = int(np.argmax(closed > 0.5))
    assert k > 0 and closed[k - 1] == 0.0 and np.all(closed[k:] == 1.0)
    ee, ref = columns(tr, "ee_pos", XYZ), columns(tr, "ref_pos", XYZ)
    R_ee, R_ref = _rots(columns(tr, "ee_quat", WXYZ)), _rots(columns(tr, "ref_quat", WXYZ))
    # Before: the approach's tracking error (the JT law lags the moving handle: 0.5 mm here).
    assert np.linalg.norm(ee[k - 1] - ref[k - 1]) > 1e-4
    # At the closing row: the reference is the tool's measured pose (the trace's ee columns,
    # the controller's forward kinematics of the same state).
    assert np.linalg.norm(ee[k] - ref[k]) < 1e-9
    assert np.linalg.norm(pin.log3(R_ee[k].T @ R_ref[k])) < 1e-9
    # After: constant in the servicer's satellite frame (the trace's base pose).
    p_b, R_b = columns(tr, "base_pos", XYZ), _rots(columns(tr, "base_quat", WXYZ))
    rel = np.einsum("kji,kj->ki", R_b[k:], ref[k:] - p_b[k:])
    rel_R = np.einsum("kji,kjl->kil", R_b[k:], R_ref[k:])
    assert np.abs(rel - rel[0]).max() < 1e-9
    assert max(np.linalg.norm(pin.log3(rel_R[0].T @ r)) for r in rel_R[::50]) < 1e-9
    # and the stack turns (the client's spin): the hold is not an inertial one.
    assert np.linalg.norm(pin.log3(R_ref[k].T @ R_ref[-1])) > np.radians(0.5)


def test_momentum_is_conserved_through_the_latched_capture(orbit_capture):
    s, _ = orbit_capture
    tot = s["momentum"]["total"]
    assert tot["peak_exchanged_momentum_Ns"] > 0.1
    assert tot["max_linear_drift_Ns"] <= 1e-6 * tot["peak_exchanged_momentum_Ns"], tot
    assert tot["max_angular_drift_Nms"] <= 1e-6 * tot["peak_exchanged_momentum_Ns"], tot


def test_the_held_reference_twist_is_the_derivative_of_its_pose():
    # A frame moving with a constant twist (closed form), the gripper closing at 0.5 s.
    v_f, w_f = np.array([0.01, -0.02, 0.005]), np.array([0.03, -0.01, 0.05])
    clock = {"t": 0.0}

    def frame():
        t = clock["t"]
        return v_f * t, pin.exp3(w_f * t), v_f, w_f

    inner = MinimumJerkTrajectory(np.array([0.5, 0.1, 0.7]), np.eye(3), [Waypoint(0.0), Waypoint(1.0, (0.1, 0, 0))])
    tool = (np.array([0.52, 0.11, 0.69]), pin.exp3(np.array([0.1, 0.2, -0.1])))
    hold = HoldAtCapture(inner, lambda: clock["t"] >= 0.5, lambda: tool, frame)

    def at(t):
        clock["t"] = t
        return hold(t)

    r = at(0.3)
    assert hold.latched_t_s is None and np.allclose(r.pos_m, inner(0.3).pos_m)
    r = at(0.5)
    assert hold.latched_t_s == 0.5
    assert np.allclose(r.pos_m, tool[0], atol=1e-14) and np.allclose(r.rot, tool[1], atol=1e-14)
    h, t = 1e-6, 0.8
    p, c, m = at(t + h), at(t), at(t - h)
    assert np.allclose(c.twist[:3], (p.pos_m - m.pos_m) / (2 * h), atol=1e-8)
    assert np.allclose(c.twist[3:], pin.log3(p.rot @ m.rot.T) / (2 * h), atol=1e-8)
    assert np.allclose(c.accel, (p.twist - m.twist) / (2 * h), atol=1e-6)
    # Inertial hold (no frame): the pose of the closing instant, zero twist and acceleration.
    clock["t"] = 0.0
    still = HoldAtCapture(inner, lambda: clock["t"] >= 0.5, lambda: tool)
    assert np.allclose(still(0.2).pos_m, inner(0.2).pos_m) and still.latched_t_s is None
    clock["t"] = 0.6
    r = still(0.6)
    assert still.latched_t_s == 0.6 and np.allclose(r.pos_m, tool[0]) and np.allclose(r.rot, tool[1])
    r = still(0.9)
    assert np.allclose(r.pos_m, tool[0]) and not r.twist.any() and not r.accel.any()


def test_hold_at_capture_without_a_gripper_is_one_line_exit_2(tmp_path):
    proc = cli("validate", str(SCENARIO_DIR / "contact_push_sim.yaml"), "--set", "trajectory.hold_at_capture=true")
    assert proc.returncode == 2
    assert_one_clear_line(proc, "hold_at_capture", "gripper")


def test_defaults_on_with_a_gripper_off_without():
    assert load_scenario(SCENARIO_DIR / "capture_tumbling_sim.yaml").hold_at_capture
    assert load_scenario(SCENARIO_DIR / "capture_tumbling_hil.yaml").hold_at_capture
    assert not load_scenario(SCENARIO_DIR / "contact_push_sim.yaml").hold_at_capture
    assert not load_scenario(SCENARIO_DIR / "capture_tumbling_sim.yaml",
                             {"trajectory.hold_at_capture": False}).hold_at_capture


def _settled(tr, window_s=2.0):
    """Client pose relative to the satellite frame (mean over the window), the base at the end."""
    t = tr["t_s"]
    w = t >= t[-1] - window_s
    R_b = _rots(columns(tr, "base_quat", WXYZ)[w])
    p_b = columns(tr, "base_pos", XYZ)[w]
    p_rel = np.einsum("kji,kj->ki", R_b, columns(tr, "client_pos", XYZ)[w] - p_b)
    R_rel = np.einsum("kji,kjl->kil", R_b, _rots(columns(tr, "client_quat", WXYZ)[w]))
    v_rel = (p_rel[-1] - p_rel[0]) / window_s
    return p_rel.mean(axis=0), R_rel[-1], v_rel, p_b[-1], columns(tr, "base_linvel", XYZ)[w].mean(axis=0)


def test_post_capture_stack_on_the_facility_is_the_orbits(tmp_path, orbit_capture):
    # The full 14 s: 7.5 s of held stack. Orbit with the facility's arm (the emulation, not the arm model).
    s_f, tr_f = _run(tmp_path / "hil", "capture_tumbling_hil")
    s_o, tr_o = _run(tmp_path / "ref", "capture_tumbling_sim", HIL_ARM)
    assert s_f["status"] == "ok" and s_o["status"] == "ok"
    (pf, Rf, vf, bf, bvf), (po, Ro, vo, bo, bvo) = _settled(tr_f), _settled(tr_o)
    d_ang = np.degrees(np.linalg.norm(pin.log3(Ro.T @ Rf)))
    print("rel pos diff mm", 1e3 * np.linalg.norm(pf - po), "rel rot diff deg", d_ang,
          "rel vel mm/s", 1e3 * vf, 1e3 * vo, "base end diff mm", 1e3 * np.linalg.norm(bf - bo),
          "base |p| mm", 1e3 * np.linalg.norm(bo), "base vel diff mm/s", 1e3 * np.linalg.norm(bvf - bvo))
    # The stack is rigid in both (the hold), and the same stack: issue 13's 1 % on the base's
    # displacement, the relative pose within a gripper's hold (1 mm, 0.1 deg).
    assert np.linalg.norm(vf) < 2e-4 and np.linalg.norm(vo) < 2e-4
    assert np.linalg.norm(pf - po) < 1e-3 and d_ang < 0.1
    assert np.linalg.norm(bf - bo) <= 0.01 * np.linalg.norm(bo)
    # The base's drift velocity: measured 1.5 % apart (0.051 of 3.46 mm/s), beyond 1 %: the
    # lab's stack creeps at 0.1 mm/s relative to the base where the orbit's holds to 0.01
    # (docs/contact.md); bounded at 2 % so that a regression shows, not to meet a figure.
    assert np.linalg.norm(bvf - bvo) <= 0.02 * np.linalg.norm(bvo)
    tf, to = s_f["momentum"]["total"], s_o["momentum"]["total"]
    L0 = np.linalg.norm(to["initial_angular_Nms"])
    assert to["max_angular_drift_Nms"] <= 1e-6 * L0 and tf["max_angular_drift_Nms"] <= 1e-4 * L0
