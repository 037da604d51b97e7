"""The scenario schema: one typed model of a run (pydantic), validated block by block.

Unknown keys are rejected, vectors are length-checked, physical ranges are checked. The
YAML side (line numbers, ``extends``, ``--set``) is facility/scenario/loader.py.
"""

from __future__ import annotations

import os
from typing import Literal

from pydantic import Field, field_validator, model_validator

from facility.client.config import ClientCfg
from facility.client_robot.config import ClientRobotCfg
from facility.passivity.config import PassivityCfg
from facility.faults.config import FaultList
from facility.run_folder import SafeName
from facility.safety.config import SafetyCfg
from facility.scenario.controller import ControllerCfg
from facility.tool.config import ToolCfg
from facility.validation import Strict, is_rigid_body_inertia, unit_quaternion
from facility.validation import vector as _vec

__all__ = ["Scenario", "TRACE_ROW_BYTES"]


class SatelliteCfg(Strict):
    """The servicer satellite (paper Table 1)."""

    mass_kg: float = Field(150.0, ge=1.0, le=1e6, allow_inf_nan=False, description="satellite mass [kg]; 1 (a CubeSat) to 1e6 (twice the ISS)")
    inertia_kgm2: tuple[float, float, float] = Field(
        (38.0, 20.0, 23.0), description="principal inertia about the satellite COM [kg m^2]"
    )

    _v = field_validator("inertia_kgm2", mode="before")(_vec(3, positive=True, at_most=1e9))

    @model_validator(mode="after")
    def _physical(self):
        if not is_rigid_body_inertia(self.inertia_kgm2):
            raise ValueError(f"inertia_kgm2 {self.inertia_kgm2} violates the triangle inequality")
        return self


class MountCfg(Strict):
    """Pose of the LWR base in the satellite COM frame."""

    pos_m: tuple[float, float, float] = Field((0.0, 0.0, 0.59), description="position [m]; within 10 m of the COM (the arm sits on the satellite)")
    quat_wxyz: tuple[float, float, float, float] = Field((1.0, 0.0, 0.0, 0.0), description="orientation, wxyz")

    _p = field_validator("pos_m", mode="before")(_vec(3, at_most=10.0))
    _q = field_validator("quat_wxyz", mode="before")(_vec(4))

    _unit = field_validator("quat_wxyz")(unit_quaternion)


class FrictionCfg(Strict):
    """Joint friction (hardware only; zero in orbit), on the motor side for flexible joints."""

    model: Literal["mujoco_frictionloss", "stribeck"] = Field(
        "mujoco_frictionloss", description="mujoco_frictionloss: MuJoCo's soft friction constraint (a held joint "
        "creeps); stribeck: Stribeck curve with a discrete-time stick that holds below breakaway (facility/friction.py)")
    coulomb_Nm: tuple[float, ...] = Field((0.0,) * 7, description="Coulomb friction per joint [Nm]")
    viscous_Nms_per_rad: tuple[float, ...] = Field((0.0,) * 7, description="viscous friction per joint [Nm s/rad]")
    # Defaults: plausible engineering values for harmonic-drive gears (docs/models.md): static
    # friction 10-50 % above Coulomb and a Stribeck velocity of order 0.01 rad/s (Armstrong-
    # Helouvry, Dupont, Canudas de Wit, Automatica 1994, the friction survey). Not an LWR identification.
    breakaway_ratio: float = Field(1.3, ge=1.0, le=5.0, allow_inf_nan=False, description="stribeck: breakaway (static) over Coulomb friction [-]")
    stribeck_velocity_radps: float = Field(0.01, gt=0, le=10.0, allow_inf_nan=False, description="stribeck: Stribeck velocity [rad/s]")

    _c = field_validator("coulomb_Nm", "viscous_Nms_per_rad", mode="before")(_vec(7, nonneg=True))


class TorqueLoopCfg(Strict):
    """LWR joint-torque loop on flexible joints: tau_m = tau_d + kt (tau_d - tau_s) - dt tau_s'."""

    kt: float = Field(2.0, ge=0, allow_inf_nan=False, description="torque feedback gain [-]")
    dt_s: float = Field(0.012, ge=0, allow_inf_nan=False, description="torque-derivative gain [s]")


