"""The client satellite in the orbit's truth (issue 12): contact, capture, conservation, bad input, tumble.

Independent computations: total momentum of servicer + client from the trace through
Pinocchio (summary) and from MuJoCo's own subtree momenta (here), the impulse from the
client's momentum change against the sampled contact forces, Newton's third law between
servicer and client, the weld's constraint residual at capture.
"""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from helpers import SCENARIO_DIR, assert_one_clear_line, cli

from facility.build import build
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.summary import quat_angle_deg
from facility.trace import read_trace

PUSH = SCENARIO_DIR / "contact_push_sim.yaml"


def _xyz(trace, prefix):
    return np.column_stack([trace[f"{prefix}_{a}"] for a in "xyz"])


def _mujoco_total_momentum(plant) -> np.ndarray:
    """[P; L about the system COM] of everything in the scene, from MuJoCo (mj_subtreeVel of the world)."""
    m, d = plant.model, plant.data
    mujoco.mj_forward(m, d)
    mujoco.mj_subtreeVel(m, d)
    return np.concatenate([m.body_subtreemass[0] * d.subtree_linvel[0], d.subtree_angmom[0]])


@pytest.fixture(scope="module")
def push_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("push")
    # Through the first contact and the push (first contact ~2.7 s) to the withdrawal.
    scn = load_scenario(PUSH, {"duration_s": 6.0})
    summary = run_scenario(scn, out, handle_sigint=False)
    trace, _ = read_trace(out)
    return summary, trace


def test_push_conserves_total_momentum_to_1e6_of_the_impulse(push_run):
    s, trace = push_run
    assert s["status"] == "ok", s["status"]
    c, tot = s["contact"], s["momentum"]["total"]
    assert c["first_contact_t_s"] is not None and 2.0 < c["first_contact_t_s"] < 3.5
    assert c["impulse_Ns"] > 0.5  # a real push, not a graze
    # The servicer alone is not conserved (it is pushed back) ...
    assert s["momentum"]["max_linear_drift_Ns"] > 0.5 * c["impulse_Ns"]
    # ... servicer + client are (issue 12's acceptance bound).
    assert tot["max_linear_drift_Ns"] <= 1e-6 * c["impulse_Ns"], tot
    assert tot["max_angular_drift_Nms"] <= 1e-6 * c["impulse_Ns"] * 1.0, tot  # per m of lever: the client is ~1 m away


def test_push_impulse_matches_the_contact_forces_and_the_servicer_recoil(push_run):
    s, trace = push_run
    c = s["contact"]
    dp = np.asarray(c["impulse_vector_Ns"])
    # The client drifts away from the servicer (+x) with the impulse it received.
    assert dp[0] > 0.9 * np.linalg.norm(dp)
    assert np.allclose(c["client_linvel_after_mps"], dp / 200.0, atol=1e-9)
    # The sampled contact forces summed over the steps give the same impulse to a few %
    # (the force is sampled at the start of each step: docs/contact.md).
    f_sum = np.asarray(c["contact_force_sum_Ns"])
    assert np.linalg.norm(f_sum - dp) <= 0.05 * np.linalg.norm(dp), (f_sum, dp)
    # The plate's force on the tool (tool axes) is the opposite of the tool's on the plate:
    # its magnitude peaks at the recorded peak and is zero without contact.
    f = np.column_stack([trace[f"contact_f{a}"] for a in "xyz"])
    off = trace["in_contact"] < 0.5
    assert np.all(f[off] == 0.0)
    assert np.linalg.norm(f, axis=1).max() == pytest.approx(c["peak_force_N"])
    assert set(np.unique(trace["in_contact"])) == {0.0, 1.0}
    assert np.all(trace["gripper_closed"] == 0.0) and c["captured"] is False


