"""The facility's virtual client (facility/client/virtual.py) against independent computations.

* MuJoCo's free body (a second engine: RK4 at 0.1 ms, the wrench through xfrc_applied)
  over 10 s of torque-free tumble and under a held wrench;
* closed forms: a held force (x0 + v0 t + F t^2 / 2m), a held torque about the spin axis,
  the torque-free precession of an axisymmetric body;
* the impulse: momentum change = sum of h [F; tau], to rounding;
* the convergence order, measured against MuJoCo (error ratio when h halves);
* the wrench mapping against Pinocchio's SE3 action on a force and a hand computation;
* the energy of a step: observed dT - W against the derived formulas, and the passive
  integrator's excess over random wrenches.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from facility.client.model import ClientParams
from facility.client.virtual import INTEGRATORS, VirtualClient, step_energy_excess_J, wrench_to_com_into
from facility.errors import ModelError
from helpers import quat_wxyz_to_rot

CLIENT = ClientParams()  # 200 kg, [40, 45, 35] kg m^2: z minimum, x intermediate, y maximum
Q0 = np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])
MJ_DT_S = 1e-4  # MuJoCo's RK4 step: its own error is below 1e-12 rad here (the order test stays at 4.000)


def quat_angle_rad(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Angle between rows of wxyz unit quaternions (atan2 form: exact near 0)."""
    aw, av, bw, bv = qa[:, :1], qa[:, 1:], qb[:, :1], qb[:, 1:]
    w = aw[:, 0] * bw[:, 0] + np.sum(av * bv, axis=1)
    v = aw * bv - bw * av - np.cross(av, bv)
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=1), np.abs(w))


def mujoco_run(params, quat0, v0, w0_i, wrench_i, duration_s, every_s=1e-3):
    """A free body in MuJoCo (RK4, MJ_DT_S, no gravity) under a held world-frame wrench at its COM.

    Returns rows [pos (3), quat wxyz (4), linvel (3), angvel inertial (3)] every ``every_s``.
    """
    m, inertia = params.mass_kg, params.inertia_kgm2
    model = mujoco.MjModel.from_xml_string(
        f'<mujoco><option timestep="{MJ_DT_S}" gravity="0 0 0" integrator="RK4"/><worldbody><body name="c">'
        f'<freejoint/><inertial pos="0 0 0" mass="{m}" diaginertia="{inertia[0]} {inertia[1]} {inertia[2]}"/>'
        '</body></worldbody></mujoco>')
    d = mujoco.MjData(model)
    d.qpos[3:7] = quat0
    d.qvel[:3] = v0
    d.qvel[3:6] = quat_wxyz_to_rot(quat0).T @ w0_i  # MuJoCo: body-axes angular velocity
    d.xfrc_applied[1] = wrench_i
    every = int(round(every_s / MJ_DT_S))
    n = int(round(duration_s / MJ_DT_S))
    out = []
    for k in range(n + 1):
        if k % every == 0:
            R = quat_wxyz_to_rot(d.qpos[3:7])
            out.append(np.r_[d.qpos[:7], d.qvel[:3], R @ d.qvel[3:6]])
        if k < n:
            mujoco.mj_step(model, d)
    return np.array(out)


def our_run(params, quat0, v0, w0_i, wrench_i, duration_s, dt_s=1e-3, integrator="midpoint"):
    c = VirtualClient(params, dt_s, integrator)
    c.reset(np.zeros(3), quat0, v0, w0_i)
    w = np.asarray(wrench_i, float)
    rows = [np.r_[c.pos_m, c.quat_wxyz, c.linvel_mps, c.angvel_radps]]
    L = [c.momentum()[3:]]
    T = [c.kinetic_energy_J()]
    for _ in range(int(round(duration_s / dt_s))):
        c.step(w)
        rows.append(np.r_[c.pos_m, c.quat_wxyz, c.linvel_mps, c.angvel_radps])
        L.append(c.momentum()[3:])
        T.append(c.kinetic_energy_J())
    return np.array(rows), np.array(L), np.array(T)


