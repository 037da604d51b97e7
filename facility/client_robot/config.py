"""``facility.client_robot``: where the client's KUKA stands and how the mockup sits on its flange.

Used only when the scenario has a ``client:`` block and ``plant: facility``; without a
client the lab has no second robot (facility.client_robot.mockup attaches it on demand).

Defaults (docs/contact.md, facility section): the servicer's KUKA at its client home
(facility.plants.facility.KUKA_HOME_CLIENT_DEG: the keyframe home with A6 at -90 deg, so
the servicer's x axis, along which the default client lies, is the lab's +y, horizontal)
puts the default client (ClientCfg: COM 1.2 m ahead in x, 0.78 m up the arm axis) at
about (1.95, 1.20, 1.27) m in the lab. The client's KUKA stands on the floor facing the
servicer's workspace (yaw -90 deg: its x axis along lab -y) at (1.95, 3.41, 0) m: 1.61 m
(its home flange reach, kuka.xml) + 0.60 m (the mount) behind that point, so at the
client's start its joints sit near its own keyframe home.
"""

from __future__ import annotations

import math

from pydantic import Field, field_validator

from facility.validation import Strict, is_rigid_body_inertia
from facility.validation import vector as _vec

__all__ = ["ClientRobotCfg", "MockupCfg"]

_S = math.sqrt(0.5)


class MockupCfg(Strict):
    """The client mockup on the client KUKA's flange: a physical body with its own mass and inertia."""

    # An aluminium frame of the client's outer size (40 x 40 mm profile at ~1.5 kg/m, 12
    # edges of the 1.10 x 0.95 x 1.22 m box: 13 m, ~20 kg) with the front plate, the handle
    # and the sensor adapter (~10 kg): 30 kg, a plausible engineering value, a quarter of the
    # KR 120's 120 kg rated payload (its static moment at the 0.6 m mount, 177 N m, is below
    # the rated payload's 280 N m at A5 in kuka.xml's header, far inside A5's 1200 N m drive).
    mass_kg: float = Field(30.0, gt=0.0, le=120.0, allow_inf_nan=False, description="mockup mass [kg]; at most the KR 120's rated payload, 120 kg")
    com_m: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="mockup COM in the client frame [m] (the frame of client: plate_pos_m, handle_pos_m); within 1 m")
    inertia_kgm2: tuple[float, float, float] | None = Field(None, description="principal inertia about the mockup COM, client axes [kg m^2]; null: that of a frame of 12 uniform edges of the client's box (facility.client_robot.mockup.edge_frame_inertia)")

    _c = field_validator("com_m", mode="before")(_vec(3, at_most=1.0))
    _i = field_validator("inertia_kgm2", mode="before")(_vec(3, positive=True, at_most=1e3))

    @field_validator("inertia_kgm2")
    @classmethod
    def _physical(cls, v):
        if v is not None and not is_rigid_body_inertia(v):
            raise ValueError(f"inertia_kgm2 {list(v)} violates the triangle inequality: no rigid body has it")
        return v


class ClientRobotCfg(Strict):
    """The client's KUKA (the same kuka.xml as the servicer's) and the mockup it carries (facility plant with a client)."""

    base_pos_m: tuple[float, float, float] = Field((1.95, 3.41, 0.0), description="the client KUKA's base (kuka_base) in the lab [m]; within 6 m of the lab origin (the floor's half size)")
    base_yaw_deg: float = Field(-90.0, ge=-360.0, le=360.0, allow_inf_nan=False, description="its rotation about the lab's z axis [deg] (the base stands on the floor, z up); -90: its x axis along lab -y, facing the servicer's workspace")
    # Default mount: the client frame 0.60 m out along the flange z (the box's half depth
    # 0.55 m + a 0.05 m sensor and adapter stack), turned +90 deg about flange y so that
    # client -x (the plate's face) points along the flange z, away from the robot.
    mount_pos_m: tuple[float, float, float] = Field((0.0, 0.0, 0.60), description="the client frame's origin in the flange frame (attachment_site, z out of the flange) [m]; within 2 m")
    mount_quat_wxyz: tuple[float, float, float, float] = Field((_S, 0.0, _S, 0.0), description="the client frame's orientation in the flange frame, wxyz; default: +90 deg about flange y (client -x along flange z)")
    kuka_home_deg: tuple[float, ...] | None = Field(None, description="the warm start [deg] of the IK that puts the client KUKA where the mockup renders the client's initial pose (it picks the branch, e.g. A6's turn); null: kuka.xml's keyframe home")
    mockup: MockupCfg = MockupCfg()

    _b = field_validator("base_pos_m", mode="before")(_vec(3, at_most=6.0))
    _m = field_validator("mount_pos_m", mode="before")(_vec(3, at_most=2.0))
    _q = field_validator("mount_quat_wxyz", mode="before")(_vec(4))
    _h = field_validator("kuka_home_deg", mode="before")(_vec(6, at_most=3600.0))

    @field_validator("mount_quat_wxyz")
    @classmethod
    def _unit(cls, v):
        norm = math.hypot(*v)
        if abs(norm - 1.0) > 1e-6:
            raise ValueError(f"expected a unit quaternion, norm is {norm:.6g}")
        return v
