"""Flexible joints (paper eq. 17-18) as MuJoCo fixed tendons, and the flexible reference plant.

eq. 17-18 (per joint, with the spring damping D_m):
    link:   M(q) q'' + c = tau_s,             tau_s = K_m (theta - q) + D_m (theta' - q')
    rotor:  B theta'' + tau_s = tau_m
The tendon spring_i has length theta_i - q_i (coef +1 on motor_i, -1 on joint_i), so
MuJoCo's passive force is +tau_s on the link dof and -tau_s on the rotor dof.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from helpers import SCENARIO_DIR, N, joint_columns

from facility.joint_torque_loop import JointTorqueLoop
from facility.models import (
    JOINT_NAMES,
    LWR_PREFIX,
    LWR_XML,
    MOTOR_NAMES,
    SPRING_NAMES,
    JointParams,
    MountPose,
    SatelliteParams,
    compile_spec,
    servicer_spec,
)
from facility.run import summarize
from facility.scenario import load_scenario

ONE_JOINT = """
<mujoco>
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 0" timestep="0.001"/>
  <worldbody>
    <body name="rotor">
      <inertial pos="0 0 0" mass="1e-9" diaginertia="1e-12 1e-12 1e-12"/>
      <joint name="motor" type="hinge" axis="0 0 1" armature="{B}"/>
    </body>
    <body name="link">
      <inertial pos="0 0 0" mass="2" diaginertia="0.2 0.2 {I}"/>
      <joint name="joint" type="hinge" axis="0 0 1" armature="{IA}"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="spring" stiffness="{K}" damping="{D}" springlength="0">
      <joint joint="motor" coef="1"/><joint joint="joint" coef="-1"/>
    </fixed>
  </tendon>
  <actuator><motor name="motor" joint="motor"/></actuator>