def test_capture_weld_holds_without_jump_and_conserves_momentum():
    # A client drifting past the tool; the gripper closes by distance and speed: the weld
    # must hold the pose of the closing instant (zero residual), make the two move as
    # one, and leave servicer + client momentum unchanged (MuJoCo's own total).
    over = {"duration_s": 1.0, "trajectory.waypoints": [{"t_s": 1.0}],
            "client.linvel_mps": [0.0, 0.0, 0.01], "client.angvel_radps": [0.0, 0.0, 0.03],
            "client.gripper": {"max_distance_m": 0.5, "max_speed_mps": 1.0, "after_t_s": 0.2}}
    scn = load_scenario(PUSH, over)
    setup = build(scn)
    plant, ctrl, traj = setup.plant, setup.controller, setup.trajectory
    h0 = _mujoco_total_momentum(plant)
    rel_before = None
    scale = 200.0 * 0.01  # the client's momentum relative to the servicer, N s
    for k in range(600):
        meas = plant.sense()
        state = plant.base_state(meas, k * scn.dt_s)
        out = ctrl(state, traj(k * scn.dt_s))
        plant.actuate(out.tau_Nm)
        if k == 199:
            assert not plant.gripper.closed
        if k == 200:
            assert plant.gripper.closed and plant.gripper.capture_t_s == pytest.approx(0.2)
            mujoco.mj_forward(plant.model, plant.data)
            eq_rows = plant.data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
            assert eq_rows.sum() == 6 and np.abs(plant.data.efc_pos[eq_rows]).max() < 1e-12
            rel_before = _rel_velocity(plant)
        plant.step()
    h1 = _mujoco_total_momentum(plant)
    assert np.linalg.norm(rel_before) > 5e-3  # the capture had relative motion to stop
    # Held: the relative motion is stopped to 1 % and the pose of the closing instant
    # kept to within a gripper's hold (1 mm, 0.1 deg): MuJoCo's weld is a stiff soft
    # constraint (solref = the contact's), it yields a little under the arm's torques.
    print("relative velocity before/after", np.linalg.norm(rel_before), np.linalg.norm(_rel_velocity(plant)))
    assert np.linalg.norm(_rel_velocity(plant)) < 0.01 * np.linalg.norm(rel_before)
    eq_rows = plant.data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    res = plant.data.efc_pos[eq_rows]
    print("weld residual", res)
    assert np.abs(res[:3]).max() < 1e-3 and np.abs(res[3:]).max() < np.deg2rad(0.1)
    assert np.linalg.norm(h1[:3] - h0[:3]) <= 1e-6 * scale
    assert np.linalg.norm(h1[3:] - h0[3:]) <= 1e-6 * scale


def _rel_velocity(plant) -> np.ndarray:
    """Twist of the client relative to the grasp body [w; v at the grasp point] (world axes)."""
    m, d = plant.model, plant.data
    g = plant.gripper
    v1, v2 = np.zeros(6), np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, g.s2, v2, 0)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, g.s1, v1, 0)
    # The client's velocity at the grasp point, not at its handle (rigid-body transfer).
    v2[3:] += np.cross(v2[:3], d.site_xpos[g.s1] - d.site_xpos[g.s2])
    return v2 - v1


def test_no_client_no_columns_and_no_contact():
    scn = load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml")
    plant = build(scn).plant
    assert plant.extra_channels() == []
    assert plant.model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    assert plant.model.nbody == build(load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml")).plant.model.nbody
    with_client = build(load_scenario(PUSH)).plant
    assert with_client.model.nbody == plant.model.nbody + 2  # the tool body and the client
    assert not with_client.model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT)


_PUSH_TEXT = PUSH.read_text()
_CLIENT_QUAT = "  quat_wxyz: [1.0, 0.0, 0.0, 0.0]\n\n# The reference"


@pytest.mark.parametrize("old, new, fragments", [
    ("  mass_kg: 200.0", "  mass_kg: 0.0", ("client.mass_kg",)),
    ("  mass_kg: 200.0", "  mass_kg: -5", ("client.mass_kg",)),
    ("  inertia_kgm2: [40.0, 45.0, 35.0]", "  inertia_kgm2: [10.0, 10.0, 40.0]", ("client.inertia_kgm2", "triangle inequality")),
    (_CLIENT_QUAT, _CLIENT_QUAT.replace("\n\n", "\n  gripper: {target: client_nose, close_at_t_s: 1.0}\n\n"),
     ("client.gripper.target", "client_nose")),
    (_CLIENT_QUAT, _CLIENT_QUAT.replace("\n\n", "\n  gripper: {max_distance_m: 0.1}\n\n"),
     ("client.gripper", "max_speed_mps")),
])
def test_bad_client_input_is_one_line_exit_2_nothing_written(tmp_path, old, new, fragments):
    assert _PUSH_TEXT.count(old) == 1, old
    scen = tmp_path / "scen"
    scen.mkdir()
    (scen / "paper_sim_jt.yaml").write_text((SCENARIO_DIR / "paper_sim_jt.yaml").read_text())
    bad = scen / "contact_push_sim.yaml"
    bad.write_text(_PUSH_TEXT.replace(old, new))
    needle = next(x for x in new.splitlines() if x not in old.splitlines())  # the edited line
    line = next(i for i, text in enumerate(bad.read_text().splitlines(), 1) if text == needle)
    out = tmp_path / "run"
    proc = cli("run", bad, "--out", out)
    assert_one_clear_line(proc, f"contact_push_sim.yaml:{line}", *fragments)
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["scen"]