# ------------------------------------------------------------------ a second engine
@pytest.mark.parametrize("label, w0_i, att_bound_rad", [
    # capture_tumbling's spin (3 deg/s about the minimum axis z) with a wobble
    ("minimum axis, 3 deg/s", np.deg2rad([0.1, 0.05, 3.0]), 1e-9),
    # near the intermediate axis x at 1 rad/s: unstable (growth rate 0.13/s), the error is amplified
    ("intermediate axis, 1 rad/s", np.array([1.0, 0.01, 0.01]), 5e-6),
])
def test_torque_free_tumble_matches_mujoco_and_keeps_L_and_energy(label, w0_i, att_bound_rad):
    ref = mujoco_run(CLIENT, Q0, np.zeros(3), w0_i, np.zeros(6), 10.0)
    ours, L, T = our_run(CLIENT, Q0, np.zeros(3), w0_i, np.zeros(6), 10.0)
    # Second order: error ~ (h w)^2 w t / 24-ish: 1.2e-10 rad and 8.3e-7 rad measured.
    err = quat_angle_rad(ours[:, 3:7], ref[:, 3:7]).max()
    assert err < att_bound_rad, label
    assert np.abs(ours[:, 10:] - ref[:, 10:]).max() < 50 * att_bound_rad * np.linalg.norm(w0_i)
    # L (hence |L|) and the energy: quadratic invariants the implicit midpoint keeps, to rounding.
    assert np.abs(L - L[0]).max() <= 1e-14 * np.linalg.norm(L[0])
    assert np.abs(T - T[0]).max() <= 1e-12 * T[0]
    assert np.abs(np.linalg.norm(ours[:, 3:7], axis=1) - 1.0).max() < 1e-15
    # The first-order foil is measurably worse: the comparison can tell integrators apart.
    euler, _, T_e = our_run(CLIENT, Q0, np.zeros(3), w0_i, np.zeros(6), 10.0, integrator="euler")
    assert quat_angle_rad(euler[:, 3:7], ref[:, 3:7]).max() > 100 * err
    assert T_e[-1] > T[0] * (1 + 1e-9)  # explicit Euler gains energy in a free tumble


def test_held_wrench_matches_mujoco():
    wrench = np.array([2.0, -1.0, 0.5, 3.0, -2.0, 1.0])
    w0 = np.array([0.3, -0.2, 0.5])
    ref = mujoco_run(CLIENT, Q0, np.array([0.01, 0.0, 0.0]), w0, wrench, 10.0)
    ours, _, _ = our_run(CLIENT, Q0, np.array([0.01, 0.0, 0.0]), w0, wrench, 10.0)
    assert np.abs(ours[:, :3] - ref[:, :3]).max() < 1e-11  # translation exact for a held force
    assert quat_angle_rad(ours[:, 3:7], ref[:, 3:7]).max() < 2e-6  # 1.1e-6 rad measured
    assert np.abs(ours[:, 10:] - ref[:, 10:]).max() < 3e-7


@pytest.mark.parametrize("integrator, order", [("midpoint", 2), ("euler", 1)])
def test_convergence_order_measured_against_mujoco(integrator, order):
    wrench = np.array([2.0, -1.0, 0.5, 3.0, -2.0, 1.0])
    w0 = np.array([0.3, -0.2, 0.5])
    ref = mujoco_run(CLIENT, Q0, np.zeros(3), w0, wrench, 4.0)
    errors = []
    for dt in (8e-3, 4e-3, 2e-3):
        ours, _, _ = our_run(CLIENT, Q0, np.zeros(3), w0, wrench, 4.0, dt_s=dt, integrator=integrator)
        errors.append(quat_angle_rad(ours[:, 3:7], ref[::int(round(dt / 1e-3)), 3:7]).max())
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(np.abs(np.log2(ratios) - order) < 0.1), (errors, ratios)


# ------------------------------------------------------------------------ closed forms
def test_held_force_follows_the_closed_form_exactly():
    c = VirtualClient(CLIENT, 1e-3)
    x0, v0, f = np.array([1.0, -2.0, 0.5]), np.array([0.02, 0.0, -0.01]), np.array([5.0, -3.0, 1.0])
    c.reset(x0, Q0, v0, [0.0, 0.0, 0.05])
    w = np.r_[f, 0.0, 0.0, 0.0]
    for k in range(1, 3001):
        c.step(w)
        if k % 1000 == 0:
            t = k * 1e-3
            # to the rounding of k additions (k eps |x|)
            np.testing.assert_allclose(c.pos_m, x0 + v0 * t + f * t * t / (2 * CLIENT.mass_kg), rtol=0, atol=1e-12)
            np.testing.assert_allclose(c.linvel_mps, v0 + f * t / CLIENT.mass_kg, rtol=0, atol=1e-13)


