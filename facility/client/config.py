"""The ``client:`` block of a scenario: the client satellite, its contact and the gripper.

Absent (the default, the paper's runs): no client body, no contact, no client columns,
the orbit's scene exactly as before. Present: facility.client.model builds the client in
the reference plant's scene from ``ClientCfg.params()``.
"""

from __future__ import annotations


from pydantic import Field, field_validator, model_validator

from facility.client.bumper_config import BumperCfg
from facility.client.model import GRASP_TARGETS
from facility.validation import Strict, is_rigid_body_inertia, unit_quaternion
from facility.validation import vector as _vec

__all__ = ["ClientCfg", "ContactCfg", "GripperCfg"]


class ContactCfg(Strict):
    """Contact between the servicer's probe (arm.tool.probe_radius_m) and the client's plate (docs/contact.md)."""

    timeconst_s: float = Field(0.002, ge=0.0, le=1.0, allow_inf_nan=False, description="MuJoCo solref time constant [s]; MuJoCo raises it to 2 dt_s if smaller (the stiffest contact a step of dt_s resolves; docs/contact.md)")
    dampratio: float = Field(1.0, gt=0.0, le=10.0, allow_inf_nan=False, description="MuJoCo solref damping ratio [-]; 1: critically damped, the probe does not bounce off")
    friction: float = Field(0.6, ge=0.0, le=2.0, allow_inf_nan=False, description="Coulomb coefficient, steel probe on aluminium plate, dry [-] (docs/contact.md)")


class GripperCfg(Strict):
    """A gripper on the servicer's tool: when to close and what on (a weld switched on at run time)."""

    target: str = Field("client_handle", description=f"the site on the client the gripper closes on; one of {list(GRASP_TARGETS)}")
    grasp_point_m: tuple[float, float, float] = Field((0.0, 0.0, 0.1), description="the gripper's grasp point in the flange frame [m]; within 0.5 m")
    close_at_t_s: float | None = Field(None, ge=0, allow_inf_nan=False, description="close at this time [s]; null: by distance and speed")
    max_distance_m: float | None = Field(None, gt=0, le=1.0, allow_inf_nan=False, description="close when the grasp point is within this distance of the target [m] ...")
    max_speed_mps: float | None = Field(None, gt=0, le=10.0, allow_inf_nan=False, description="... and their relative speed is at most this [m/s]")
    after_t_s: float = Field(0.0, ge=0, allow_inf_nan=False, description="the distance-and-speed condition is armed from this time [s]")

    _g = field_validator("grasp_point_m", mode="before")(_vec(3, at_most=0.5))

    @field_validator("target")
    @classmethod
    def _known(cls, v):
        if v not in GRASP_TARGETS:
            raise ValueError(f"unknown capture target {v!r}; the client has {list(GRASP_TARGETS)}")
        return v

    @model_validator(mode="after")
    def _condition(self):
        if (self.max_distance_m is None) != (self.max_speed_mps is None):
            raise ValueError("give max_distance_m and max_speed_mps together")
        if self.close_at_t_s is None and self.max_distance_m is None:
            raise ValueError("give a capture condition: close_at_t_s, or max_distance_m with max_speed_mps")
        return self


class ClientCfg(Strict):
    """The client satellite: a free rigid body in the orbit's truth (reference plant) with a contact plate and a grasp handle."""

    mass_kg: float = Field(200.0, gt=0.0, le=1e6, allow_inf_nan=False, description="client mass [kg]; default 200 (docs/contact.md)")
    inertia_kgm2: tuple[float, float, float] = Field((40.0, 45.0, 35.0), description="principal inertia about the client COM, client axes [kg m^2]")
    # Default pose: in front of the paper's start pose (q0 of paper_sim_jt), the plate's face
    # 35 mm ahead (+x) of a 20 mm probe at 0.1 m from the flange (our choice, like the scenarios').
    pos_m: tuple[float, float, float] = Field((1.2, 0.0, 0.78), description="initial client COM in the servicer's satellite frame at t = 0 (= inertial) [m]; within 50 m")
    quat_wxyz: tuple[float, float, float, float] = Field((1.0, 0.0, 0.0, 0.0), description="initial client orientation, servicer frame at t = 0, wxyz")
    linvel_mps: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="initial client COM velocity, inertial axes [m/s]; within 10")
    angvel_radps: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="initial client angular velocity, inertial axes [rad/s]; within 10")
    plate_pos_m: tuple[float, float, float] = Field((-0.553, 0.0, 0.0), description="centre of the contact plate, client frame [m] (normal: client x)")
    handle_pos_m: tuple[float, float, float] = Field((-0.628, 0.3, 0.0), description="centre of the grasp handle (site client_handle), client frame [m]")
    contact: ContactCfg = ContactCfg()
    gripper: GripperCfg | None = Field(None, description="a gripper that captures the client; null: none (contact only)")
    bumper: BumperCfg | None = Field(None, description="a bumper fixed in the inertial frame that the client's contact point meets (docs/passivity.md); null: none")

    _i = field_validator("inertia_kgm2", mode="before")(_vec(3, positive=True, at_most=1e9))
    _p = field_validator("pos_m", mode="before")(_vec(3, at_most=50.0))
    _v = field_validator("linvel_mps", "angvel_radps", mode="before")(_vec(3, at_most=10.0))
    _f = field_validator("plate_pos_m", "handle_pos_m", mode="before")(_vec(3, at_most=5.0))
    _q = field_validator("quat_wxyz", mode="before")(_vec(4))

    _unit = field_validator("quat_wxyz")(unit_quaternion)

    @field_validator("inertia_kgm2")
    @classmethod
    def _physical(cls, v):
        if not is_rigid_body_inertia(v):
            raise ValueError(f"inertia_kgm2 {list(v)} violates the triangle inequality: no rigid body has it")
        return v

    def params(self):
        """The client for facility.client.model (ClientParams)."""
        from facility.client.model import ClientParams, ContactParams

        c = self.contact
        return ClientParams(self.mass_kg, tuple(self.inertia_kgm2), tuple(self.plate_pos_m),
                            handle_pos_m=tuple(self.handle_pos_m),
                            contact=ContactParams(c.timeconst_s, c.dampratio, friction=c.friction))