class ArmCfg(Strict):
    """The LWR: initial configuration and joint model."""

    q0_deg: tuple[float, ...] = Field((0.0, -40.0, 0.0, 90.0, 0.0, -40.0, 0.0), description="initial joint positions [deg]")
    joints: Literal["rigid", "flexible"] = Field("rigid", description="joint model: rigid or flexible (eq. 17-18)")
    stiffness_Nm_per_rad: tuple[float, ...] | None = Field(None, description="K_m per joint [Nm/rad]; default lwr.xml")
    damping_Nms_per_rad: tuple[float, ...] | None = Field(None, description="D_m per joint [Nm s/rad]; default lwr.xml")
    rotor_inertia_kgm2: tuple[float, ...] | None = Field(None, description="B per joint [kg m^2]; default lwr.xml")
    torque_loop: TorqueLoopCfg = TorqueLoopCfg()
    friction: FrictionCfg = FrictionCfg()
    tool: ToolCfg | None = Field(None, description="a tool (payload) on the flange behind a wrist F/T sensor, in the plant, the flight software's model and the gravity compensation; null: none (the paper's runs)")

    _q0 = field_validator("q0_deg", mode="before")(_vec(7, at_most=3600.0))
    _k = field_validator("stiffness_Nm_per_rad", "rotor_inertia_kgm2", mode="before")(_vec(7, positive=True))
    _d = field_validator("damping_Nms_per_rad", mode="before")(_vec(7, nonneg=True))


class WaypointCfg(Strict):
    """A tool pose reached at t_s, as offsets from the start pose (inertial frame)."""

    t_s: float = Field(ge=0, allow_inf_nan=False, description="time the pose is reached [s]")
    pos_offset_m: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="position offset [m]; within 10 m (the LWR reaches 1.2 m)")
    euler321_deg: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="[psi, theta, phi] applied in the inertial frame [deg]")

    _v = field_validator("pos_offset_m", mode="before")(_vec(3, at_most=10.0))
    _e = field_validator("euler321_deg", mode="before")(_vec(3, at_most=3600.0))


class TrajectoryCfg(Strict):
    """Minimum-jerk, rest-to-rest segments between waypoints."""

    waypoints: tuple[WaypointCfg, ...] = Field(description="at least one waypoint, times increasing")
    relative_to: Literal["client_handle"] | None = Field(None, description="null: offsets from the start tool pose in the inertial frame; client_handle: the tool pose relative to the client's grasp handle, offsets in the handle's axes, carried along by the handle's measured pose (as a camera gives it; needs client:)")
    hold_at_capture: bool | None = Field(None, description="when the gripper closes, hold the tool's measured pose from that cycle on (relative to the handle with relative_to, else inertial; zero twist and acceleration; controllers/capture_hold.py, docs/contact.md); null: on when client.gripper is given; true needs client.gripper")

    @field_validator("waypoints")
    @classmethod
    def _increasing(cls, v):
        times = [w.t_s for w in v]
        if not times:
            raise ValueError("expected at least one waypoint")
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError(f"waypoint times must increase strictly, got {times}")
        return v


class KukaServoCfg(Strict):
    """The KUKA's joint position servo: PD + integral + velocity and model feed-forward."""

    bandwidth_hz: float = Field(15.0, gt=0, le=100, allow_inf_nan=False, description="closed-loop bandwidth of each axis [Hz]")
    damping_ratio: float = Field(1.0, gt=0, allow_inf_nan=False, description="damping ratio of each axis [-]")
    # At least one 1 ms control period: a plausible engineering floor far below any
    # industrial position loop's integral time (default 0.2 s); it keeps ki = kp / T_i finite
    # (a fresh-seed fuzz search found 5e-324 s overflowing it).
    integral_time_s: float = Field(0.2, ge=1e-3, allow_inf_nan=False, description="integral time constant [s]; at least 1 ms")