def test_held_torque_about_the_spin_axis_follows_the_closed_form():
    """Spin and torque along principal axis y: w(t) = w0 + tau t / I_y, angle w0 t + tau t^2 / 2 I_y.

    The scheme's phase error has a closed form too: per step the Cayley map turns by
    2 atan(h w_m / 2) = h w_m - (h w_m)^3 / 12 + ..., so after t the attitude lags by
    h^2 / 12 int w^3 dt = h^2 I_y / (48 tau) (w(t)^4 - w0^4).
    """
    h = 1e-3
    c = VirtualClient(CLIENT, h)
    R0 = quat_wxyz_to_rot(Q0)
    axis = R0[:, 1]  # body y in inertial axes: stays put
    w0, tau = 0.2, 4.5
    c.reset(np.zeros(3), Q0, np.zeros(3), w0 * axis)
    for _ in range(5000):
        c.step(np.r_[0.0, 0.0, 0.0, tau * axis])
    t, iy = 5.0, CLIENT.inertia_kgm2[1]
    wt = w0 + tau * t / iy
    np.testing.assert_allclose(c.angvel_radps, wt * axis, rtol=0, atol=1e-12)  # 5000 additions
    angle = w0 * t + tau * t * t / (2 * iy)
    deviation = pin.log3(R0.T @ c.R) - np.array([0.0, angle, 0.0])  # body axes
    lag = h * h * iy / (48 * tau) * (wt ** 4 - w0 ** 4)  # 5.0e-8 rad
    assert np.abs(deviation[[0, 2]]).max() < 1e-12
    assert deviation[1] == pytest.approx(-lag, rel=1e-3)


def test_axisymmetric_torque_free_precession_follows_the_closed_form():
    """I = (A, A, C): body rates w_xy turn at lambda = (C - A)/A w_z about the body z axis."""
    params = ClientParams(mass_kg=100.0, inertia_kgm2=(30.0, 30.0, 45.0))
    A, C = 30.0, 45.0
    wb0 = np.array([0.3, 0.0, 1.2])
    c = VirtualClient(params, 1e-3)
    c.reset(np.zeros(3), [1.0, 0.0, 0.0, 0.0], np.zeros(3), wb0)
    lam = (C - A) / A * wb0[2]
    for _ in range(8000):
        c.step(np.zeros(6))
    t = 8.0
    wb = c.R.T @ c.angvel_radps
    expected = np.array([wb0[0] * np.cos(lam * t), wb0[0] * np.sin(lam * t), wb0[2]])
    # A w_x' = (A - C) w_y w_z = -A lambda w_y, A w_y' = (C - A) w_z w_x = A lambda w_x.
    np.testing.assert_allclose(wb, expected, rtol=0, atol=1e-6)


# ----------------------------------------------------------------------------- impulse
@pytest.mark.parametrize("integrator", ["midpoint"])
def test_momentum_change_equals_the_applied_impulse_to_rounding(integrator):
    rng = np.random.default_rng(7)
    h = 1e-3
    c = VirtualClient(CLIENT, h, integrator)
    c.reset([0.3, 0.1, 0.0], Q0, [0.01, -0.02, 0.0], [0.1, 0.4, -0.3])
    m0 = c.momentum()
    impulse = np.zeros(6)
    for _ in range(5000):
        w = rng.normal(0.0, 20.0, 6)
        c.step(w)
        impulse += h * w
    scale = np.abs(impulse).max() + np.abs(m0).max()
    np.testing.assert_allclose(c.momentum() - m0, impulse, rtol=0, atol=1e-13 * scale)


# ---------------------------------------------------------------------- wrench mapping
def test_wrench_to_com_by_hand():
    R_i_s = pin.exp3(np.array([0.0, 0.0, np.pi / 2]))  # sensor x = inertial y
    r_i = np.array([0.5, 0.0, 0.0])
    out = np.zeros(6)
    wrench_to_com_into(np.array([10.0, 0.0, 0.0, 0.0, 0.0, 1.0]), R_i_s, r_i, out)
    # f = 10 N along inertial y at 0.5 m along x from the COM: 5 Nm about z, plus the sensor's 1 Nm about z
    np.testing.assert_allclose(out, [0.0, 10.0, 0.0, 0.0, 0.0, 6.0], atol=1e-14)


def test_wrench_to_com_matches_pinocchio_force_action():
    rng = np.random.default_rng(3)
    out = np.zeros(6)
    for _ in range(20):
        R_i_s = pin.exp3(rng.normal(size=3))
        r_i = rng.normal(size=3)
        ft = rng.normal(size=6) * 10
        wrench_to_com_into(ft, R_i_s, r_i, out)
        # the COM frame has inertial axes; the sensor frame sits at r_i with axes R_i_s in it
        f_com = pin.SE3(R_i_s, r_i).act(pin.Force(ft[:3], ft[3:]))
        np.testing.assert_allclose(out, np.r_[f_com.linear, f_com.angular], atol=1e-12)


