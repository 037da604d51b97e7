"""The ``faults:`` list of a scenario: one pydantic model per fault type.

Every entry has a ``type`` (the discriminator). Faults that act over time have a window:
``t_s`` (start, default 0) and ``duration_s`` (default: until the end of the run).
Joints are 1-based, ``joints: [2, 4]``; the default is all seven. Units are the ones an
engineer reads on a data sheet (deg, deg/s, Nm, N); the injector converts to SI.

Checks that need the rest of the scenario (torque-sensor faults need flexible joints,
KUKA faults need the facility plant, a window must start inside the run, a perturbed
satellite inertia must stay physical) run in ``check_faults_against_scenario``, which
``Scenario.faults`` calls with the fields validated before it.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Union

from pydantic import AfterValidator, Discriminator, Field, Tag, ValidationInfo, field_validator, model_validator

from facility.validation import Strict, finite_numbers, is_rigid_body_inertia

__all__ = [
    "N_LWR_JOINTS",
    "EncoderNoiseFault",
    "TorqueSensorNoiseFault",
    "EncoderQuantizationFault",
    "TorqueSensorQuantizationFault",
    "TorqueSensorFrozenFault",
    "TorqueSensorDropoutFault",
    "KukaCommandDropFault",
    "KukaCommandDelayFault",
    "JointBrakeFault",
    "ModelMismatchFault",
    "EeWrenchFault",
    "FtNoiseFault",
    "FtBiasFault",
    "FaultCfg",
    "FaultList",
    "FAULT_TYPES",
    "TORQUE_SENSOR_FAULTS",
    "KUKA_FAULTS",
    "check_faults_against_scenario",
]

N_LWR_JOINTS = 7


class _Windowed(Strict):
    """Common fields of faults that act over a time window."""

    t_s: float = Field(0.0, ge=0, le=1e6, allow_inf_nan=False, description="start of the fault [s]")
    duration_s: float | None = Field(None, gt=0, le=1e6, allow_inf_nan=False, description="length of the fault [s]; null: until the end of the run")


class _Joints(_Windowed):
    joints: tuple[int, ...] | None = Field(None, description="LWR joints affected, 1-based (e.g. [2, 4]); null: all seven")

    @field_validator("joints", mode="before")
    @classmethod
    def _one_based(cls, v):
        if v is None:
            return v
        if not isinstance(v, (list, tuple)) or not v:
            raise ValueError("expected a non-empty list of joint numbers 1..7")
        for j in v:
            if isinstance(j, bool) or not isinstance(j, int) or not 1 <= j <= N_LWR_JOINTS:
                raise ValueError(f"joints are numbered 1..{N_LWR_JOINTS}, got {j!r}")
        if len(set(v)) != len(v):
            raise ValueError(f"joint numbers repeat: {list(v)}")
        return tuple(v)

    def joint_indices(self) -> tuple[int, ...]:
        """The affected joints, 0-based."""
        return tuple(range(N_LWR_JOINTS)) if self.joints is None else tuple(j - 1 for j in self.joints)


Encoders = Literal["link", "motor", "both"]


class EncoderNoiseFault(_Joints):
    """White Gaussian noise and a constant bias on the LWR's position encoders (link side q, motor side theta) and velocity estimates (qd, theta')."""

    type: Literal["encoder_noise"]
    encoders: Encoders = Field("both", description="which encoders: link (q, qd), motor (theta, theta'; flexible joints only) or both")
    position_std_deg: float = Field(0.0, ge=0, le=10, allow_inf_nan=False, description="standard deviation of the position noise [deg]")
    position_bias_deg: float = Field(0.0, ge=-90, le=90, allow_inf_nan=False, description="constant position offset [deg]")
    velocity_std_deg_s: float = Field(0.0, ge=0, le=1000, allow_inf_nan=False, description="standard deviation of the velocity-estimate noise [deg/s]")
    velocity_bias_deg_s: float = Field(0.0, ge=-1000, le=1000, allow_inf_nan=False, description="constant velocity-estimate offset [deg/s]")

    @model_validator(mode="after")
    def _does_something(self):
        if not (self.position_std_deg or self.position_bias_deg or self.velocity_std_deg_s or self.velocity_bias_deg_s):
            raise ValueError("every std and bias is 0: the fault would do nothing")
        return self


class TorqueSensorNoiseFault(_Joints):
    """White Gaussian noise and a constant bias on the joint torque sensors (flexible joints)."""

    type: Literal["torque_sensor_noise"]
    std_Nm: float = Field(0.0, ge=0, le=1000, allow_inf_nan=False, description="standard deviation of the noise [Nm]")
    bias_Nm: float = Field(0.0, ge=-1000, le=1000, allow_inf_nan=False, description="constant offset [Nm]")

    @model_validator(mode="after")
    def _does_something(self):
        if not (self.std_Nm or self.bias_Nm):
            raise ValueError("std_Nm and bias_Nm are 0: the fault would do nothing")
        return self


class EncoderQuantizationFault(_Joints):
    """Position encoders read whole multiples of a resolution (give resolution_deg or counts_per_rev)."""

    type: Literal["encoder_quantization"]
    encoders: Encoders = Field("both", description="which encoders: link (q), motor (theta; flexible joints only) or both")
    resolution_deg: float | None = Field(None, gt=0, le=10, allow_inf_nan=False, description="one count [deg]")
    counts_per_rev: int | None = Field(None, ge=36, le=2 ** 40, description="counts per revolution (resolution = 360 / counts_per_rev deg)")

    @model_validator(mode="after")
    def _one_resolution(self):
        if (self.resolution_deg is None) == (self.counts_per_rev is None):
            raise ValueError("give exactly one of resolution_deg or counts_per_rev")
        return self

    @property
    def step_deg(self) -> float:
        return self.resolution_deg if self.resolution_deg is not None else 360.0 / self.counts_per_rev


class TorqueSensorQuantizationFault(_Joints):
    """Torque sensors read whole multiples of a resolution (flexible joints)."""

    type: Literal["torque_sensor_quantization"]
    resolution_Nm: float = Field(gt=0, le=100, allow_inf_nan=False, description="one count [Nm]")


class TorqueSensorFrozenFault(_Joints):
    """A stuck torque-sensor channel: from t_s it keeps reading the value it had at t_s (flexible joints)."""

    type: Literal["torque_sensor_frozen"]


class TorqueSensorDropoutFault(_Joints):
    """A dead torque-sensor channel: it reads 0 Nm (flexible joints)."""

    type: Literal["torque_sensor_dropout"]


class KukaCommandDropFault(_Windowed):
    """KUKA command packets lost in the window: the KUKA keeps the last one it got (facility plant)."""

    type: Literal["kuka_command_drop"]
    probability: float = Field(1.0, gt=0, le=1, allow_inf_nan=False, description="chance that a packet in the window is lost (1: every packet)")


class KukaCommandDelayFault(_Windowed):
    """Extra transport delay of the KUKA commands in the window (facility plant)."""

    type: Literal["kuka_command_delay"]
    extra_periods: int = Field(ge=1, le=50, description="extra delay in KUKA command periods")


class JointBrakeFault(_Joints):
    """A locked LWR joint: a brake (MuJoCo dry friction) on the motor rotor (flexible) or the link (rigid), released at the end of the window."""

    type: Literal["joint_brake"]
    holding_torque_Nm: float | None = Field(None, gt=0, le=1e5, allow_inf_nan=False, description="brake holding torque [Nm]; null: twice each joint's torque limit")


class ModelMismatchFault(Strict):
    """The flight software's model differs from the plant (scale factors); the plant stays nominal. For the whole run."""

    type: Literal["model_mismatch"]
    satellite_mass_scale: float = Field(1.0, ge=0.01, le=10, allow_inf_nan=False, description="controller's satellite mass / true mass [-]")
    satellite_inertia_scale: float | tuple[float, float, float] = Field(1.0, description="controller's satellite inertia / true, one factor or one per principal axis [-]")
    link_mass_scale: float | tuple[float, ...] = Field(1.0, description="controller's LWR link mass / true, one factor or one per link (7); scales the link's inertia with it [-]")
    tool_mass_scale: float = Field(1.0, ge=0.0, le=10, allow_inf_nan=False, description="controller's tool (arm.tool) mass / true, scales its inertia with it; 0: the flight software does not know the tool [-]")

    @field_validator("satellite_inertia_scale", "link_mass_scale", mode="before")
    @classmethod
    def _scales(cls, v, info: ValidationInfo):
        n = 3 if info.field_name == "satellite_inertia_scale" else N_LWR_JOINTS
        if isinstance(v, (list, tuple)):
            v = finite_numbers(v, n, positive=True)
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"expected a positive factor or a list of {n}, got {v!r}")
        else:
            v = finite_numbers([v], 1, positive=True)[0]
        vals = v if isinstance(v, tuple) else (v,)
        if max(vals) > 10 or min(vals) < 0.01:
            raise ValueError(f"scale factors are 0.01..10 (beyond that it is not a mismatch), got {list(vals)}")
        return v

    @model_validator(mode="after")
    def _does_something(self):
        vals = [self.satellite_mass_scale, self.tool_mass_scale]
        for v in (self.satellite_inertia_scale, self.link_mass_scale):
            vals += list(v) if isinstance(v, tuple) else [v]
        if all(x == 1.0 for x in vals):
            raise ValueError("every scale factor is 1: the model would not differ")
        return self

    def inertia_scales(self) -> tuple[float, float, float]:
        s = self.satellite_inertia_scale
        return s if isinstance(s, tuple) else (s, s, s)

    def link_scales(self) -> tuple[float, ...]:
        s = self.link_mass_scale
        return s if isinstance(s, tuple) else (s,) * N_LWR_JOINTS