def test_client_on_the_facility_without_the_wrist_sensor_is_refused(tmp_path):
    # The facility renders a client (tests/test_facility_contact.py), but only with the wrist
    # F/T sensor that measures the contact for the virtual base.
    proc = cli("run", PUSH, "--set", "plant=facility", "--set", "arm.tool.ft_sensor=false", "--out", tmp_path / "run")
    assert_one_clear_line(proc, "client", "needs the wrist F/T sensor")
    assert list(tmp_path.iterdir()) == []


def test_initial_momentum_reference_starts_with_it():
    h_req = np.array([1.0, -2.0, 0.5, 0.0, 0.0, 3.0])
    scn = load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml", {"initial_momentum": h_req.tolist()})
    setup = build(scn)
    # Pinocchio's centroidal momentum of the first state (independent of the MuJoCo solve).
    import pinocchio as pin

    state = setup.plant.base_state(setup.plant.sense(), 0.0)
    assert np.all(state.qd_radps == 0.0)
    setup.model.set_state(state)
    h = pin.computeCentroidalMomentum(setup.model.model, setup.model.data, setup.model.q, setup.model.v)
    assert np.allclose(np.concatenate([h.linear, h.angular]), h_req, atol=1e-9)


def test_initial_momentum_given_twice_is_refused(tmp_path):
    proc = cli("validate", SCENARIO_DIR / "paper_hil_jt.yaml", "--set", "initial_momentum=[0,0,0,0,0,1]",
               "--set", "facility.initial_momentum=[0,0,0,0,0,1]")
    assert_one_clear_line(proc, "initial_momentum")


def test_tumbling_servicer_same_attitude_on_both_plants(tmp_path):
    # A tumbling start (3 N m s about z: ~7 deg/s) with the JT controller holding the
    # tool: the facility's virtual base must follow the orbit's truth (sim-vs-facility bounds).
    over = {"duration_s": 4.0, "initial_momentum": [0.0, 0.0, 0.0, 0.0, 0.0, 3.0],
            "trajectory.waypoints": [{"t_s": 1.0}], "safety.max_tracking_error_m": 10.0,
            "safety.max_tracking_error_deg": 180.0}
    ideal = {"arm.joints": "rigid", "arm.friction.coulomb_Nm": [0.0] * 7,
             "arm.friction.viscous_Nms_per_rad": [0.0] * 7, "facility.kuka_period_cycles": 1,
             "facility.kuka_delay_periods": 0}
    s_ref = run_scenario(load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml", over), tmp_path / "ref",
                         handle_sigint=False)
    s_fac = run_scenario(load_scenario(SCENARIO_DIR / "paper_hil_jt.yaml", {**over, **ideal}), tmp_path / "fac",
                         handle_sigint=False)
    assert s_ref["status"] == "ok" and s_fac["status"] == "ok", (s_ref["status"], s_fac["status"])
    ref, _ = read_trace(tmp_path / "ref")
    fac, _ = read_trace(tmp_path / "fac")
    q = lambda tr: np.column_stack([tr[f"base_quat_{a}"] for a in "wxyz"])  # noqa: E731
    turned = quat_angle_deg(q(ref), np.repeat(q(ref)[:1], len(ref["t_s"]), axis=0)).max()
    assert turned > 5.0  # it does tumble
    da = quat_angle_deg(q(fac), q(ref))
    dp = np.linalg.norm(_xyz(fac, "base_pos") - _xyz(ref, "base_pos"), axis=1)
    # Both start from the same state (row 0: the twist to 1e-9, the MuJoCo-Pinocchio agreement of test_models; measured 2.6e-12), ...
    assert da[0] == 0.0 and np.allclose(_xyz(fac, "base_angvel")[0], _xyz(ref, "base_angvel")[0], rtol=0, atol=1e-9)
    # ... the position and the attitude stay within the sim-vs-facility bounds throughout:
    # the facility's KUKA starts moving with the base's initial twist (facility.kuka_ik.rig),
    # so there is no start transient (measured 0.0012 deg max; 0.074 deg at 0.1 s when the
    # KUKA started at rest: docs/contact.md).
    after = ref["t_s"] >= 0.5
    print("tumble: max attitude difference", da.max(), "after 0.5 s", da[after].max(), "position", dp.max())
    assert dp.max() <= 1e-3, dp.max()
    assert da[after].max() <= 0.05, da[after].max()
    assert da.max() <= 0.01, da.max()
    assert json.loads(json.dumps(s_ref["momentum"]["initial_angular_Nms"]))[2] == pytest.approx(3.0, abs=1e-9)