class FacilityCfg(Strict):
    """The emulated facility (used when plant: facility)."""

    kuka_period_cycles: int = Field(4, ge=1, le=50, description="KUKA command period in control cycles of dt_s, any whole number 1..50; the real interfaces: KUKA RSI 4 ms (the default at dt_s = 1 ms) or 12 ms, FRI 1 ms")
    kuka_delay_periods: int = Field(0, ge=0, le=10, description="transport delay of a KUKA command, in KUKA command periods")
    kuka_interpolate: bool = Field(True, description="interpolate linearly between delivered KUKA commands")
    kuka_home_deg: tuple[float, ...] | None = Field(None, description="KUKA start configuration [deg]; default: kuka.xml keyframe home")
    kuka_servo: KukaServoCfg = KukaServoCfg()
    # issue 13: the KUKAs render the virtual bodies late by their command path's latency (the
    # interpolating interface's period T at kuka_delay_periods 0: 4.0 ms identified at the RSI's
    # 4 ms, docs/contact.md "What is left of contact_push"); a lead predicts each body's pose that
    # far ahead at its current twist, as a delay-compensating facility would. 0: off.
    kuka_lead_s: float = Field(0.0, ge=0.0, le=0.1, allow_inf_nan=False, description="command both KUKAs (the servicer's and, with a client, the client's) with their virtual body's pose predicted this far ahead at its current twist [s]: a compensation of the command path's latency (identified: the command period at kuka_delay_periods 0, docs/contact.md); 0: the current pose (off). Readable stages only")
    base_integrator: Literal["momentum", "acceleration"] = Field("momentum", description="virtual base: momentum form (default) or acceleration form of eq. 1's first row")
    initial_momentum: tuple[float, ...] = Field((0.0,) * 6, description="kept for old scenarios: the servicer's initial momentum, as the top-level initial_momentum (which both plants use); give one of the two")
    gravity_compensation: bool = Field(True, description="add g(q) for the LWR base's current orientation in the lab")
    feasibility_check: bool = Field(True, description="predict the base motion before the run and refuse runs the KUKA cannot follow")
    wrench_feedback: bool | None = Field(None, description="feed the wrist F/T sensor's compensated wrench into the virtual base integrator (eq. 1 with F_e); null: on when arm.tool has an F/T sensor; false: joint-only integration (F_e = 0)")
    client_robot: ClientRobotCfg = Field(ClientRobotCfg(), description="with a client: the client's KUKA and the mockup on its flange (docs/contact.md, facility section); unused without a client")
    passivity: PassivityCfg = Field(PassivityCfg(), description="with a client: time-domain passivity at the client F/T port (docs/passivity.md); the observer's bookkeeping on by default, the compensation off")
    truth: bool = Field(True, description="run the orbit truth of this facility run in the same command (facility/truth, docs/truth.md): the same scenario on the reference plant with the facility's LWR, controller, reference, client and sensors, the facility's emulation dropped; into RUN/truth/, with the summary's truth block and energy.emulation_energy_J as facility minus truth; false (or facility run --no-truth): the facility run alone")
    kuka_timeout_periods: int = Field(10, ge=1, le=10, description="consecutive KUKA command periods without a delivered command the KUKA tolerates; one more and it stops (SafetyStop kuka_command_timeout). 10, the default and the largest: the default Timeout of KUKA RSI 4.x's ETHERNET object")

    _h = field_validator("initial_momentum", mode="before")(_vec(6, at_most=1e4))
    _k = field_validator("kuka_home_deg", mode="before")(_vec(6, at_most=3600.0))


class MetricsCfg(Strict):
    """How summary windows are chosen."""

    settle_s: float = Field(5.0, ge=0, allow_inf_nan=False, description="time after the last waypoint before the steady window starts [s]")