# ------------------------------------------------------------------------------ energy
def _observed_step(c: VirtualClient, w: np.ndarray):
    """dT - F . dx - tau . theta of one step, from the states before and after (theta by log3)."""
    x0, R0, T0 = c.pos_m.copy(), c.R.copy(), c.kinetic_energy_J()
    c.step(w)
    theta = pin.log3(c.R @ R0.T)
    observed = c.kinetic_energy_J() - T0 - w[:3] @ (c.pos_m - x0) - w[3:] @ theta
    return observed, theta


@pytest.mark.parametrize("spin_sign", [1.0, -1.0])
def test_midpoint_excess_observed_matches_the_derived_formula(spin_sign):
    """Held wrench, big steps (h = 10 ms, |h w| ~ 0.02) so the third-order excess is well above
    rounding. spin_sign -1: the torque first brakes the spin (excess < 0), then reverses it."""
    c = VirtualClient(CLIENT, 1e-2)
    w = np.array([30.0, -10.0, 5.0, 40.0, 25.0, -30.0])
    c.reset(np.zeros(3), Q0, [0.05, 0.0, 0.0], spin_sign * 0.03 * w[3:])
    seen = []
    for _ in range(300):
        observed, theta = _observed_step(c, w)
        derived = step_energy_excess_J("midpoint", w, theta)
        assert derived == pytest.approx(c.last_step.derived_excess_J, rel=1e-10, abs=1e-18)  # theta: kernel vs log3
        assert np.sign(derived) == np.sign(w[3:] @ theta)  # the sign of the torque's work, as derived
        seen.append((observed, derived))
    seen = np.array(seen)
    assert np.abs(seen[:, 1]).max() > 1e-7  # well above the 1e-13 J rounding of dT at T ~ 100 J
    assert np.abs(seen[:, 0] - seen[:, 1]).max() < 1e-8 * np.abs(seen[:, 1]).max()  # 7e-10 measured
    if spin_sign < 0:
        assert (seen[:, 1] < -1e-9).any() and (seen[:, 1] > 1e-9).any()


def test_explicit_euler_excess_observed_matches_the_lead_formula():
    """h^2/2 (F^T F/m + g^T I^-1 g), g = Pi x w + tau_b: the issue's h^2 F^T M^-1 F / 2."""
    h = 1e-2
    c = VirtualClient(CLIENT, h, "euler")
    c.reset(np.zeros(3), Q0, [0.05, 0.0, 0.0], [1.5, -1.0, 0.8])
    w = np.array([30.0, -10.0, 5.0, 40.0, 25.0, -30.0])
    for _ in range(100):
        q, wi = c.quat_wxyz.copy(), c.angvel_radps.copy()
        derived = step_energy_excess_J("euler", w, None, dt_s=h, mass_kg=CLIENT.mass_kg,
                                       inertia_kgm2=CLIENT.inertia_kgm2, quat_wxyz=q, angvel_radps=wi)
        observed, _ = _observed_step(c, w)
        assert derived > 0
        assert observed == pytest.approx(derived, rel=1e-8)
    # the translational part alone is the lead formula
    assert 0.5 * h * h * w[:3] @ w[:3] / CLIENT.mass_kg == pytest.approx(
        step_energy_excess_J("euler", np.r_[w[:3], 0, 0, 0], None, dt_s=h, mass_kg=CLIENT.mass_kg,
                             inertia_kgm2=CLIENT.inertia_kgm2), rel=1e-14)


def test_passive_integrator_excess_is_never_positive_over_random_wrenches():
    rng = np.random.default_rng(11)
    worst_passive, worst_midpoint = -np.inf, -np.inf
    for trial in range(40):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v0, w0 = rng.normal(0, 0.1, 3), rng.normal(0, 1.5, 3)
        clients = {name: VirtualClient(CLIENT, 1e-2, name) for name in ("passive", "midpoint")}
        for c in clients.values():
            c.reset(np.zeros(3), q, v0, w0)
        for _ in range(50):
            w = rng.normal(0.0, 40.0, 6)
            for name, c in clients.items():
                observed, _ = _observed_step(c, w)
                tol = 1e-14 * (c.kinetic_energy_J() + np.abs(w).sum())  # rounding of dT and W
                if name == "passive":
                    assert observed <= tol, (trial, observed)
                    worst_passive = max(worst_passive, observed)
                else:
                    worst_midpoint = max(worst_midpoint, observed)
    assert worst_midpoint > 1e-7  # the uncorrected integrator does generate energy in these cases


