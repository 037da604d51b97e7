"""``client.bumper``: a linear unilateral spring-damper the client's contact point meets (docs/passivity.md).

Absent (the default): no bumper, no bumper columns, the scene and the trace as before.
"""

from __future__ import annotations

import math

from pydantic import Field, field_validator

from facility.validation import Strict
from facility.validation import vector as _vec

__all__ = ["BumperCfg"]


class BumperCfg(Strict):
    """A bumper fixed in the inertial frame (the reference plant's world): a plane, and a spring-damper normal to it."""

    stiffness_N_per_m: float = Field(..., gt=0.0, le=1e8, allow_inf_nan=False, description="contact stiffness k [N/m]")
    damping_Ns_per_m: float = Field(0.0, ge=0.0, le=1e6, allow_inf_nan=False, description="contact damping c [N s/m]; below critical, 2 sqrt(k m)")
    face_point_m: tuple[float, float, float] = Field(..., description="a point of the bumper's face, inertial frame [m]; within 50 m")
    normal: tuple[float, float, float] = Field(..., description="the face's outward normal (towards the client), inertial axes, unit")
    contact_point_m: tuple[float, float, float] = Field((-0.558, 0.0, 0.0), description="the client's point that meets the face, client frame [m] (default: the centre of the plate's outer face)")

    _p = field_validator("face_point_m", mode="before")(_vec(3, at_most=50.0))
    _n = field_validator("normal", mode="before")(_vec(3))
    _c = field_validator("contact_point_m", mode="before")(_vec(3, at_most=5.0))

    @field_validator("normal")
    @classmethod
    def _unit(cls, v):
        norm = math.hypot(*v)
        if abs(norm - 1.0) > 1e-6:
            raise ValueError(f"expected a unit vector, norm is {norm:.6g}")
        return v