class Scenario(Strict):
    """A run: which plant, how long, the servicer, the controller and the trajectory."""

    # A file-name-safe name: it names the default run folder runs/<name>-<time>.
    name: SafeName = Field(description="scenario name (used in outputs)")
    description: str = Field("", description="free text")
    plant: Literal["reference", "facility"] = Field("reference", description="reference: free-floating simulation; facility: the emulated lab")
    dt_s: float = Field(0.001, ge=1e-5, le=0.01, allow_inf_nan=False, description="control and physics period [s]")
    duration_s: float = Field(gt=0, le=86400.0, allow_inf_nan=False, description="simulated time [s]; at most a day, and the trace (about 1 kB per cycle) must fit in memory")
    seed: int = Field(0, ge=0, description="random seed of the run: the fault injector's noise and packet-loss draws come from it (same seed, same trace); sweeps set it per case")
    satellite: SatelliteCfg = SatelliteCfg()
    mount: MountCfg = MountCfg()
    arm: ArmCfg = ArmCfg()
    # Before trajectory: its relative_to check reads it.
    client: ClientCfg | None = Field(None, description="a client satellite in the orbit's truth (plant: reference), with contact plate, grasp handle and gripper (docs/contact.md); null: none")
    controller: ControllerCfg
    trajectory: TrajectoryCfg
    facility: FacilityCfg = FacilityCfg()
    metrics: MetricsCfg = MetricsCfg()
    safety: SafetyCfg = SafetyCfg()
    initial_momentum: tuple[float, ...] = Field((0.0,) * 6, description="the servicer's (satellite + arm) momentum at t = 0 [P (N s) x3, L (N m s) x3] about its COM, inertial axes, each within +-1e4, the arm at rest: a tumbling start on both plants (the reference plant's satellite twist gives it, the facility's virtual base starts from it)")

    # Last: its checks read plant, duration_s, satellite and arm (validated before it).
    faults: FaultList = Field((), description="faults injected into the run (docs/reliability.md, Faults); empty: none")

    @field_validator("facility")
    @classmethod
    def _wrench_feedback_needs_the_sensor(cls, v, info):
        arm = info.data.get("arm")
        if v.wrench_feedback and arm is not None and not (arm.tool is not None and arm.tool.ft_sensor):
            raise ValueError("wrench_feedback: true needs the wrist F/T sensor (arm.tool with ft_sensor: true)")
        return v

    @field_validator("facility")
    @classmethod
    def _second_order_rule_needs_a_bumper(cls, v, info):  # issue 13 (facility/passivity/in_flight.py)
        pas, client = getattr(v, "passivity", None), info.data.get("client")
        if pas is not None and pas.rule_in_flight == "second_order" and (client is None or client.bumper is None):
            raise ValueError("passivity.rule_in_flight: second_order needs a port against a bumper (client.bumper): "
                             "the two-body port has no rendered contact point to estimate the stiffness from")
        return v

    @property
    def wrench_feedback(self) -> bool:
        """Whether the facility's virtual base integrates the measured wrist wrench."""
        fb = self.facility.wrench_feedback
        return (self.arm.tool is not None and self.arm.tool.ft_sensor) if fb is None else fb

    _h0 = field_validator("initial_momentum", mode="before")(_vec(6, at_most=1e4))

    @field_validator("initial_momentum")
    @classmethod
    def _one_initial_momentum(cls, v, info):
        fac = info.data.get("facility")
        if fac is not None and any(v) and any(fac.initial_momentum):
            raise ValueError("give the servicer's initial momentum once: initial_momentum, not also facility.initial_momentum")
        return v

    @field_validator("client")
    @classmethod
    def _client_on_the_facility_needs_the_wrist_sensor(cls, v, info):
        arm = info.data.get("arm")
        if v is not None and info.data.get("plant") == "facility" and arm is not None \
                and not (arm.tool is not None and arm.tool.ft_sensor):
            raise ValueError("a client on the facility needs the wrist F/T sensor (arm.tool with ft_sensor: true): "
                             "it measures the contact for the servicer's virtual base")
        return v

    @field_validator("trajectory")
    @classmethod
    def _relative_needs_the_client(cls, v, info):
        if v.relative_to is not None and info.data.get("client", "missing") is None:
            raise ValueError(f"relative_to: {v.relative_to} needs a client (the client: block)")
        client = info.data.get("client")
        if v.hold_at_capture and (client is None or client.gripper is None):
            raise ValueError("hold_at_capture: true needs a gripper (client.gripper)")
        return v

    @property
    def hold_at_capture(self) -> bool:
        """Whether the reference holds the tool's pose once the gripper closes (default: with a gripper)."""
        h = self.trajectory.hold_at_capture
        has_gripper = self.client is not None and self.client.gripper is not None
        return has_gripper if h is None else h

    @property
    def servicer_initial_momentum(self) -> tuple[float, ...]:
        """The servicer's momentum at t = 0 (initial_momentum, or the older facility.initial_momentum)."""
        return self.initial_momentum if any(self.initial_momentum) else self.facility.initial_momentum

    @field_validator("duration_s")
    @classmethod
    def _trace_fits_in_memory(cls, v, info):
        # The trace is held in memory (and journaled); a run whose trace cannot fit would
        # fail hours in, or at once with a huge allocation. Refuse it here instead.
        dt = info.data.get("dt_s")
        if dt is None:
            return v
        need = v / dt * TRACE_ROW_BYTES * 1.5  # rows, plus writing trace.parquet at the end
        have = _physical_memory_bytes()
        if have and need > have:
            raise ValueError(f"{v:g} s at dt_s {dt:g} s is {v / dt:.3g} cycles; its trace needs about "
                             f"{need / 2**30:.3g} GiB of memory, this machine has {have / 2**30:.3g} GiB: "
                             "split the run or raise dt_s")
        return v


# Bytes of one trace row, an upper bound (the facility's flexible-joint row is 840 bytes).
TRACE_ROW_BYTES = 1024


def _physical_memory_bytes() -> int | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None