def test_passive_correction_removes_exactly_the_derived_excess():
    c = VirtualClient(CLIENT, 1e-2, "passive")
    m = VirtualClient(CLIENT, 1e-2, "midpoint")
    for k in (c, m):
        k.reset(np.zeros(3), Q0, np.zeros(3), [1.0, 0.5, -0.5])
    w = np.array([0.0, 0.0, 0.0, 40.0, 20.0, -20.0])  # along the spin: speeds it up, excess > 0
    c.step(w)
    m.step(w)
    e = m.last_step.derived_excess_J
    assert e > 0 and c.last_step.removed_J == pytest.approx(e, rel=1e-12)
    assert c.kinetic_energy_J() == pytest.approx(m.kinetic_energy_J() - e, rel=1e-13)


# ---------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("kwargs, words", [
    ({"integrator": "rk4"}, "choose one of"),
    ({"dt_s": 0.0}, "positive step"),
    ({"dt_s": float("nan")}, "positive step"),
])
def test_bad_construction_is_one_clear_model_error(kwargs, words):
    args = {"params": CLIENT, "dt_s": 1e-3, **kwargs}
    with pytest.raises(ModelError, match=words):
        VirtualClient(**args)


def test_bad_reset_is_one_clear_model_error():
    c = VirtualClient(CLIENT, 1e-3)
    with pytest.raises(ModelError, match="unit quaternion"):
        c.reset(np.zeros(3), [1.0, 0.1, 0.0, 0.0], np.zeros(3), np.zeros(3))
    with pytest.raises(ModelError, match="finite"):
        c.reset([0.0, np.nan, 0.0], [1.0, 0.0, 0.0, 0.0], np.zeros(3), np.zeros(3))


def test_every_integrator_name_constructs():
    for name in INTEGRATORS:
        VirtualClient(CLIENT, 1e-3, name).step(np.zeros(6))


# ------------------------------------------------ fed the orbit truth's sampled contact wrench
@pytest.fixture(scope="module")
def push_trace(tmp_path_factory):
    from facility.run import run_scenario
    from facility.scenario import load_scenario
    from facility.trace import read_trace
    from helpers import SCENARIO_DIR

    out = tmp_path_factory.mktemp("push")
    scn = load_scenario(SCENARIO_DIR / "contact_push_sim.yaml", {"duration_s": 4.0})  # contact 2.669-3.616 s
    assert run_scenario(scn, out, handle_sigint=False)["status"] == "ok"
    return read_trace(out)[0]


def _client_wrench_rows(tr) -> np.ndarray:
    """The wrench on the client about its COM, inertial axes, per row: minus the plate's wrench
    on the tool (contact_*, tool axes, about the tool frame = ee pose), moved to the client COM."""
    def cols(p, ax):
        return np.column_stack([tr[f"{p}_{a}"] for a in ax])

    ee_p, ee_q, c = cols("ee_pos", "xyz"), cols("ee_quat", "wxyz"), cols("client_pos", "xyz")
    ft = cols("contact", ("fx", "fy", "fz", "tx", "ty", "tz"))
    out = np.zeros((len(ft), 6))
    for k in range(len(ft)):
        R = quat_wxyz_to_rot(ee_q[k])
        f = -R @ ft[k, :3]
        out[k] = np.r_[f, -R @ ft[k, 3:] + np.cross(ee_p[k] - c[k], f)]
    return out