class EeWrenchFault(_Windowed):
    """A step wrench on the LWR's tool (the tool body with arm.tool, else link 7) at the tool point, inertial axes, for the window (both plants)."""

    type: Literal["ee_wrench"]
    force_N: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="force at the tool point, inertial axes [N]; each within +-1e4")
    torque_Nm: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="torque, inertial axes [Nm]; each within +-1e4")

    _v = field_validator("force_N", "torque_Nm", mode="before")(lambda v: finite_numbers(v, 3, at_most=1e4))

    @model_validator(mode="after")
    def _does_something(self):
        if not any(self.force_N) and not any(self.torque_Nm):
            raise ValueError("force_N and torque_Nm are zero: the fault would do nothing")
        return self


class FtNoiseFault(_Windowed):
    """White Gaussian noise on the wrist F/T sensor's six channels (needs arm.tool with ft_sensor; facility plant)."""

    type: Literal["ft_noise"]
    sensor: Literal["wrist", "client"] = Field("wrist", description="which F/T sensor: the LWR's wrist sensor, or the client KUKA's flange sensor (facility with client:)")
    force_std_N: float = Field(0.0, ge=0, le=1000, allow_inf_nan=False, description="standard deviation of each force channel [N]")
    torque_std_Nm: float = Field(0.0, ge=0, le=100, allow_inf_nan=False, description="standard deviation of each torque channel [Nm]")

    @model_validator(mode="after")
    def _does_something(self):
        if not (self.force_std_N or self.torque_std_Nm):
            raise ValueError("force_std_N and torque_std_Nm are 0: the fault would do nothing")
        return self