</mujoco>
"""
B, I, K, D = 0.4, 0.3, 1500.0, 20.0


def _xml_springs():
    """K_m, D_m, B per joint read from lwr.xml as text, independently of facility.models."""
    root = ET.parse(LWR_XML).getroot()
    tendons = {t.get("name"): t for t in root.iter("fixed")}
    joints = {j.get("name"): j for j in root.iter("joint")}
    K_ = np.array([float(tendons[s].get("stiffness")) for s in SPRING_NAMES])
    D_ = np.array([float(tendons[s].get("damping")) for s in SPRING_NAMES])
    B_ = np.array([float(joints[m].get("armature")) for m in MOTOR_NAMES])
    return K_, D_, B_


def _tendon_coef(m, name):
    return np.ravel(m.tendon_stiffness[m.tendon(name).id])[0], np.ravel(m.tendon_damping[m.tendon(name).id])[0]


# ---------------------------------------------------------- one joint, inline
def test_one_joint_tendon_is_eq17_18(rng):
    m = mujoco.MjModel.from_xml_string(ONE_JOINT.format(B=B, I=I, K=K, D=D, IA=0))
    d = mujoco.MjData(m)
    rot, link = m.joint("motor").dofadr[0], m.joint("joint").dofadr[0]
    for _ in range(5):
        d.qpos[:] = rng.normal(size=2)
        d.qvel[:] = rng.normal(size=2)
        tau_m = rng.normal()
        d.ctrl[:] = tau_m
        mujoco.mj_forward(m, d)
        theta, q = d.qpos[m.joint("motor").qposadr[0]], d.qpos[m.joint("joint").qposadr[0]]
        thetad, qd = d.qvel[rot], d.qvel[link]
        tau_s = K * (theta - q) + D * (thetad - qd)
        assert d.qfrc_passive[link] == pytest.approx(tau_s, rel=1e-12)
        assert d.qfrc_passive[rot] == pytest.approx(-tau_s, rel=1e-12)
        # eq. 17-18 accelerations (no coupling: both hinges hang off the world).
        assert d.qacc[link] == pytest.approx(tau_s / I, rel=1e-9)
        assert d.qacc[rot] == pytest.approx((tau_m - tau_s) / (B + 1e-12), rel=1e-9)


def test_one_joint_oscillates_at_the_two_mass_frequency():
    # Undamped: theta - q oscillates at sqrt(K (1/B + 1/I)); zero total momentum stays zero.
    m = mujoco.MjModel.from_xml_string(ONE_JOINT.format(B=B, I=I, K=K, D=0.0, IA=0))
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    d = mujoco.MjData(m)
    d.qpos[m.joint("motor").qposadr[0]] = 0.01
    omega = np.sqrt(K * (1 / B + 1 / I))
    period = 2 * np.pi / omega
    steps = int(round(period / m.opt.timestep))
    stretch = []
    for _ in range(steps):
        mujoco.mj_step(m, d)
        stretch.append(d.qpos[0] - d.qpos[1])
    t = m.opt.timestep * np.arange(1, steps + 1)
    # With both at rest, B theta + I q is constant: the stretch is 0.01 cos(omega t).
    np.testing.assert_allclose(stretch, 0.01 * np.cos(omega * t), atol=1e-6)


# ---------------------------------------------------------- the LWR's springs
def test_flex_servicer_springs_are_lwr_xml_values(flex_mj):
    K_, D_, B_ = _xml_springs()
    for i in range(N):
        k, dmp = _tendon_coef(flex_mj, LWR_PREFIX + SPRING_NAMES[i])
        assert (k, dmp) == (K_[i], D_[i])
        assert flex_mj.dof_armature[flex_mj.joint(LWR_PREFIX + MOTOR_NAMES[i]).dofadr[0]] == B_[i]
        assert flex_mj.dof_armature[flex_mj.joint(LWR_PREFIX + JOINT_NAMES[i]).dofadr[0]] == 0.0


def test_joint_params_overrides_reach_the_model():
    Ks, Ds, Bs = tuple(1000.0 + i for i in range(N)), tuple(1.0 + i for i in range(N)), tuple(0.01 * (i + 1) for i in range(N))
    jp = JointParams(kind="flexible", stiffness_Nm_per_rad=Ks, damping_Nms_per_rad=Ds, rotor_inertia_kgm2=Bs)
    m = compile_spec(servicer_spec(SatelliteParams(), MountPose(), jp))
    for i in range(N):
        assert _tendon_coef(m, LWR_PREFIX + SPRING_NAMES[i]) == (Ks[i], Ds[i])
        assert m.dof_armature[m.joint(LWR_PREFIX + MOTOR_NAMES[i]).dofadr[0]] == pytest.approx(Bs[i])


def test_flex_servicer_passive_forces_are_eq17_18(flex_mj, rng):
    K_, D_, _ = _xml_springs()
    m, d = flex_mj, mujoco.MjData(flex_mj)
    link = np.array([m.joint(LWR_PREFIX + n).dofadr[0] for n in JOINT_NAMES])
    rot = np.array([m.joint(LWR_PREFIX + n).dofadr[0] for n in MOTOR_NAMES])
    qlink = np.array([m.joint(LWR_PREFIX + n).qposadr[0] for n in JOINT_NAMES])
    qrot = np.array([m.joint(LWR_PREFIX + n).qposadr[0] for n in MOTOR_NAMES])
    for _ in range(3):
        mujoco.mj_resetData(m, d)
        q = rng.uniform(-1, 1, N)
        d.qpos[qlink] = q
        d.qpos[qrot] = q + 1e-3 * rng.normal(size=N)
        d.qvel[:] = rng.normal(size=m.nv)
        mujoco.mj_forward(m, d)
        tau_s = K_ * (d.qpos[qrot] - d.qpos[qlink]) + D_ * (d.qvel[rot] - d.qvel[link])
        np.testing.assert_allclose(d.qfrc_passive[link], tau_s, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(d.qfrc_passive[rot], -tau_s, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(d.qfrc_passive[:6], 0.0)  # nothing acts on the base


# ---------------------------------------------------------- the flexible plant
@pytest.fixture(scope="module")
def flex_run(traced_run):
    scn = load_scenario(SCENARIO_DIR / "paper_sim_jt_flex.yaml").model_copy(update={"duration_s": 2.0})
    assert scn.arm.joints == "flexible"
    run = traced_run(scn)
    assert run.result.status == "ok"
    return run


def test_flex_run_has_no_mujoco_warnings(flex_run):
    assert flex_run.setup.plant.warnings() == []
    summary = summarize(flex_run.setup.scenario, flex_run.setup, flex_run.trace, flex_run.result)
    assert summary["mujoco_warnings"] == []
    assert summary["joints"] == "flexible"


def test_torque_sensor_is_spring_torque(flex_run, flex_mj):
    K_ = np.array([_tendon_coef(flex_mj, LWR_PREFIX + s)[0] for s in SPRING_NAMES])  # own compile
    tr = flex_run.trace
    theta, q, tau_s = joint_columns(tr, "theta"), joint_columns(tr, "q"), joint_columns(tr, "tau_sensor")
    assert np.abs(tau_s).max() > 1e-3  # the move has started loading the springs
    np.testing.assert_allclose(tau_s, K_ * (theta - q), rtol=1e-12, atol=1e-15)


def test_plant_sensor_matches_mujoco_spring_force(flex_run):
    # At the plant's final state: the sensor is the spring part of the link's passive force.
    plant = flex_run.setup.plant
    m, d = plant.model, plant.data
    mujoco.mj_forward(m, d)
    meas = plant.sense()
    _, D_, _ = _xml_springs()
    link = [m.joint(LWR_PREFIX + n).dofadr[0] for n in JOINT_NAMES]
    spring = d.qfrc_passive[link] - D_ * (meas.thetad_radps - meas.qd_radps)
    np.testing.assert_allclose(meas.tau_sensor_Nm, spring, rtol=1e-9, atol=1e-12)


def test_flex_run_conserves_momentum(flex_run):
    # The rotors' armature adds no base coupling, so the link-side momentum is conserved.
    s = summarize(flex_run.setup.scenario, flex_run.setup, flex_run.trace, flex_run.result)
    assert s["momentum"]["relative_linear_drift"] < 1e-6
    assert s["momentum"]["relative_angular_drift"] < 1e-6


# ---------------------------------------------------------- the joint-torque loop
def test_torque_loop_law_and_saturation():
    loop = JointTorqueLoop(kt=2.0, dt_s=0.01, limit_Nm=np.array([10.0, 10.0, 1.0]))
    tau_d, tau_s, tau_s_dot = np.array([3.0, -4.0, 2.0]), np.array([1.0, -1.0, 0.0]), np.array([50.0, 0.0, 0.0])
    expected = tau_d + 2.0 * (tau_d - tau_s) - 0.01 * tau_s_dot  # [6.5, -10, 6]
    np.testing.assert_allclose(loop(tau_d, tau_s, tau_s_dot), np.clip(expected, -10.0, [10.0, 10.0, 1.0]))


@pytest.mark.parametrize("link_armature", [1e4, 0.0], ids=["clamped_link", "free_link"])
def test_torque_loop_steady_state_through_the_spring(link_armature):
    """Loop + eq. 17-18 at steady state: with theta'' = q'' (rigid co-motion) the rotor
    needs tau_m = (1 + B / I_link) tau_s, and the loop gives tau_m = tau_d + k_t (tau_d - tau_s),
    so tau_s = tau_d (1 + k_t) / (1 + k_t + B / I_link): tau_d on a clamped link."""
    kt, dts, tau_d = 2.0, 0.012, 5.0
    m = mujoco.MjModel.from_xml_string(ONE_JOINT.format(B=B, I=I, K=K, D=D, IA=link_armature))
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    d = mujoco.MjData(m)
    loop = JointTorqueLoop(kt, dts, np.array([100.0]))
    for _ in range(600):  # 0.6 s at 1 kHz: the transients (~20 ms) are long gone
        tau_s = K * (d.qpos[0] - d.qpos[1])
        d.ctrl[:] = loop(np.array([tau_d]), np.array([tau_s]), np.array([K * (d.qvel[0] - d.qvel[1])]))
        mujoco.mj_step(m, d)
    expected = tau_d * (1 + kt) / (1 + kt + B / (I + link_armature))
    assert K * (d.qpos[0] - d.qpos[1]) == pytest.approx(expected, rel=1e-6)