def test_target_relative_reference_twist_is_the_derivative_of_its_pose():
    # A target moving on a screw (known closed-form pose and twist), a relative
    # minimum-jerk move in its frame: the reference's twist must be the finite
    # difference of its pose, and its pose the target pose composed with the relative one.
    import pinocchio as pin

    from controllers.relative_trajectory import TargetRelativeTrajectory
    from controllers.trajectory import MinimumJerkTrajectory, Waypoint

    w = np.array([0.02, -0.05, 0.04])
    v0 = np.array([0.01, 0.0, -0.02])
    R0 = pin.exp3(np.array([0.3, -0.2, 0.5]))
    clock = {"t": 0.0}

    def target():
        t = clock["t"]
        return v0 * t, pin.exp3(w * t) @ R0, v0.copy(), w.copy()

    rel = MinimumJerkTrajectory(np.array([0.1, 0.2, -0.3]), np.eye(3),
                                [Waypoint(0.5), Waypoint(3.0, (0.05, -0.02, 0.1), (10.0, -5.0, 20.0))])
    traj = TargetRelativeTrajectory(rel, target)
    h = 1e-6
    for t in (0.2, 1.0, 1.7, 2.9, 4.0):
        samples = []
        for tt in (t - h, t, t + h):
            clock["t"] = tt
            samples.append(traj(tt))
        m, c, p = samples
        p_h, R_h = v0 * t, pin.exp3(w * t) @ R0
        r = rel(t)
        assert np.allclose(c.pos_m, p_h + R_h @ r.pos_m, atol=1e-12)
        assert np.allclose(c.rot, R_h @ r.rot, atol=1e-12)
        assert np.allclose(c.twist[:3], (p.pos_m - m.pos_m) / (2 * h), atol=1e-7)
        w_fd = pin.log3(p.rot @ m.rot.T) / (2 * h)
        assert np.allclose(c.twist[3:], w_fd, atol=1e-7)
        a_fd = (p.twist - m.twist) / (2 * h)
        assert np.allclose(c.accel, a_fd, atol=1e-6)


@pytest.fixture(scope="module")
def capture_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("capture")
    scn = load_scenario(SCENARIO_DIR / "capture_tumbling_sim.yaml", {"duration_s": 9.0})
    summary = run_scenario(scn, out, handle_sigint=False)
    trace, _ = read_trace(out)
    return summary, trace


def test_capture_tumbling_closes_on_the_handle_and_conserves_momentum(capture_run):
    s, trace = capture_run
    assert s["status"] == "ok", s["status"]
    c, tot = s["contact"], s["momentum"]["total"]
    assert c["captured"] and 4.0 <= c["capture_t_s"] <= 7.5
    k = int(round(c["capture_t_s"] / s["dt_s"]))
    assert trace["gripper_closed"][k - 1] == 0.0 and np.all(trace["gripper_closed"][k:] == 1.0)
    # The client tumbles at 3 deg/s before the grasp (torque-free about a principal axis).
    w = _xyz(trace, "client_angvel")
    assert np.allclose(w[:k], [np.deg2rad(3.0), 0.0, 0.0], atol=1e-9)
    # The grasp exchanges momentum; servicer + client keep theirs (issue 12's bound).
    assert tot["peak_exchanged_momentum_Ns"] > 0.1
    assert tot["max_linear_drift_Ns"] <= 1e-6 * tot["peak_exchanged_momentum_Ns"], tot
    assert tot["max_angular_drift_Nms"] <= 1e-6 * tot["peak_exchanged_momentum_Ns"], tot
    # Initial total angular momentum: the client's spin I_z w (35 kg m^2 x 3 deg/s).
    assert tot["initial_angular_Nms"][0] == pytest.approx(35.0 * np.deg2rad(3.0), rel=1e-9)