def test_fed_the_sampled_contact_wrench_of_contact_push_sim(push_trace):
    """Row k's contact wrench held over [t_k, t_k+1], as the facility's F/T sample is: the
    virtual client takes exactly its impulse, and ends within 2.5 % of MuJoCo's client.

    The 1.8 % left is the 1 kHz sampling of a contact lasting a few ms at its impact (the
    reference's own sampled sum differs from its RK4 impulse by the same: docs/contact.md),
    not the integrator: explicit Euler ends at the same velocity, with 1.5e-5 J of energy of
    its own against < 1e-12 J for the midpoint rule.
    """
    tr = push_trace
    W = _client_wrench_rows(tr)
    v = np.column_stack([tr[f"client_linvel_{a}"] for a in "xyz"])
    w = np.column_stack([tr[f"client_angvel_{a}"] for a in "xyz"])
    p0 = np.array([tr[f"client_pos_{a}"][0] for a in "xyz"])
    q0 = np.array([tr[f"client_quat_{a}"][0] for a in "wxyz"])
    excess = {}
    for name in ("midpoint", "euler"):
        c = VirtualClient(CLIENT, 1e-3, name)
        c.reset(p0, q0, v[0], w[0])
        m0 = c.momentum()
        total = 0.0
        for k in range(len(W) - 1):
            c.step(W[k])
            total += c.last_step.observed_excess_J
        excess[name] = total
        if name == "midpoint":
            np.testing.assert_allclose(c.momentum()[:3] - m0[:3], 1e-3 * W[:-1, :3].sum(axis=0), rtol=0, atol=1e-12)
        dv = c.linvel_mps - v[-1]
        assert np.linalg.norm(dv) < 0.025 * np.linalg.norm(v[-1] - v[0]), (name, dv)
    assert abs(excess["midpoint"]) < 1e-12
    assert excess["euler"] > 1e-6


@pytest.mark.parametrize("integrator", sorted(INTEGRATORS))
def test_energy_since_reset_balances_the_kinetic_energy(integrator):
    """T - T0 = W + derived - removed over a run of random wrenches; a reset clears the sums."""
    rng = np.random.default_rng(2)
    c = VirtualClient(CLIENT, 1e-2, integrator)
    c.reset(np.zeros(3), Q0, [0.01, 0.0, 0.0], [0.8, -0.5, 0.3])
    T0 = c.kinetic_energy_J()
    work = derived = removed = 0.0
    for _ in range(500):
        c.step(rng.normal(0.0, 30.0, 6))
        s = c.last_step
        work += s.work_force_J + s.work_torque_J
        derived += s.derived_excess_J
        removed += s.removed_J
    tot = c.energy_since_reset
    assert (tot.port_work_J, tot.derived_excess_J, tot.removed_J) == pytest.approx((work, derived, removed), rel=1e-12)
    assert c.kinetic_energy_J() - T0 == pytest.approx(work + derived - removed, rel=1e-9, abs=1e-12)
    assert (tot.removed_J > 0) == (integrator == "passive")
    c.reset(np.zeros(3), Q0, np.zeros(3), np.zeros(3))
    assert c.energy_since_reset == (0.0, 0.0, 0.0)


_NRT_PROBE = r"""
import numpy as np
from numba import njit
from numba.core.runtime import rtsys
from facility.client.model import ClientParams
from facility.client.virtual import VirtualClient, wrench_to_com_into

@njit
def floor3(a, b, c, mode, h):
    return None

@njit
def floor4(a, b, c, d):
    return None

def count(fn, n=500):
    fn()
    a0 = rtsys.get_allocation_stats().alloc
    for _ in range(n):
        fn()
    return (rtsys.get_allocation_stats().alloc - a0) / n

out = {}
for name in ("midpoint", "passive", "euler"):
    c = VirtualClient(ClientParams(), 1e-3, name)
    c.reset(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.array([0.1, 0.2, 0.3]))
    w = np.array([1.0, -2.0, 3.0, 0.5, -0.5, 0.2])
    out[name] = count(lambda: c.step(w))
w, R, r, o = np.ones(6), np.eye(3), np.ones(3), np.zeros(6)
out["wrench_to_com_into"] = count(lambda: wrench_to_com_into(w, R, r, o))
x, p = np.zeros(35), np.ones(7)
out["floor3"] = count(lambda: floor3(x, p, w, 0, 1e-3))
out["floor4"] = count(lambda: floor4(w, R, r, o))
print(out)
"""


def test_the_step_and_the_wrench_map_allocate_nothing_inside():
    """numba's runtime counts its allocations (NUMBA_NRT_STATS=1): a call from Python wraps each
    array argument once (the floor: a compiled call with the same arguments that does nothing);
    the kernels must not add a single allocation to that."""
    import ast
    import os
    import subprocess
    import sys

    from helpers import REPO

    env = {**os.environ, "NUMBA_NRT_STATS": "1"}
    proc = subprocess.run([sys.executable, "-c", _NRT_PROBE], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    counts = ast.literal_eval(proc.stdout.strip().splitlines()[-1])
    assert counts["floor3"] == 3 and counts["floor4"] == 4  # the probe sees the argument wrapping
    for name in ("midpoint", "passive", "euler"):
        assert counts[name] == counts["floor3"], counts
    assert counts["wrench_to_com_into"] == counts["floor4"], counts