class FtBiasFault(_Windowed):
    """A constant offset on the wrist F/T sensor's readings, sensor frame (needs arm.tool with ft_sensor; facility plant)."""

    type: Literal["ft_bias"]
    sensor: Literal["wrist", "client"] = Field("wrist", description="which F/T sensor: the LWR's wrist sensor, or the client KUKA's flange sensor (facility with client:)")
    force_N: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="force offset, sensor axes [N]; each within +-1e3")
    torque_Nm: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="torque offset, sensor axes [Nm]; each within +-1e2")

    _f = field_validator("force_N", mode="before")(lambda v: finite_numbers(v, 3, at_most=1e3))
    _t = field_validator("torque_Nm", mode="before")(lambda v: finite_numbers(v, 3, at_most=1e2))

    @model_validator(mode="after")
    def _does_something(self):
        if not any(self.force_N) and not any(self.torque_Nm):
            raise ValueError("force_N and torque_Nm are zero: the fault would do nothing")
        return self


_FAULT_CLASSES = (EncoderNoiseFault, TorqueSensorNoiseFault, EncoderQuantizationFault, TorqueSensorQuantizationFault,
                  TorqueSensorFrozenFault, TorqueSensorDropoutFault, KukaCommandDropFault, KukaCommandDelayFault,
                  JointBrakeFault, ModelMismatchFault, EeWrenchFault, FtNoiseFault, FtBiasFault)
FAULT_TYPES = tuple(c.model_fields["type"].annotation.__args__[0] for c in _FAULT_CLASSES)
TORQUE_SENSOR_FAULTS = ("torque_sensor_noise", "torque_sensor_quantization", "torque_sensor_frozen", "torque_sensor_dropout")
KUKA_FAULTS = ("kuka_command_drop", "kuka_command_delay")
FT_FAULTS = ("ft_noise", "ft_bias")

def _fault_tag(v):
    return v.get("type") if isinstance(v, dict) else getattr(v, "type", None)


# A callable discriminator, so an unknown or missing type gets its own error (the YAML
# loader's generic union-tag messages name the controller types).
FaultCfg = Annotated[
    Union[tuple(Annotated[c, Tag(t)] for c, t in zip(_FAULT_CLASSES, FAULT_TYPES))],  # type: ignore[valid-type]
    Discriminator(_fault_tag, custom_error_type="fault_type",
                  custom_error_message=f"unknown or missing fault type; choose one of {sorted(FAULT_TYPES)}"),
]


def _overlapping_brakes(faults: tuple) -> list[str]:
    """Two brakes on one joint at once: the first release would free the joint the other
    still holds. Refused (give one brake the union of the windows instead)."""
    brakes = [(i, f) for i, f in enumerate(faults) if f.type == "joint_brake"]
    out = []
    for n, (i, a) in enumerate(brakes):
        for j, b in brakes[n + 1:]:
            common = set(a.joints or range(1, N_LWR_JOINTS + 1)) & set(b.joints or range(1, N_LWR_JOINTS + 1))
            a_end = math.inf if a.duration_s is None else a.t_s + a.duration_s
            b_end = math.inf if b.duration_s is None else b.t_s + b.duration_s
            if common and a.t_s < b_end and b.t_s < a_end:
                out.append(f"faults.{j} (joint_brake): overlaps faults.{i} on joint(s) {sorted(common)}; "
                           "give one brake the whole window")
    return out


def check_faults_against_scenario(faults: tuple, info: ValidationInfo) -> tuple:
    """Checks of the fault list against the scenario fields validated before it."""
    data = info.data
    problems = []
    joints = data.get("arm").joints if data.get("arm") is not None else None
    plant = data.get("plant")
    duration = data.get("duration_s")
    for i, f in enumerate(faults):
        where = f"faults.{i} ({f.type})"
        if f.type in TORQUE_SENSOR_FAULTS and joints == "rigid":
            problems.append(f"{where}: torque-sensor faults need flexible joints (arm.joints: flexible); "
                            "on rigid joints the model has no torque sensor the control uses")
        if getattr(f, "encoders", None) == "motor" and joints == "rigid":
            problems.append(f"{where}: encoders: motor needs flexible joints; rigid joints have only the link encoder")
        if f.type in KUKA_FAULTS and plant is not None and plant != "facility":
            problems.append(f"{where}: KUKA faults need plant: facility (the {plant} plant has no KUKA)")
        if f.type in FT_FAULTS and f.sensor == "client":
            if data.get("client") is None:
                problems.append(f"{where}: sensor: client needs a client (the client: block) on the facility")
        elif f.type in FT_FAULTS:
            arm = data.get("arm")
            if arm is not None and (arm.tool is None or not arm.tool.ft_sensor):
                problems.append(f"{where}: F/T-sensor faults need the wrist F/T sensor (arm.tool with ft_sensor: true)")
            if plant is not None and plant != "facility":
                problems.append(f"{where}: F/T-sensor faults need plant: facility (the F/T sensors are read there)")
        if f.type == "model_mismatch" and f.tool_mass_scale != 1.0 and data.get("arm") is not None \
                and (data["arm"].tool is None or data["arm"].tool.mass_kg == 0.0):
            problems.append(f"{where}: tool_mass_scale needs a tool with mass (arm.tool.mass_kg > 0)")
        if isinstance(f, _Windowed) and duration is not None and f.t_s >= duration:
            problems.append(f"{where}: t_s = {f.t_s:g} s is not before the end of the run ({duration:g} s): "
                            "the fault would never act")
        if f.type == "model_mismatch" and data.get("satellite") is not None:
            a, b, c = (x * s for x, s in zip(data["satellite"].inertia_kgm2, f.inertia_scales()))
            if not is_rigid_body_inertia((a, b, c)):
                problems.append(f"{where}: the scaled satellite inertia ({a:g}, {b:g}, {c:g}) violates the "
                                "triangle inequality: no rigid body has it")
    problems += _overlapping_brakes(faults)
    if sum(f.type == "model_mismatch" for f in faults) > 1:
        problems.append("faults: at most one model_mismatch entry (combine its scale factors)")
    if problems:
        raise ValueError("; ".join(problems))
    return faults


FaultList = Annotated[tuple[FaultCfg, ...], AfterValidator(check_faults_against_scenario)]
