"""The scenario's ``safety:`` block: limits can be tightened, never loosened.

Joint limits default to the models' (facility.safety.limits); a scenario may give
tighter ones, and a value looser than the model's is a validation error, not a silent
override. The tracking and emulation bounds are the scenario's own (defaults below).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import Field, field_validator, model_validator

from facility.validation import Strict, finite_numbers

__all__ = ["SafetyCfg", "PLAUSIBILITY_FRACTION", "FTRating", "FT_WRIST_RATING", "FT_CLIENT_RATING"]

# Torque-sensor plausibility bound, as a fraction of each joint's torque limit: an
# engineering value, well above sensor noise (~0.1-0.3 Nm) and well below what a dead or
# stuck channel under load shows. It is the default and the largest allowed.
PLAUSIBILITY_FRACTION = 0.1


@dataclass(frozen=True)
class FTRating:
    """A 6-axis F/T sensor's rated (calibrated sensing) range, the overload rules' default.

    Attributes:
        sensor: the sensor class and calibration the default is taken from.
        force_N: rated lateral force Fx = Fy [N]: the smallest force range, so a force of
            this norm is inside the range whatever its direction (Fz's range is larger).
        torque_Nm: rated torque Tx = Ty [Nm] (Tz's is the same or larger).
    """

    sensor: str
    force_N: float
    torque_Nm: float


# ATI Industrial Automation's F/T catalogue (sensing ranges per calibration; values from
# the catalogue as we know it, not re-read from a datasheet in this repository):
# Mini45, calibration SI-580-20: Fx, Fy 580 N, Fz 1160 N, Tx, Ty, Tz 20 Nm. A wrist
# sensor of the LWR's class (7 kg payload, 38 Nm wrist joints); 20 Nm is about what the
# LWR's last two joints can resist over the sensor's short lever.
FT_WRIST_RATING = FTRating("ATI Mini45 SI-580-20", 580.0, 20.0)
# Omega160, calibration SI-2500-400: Fx, Fy 2500 N, Fz 6250 N, Tx, Ty, Tz 400 Nm: a
# flange sensor of an industrial robot's class, carrying a client mockup of up to some
# 100 kg (its gravity wrench must stay inside the range: ~1 kN, ~400 Nm at 0.4 m).
FT_CLIENT_RATING = FTRating("ATI Omega160 SI-2500-400", 2500.0, 400.0)


def _tighter(values, model_values: np.ndarray, unit_scale: float, unit: str, n: int):
    """Check a per-joint limit list: n positive finite numbers, none above the model's."""
    if values is None:
        return None
    out = finite_numbers(values, n, positive=True)
    for i, x in enumerate(out):
        model = float(model_values[i]) * unit_scale
        if x > model * (1 + 1e-9):
            raise ValueError(f"joint {i + 1}: {x:g} {unit} is looser than the model's limit "
                             f"{model:.4g} {unit}; limits can only be tightened")
    return out


class SafetyCfg(Strict):
    """The safety supervisor, checked every cycle (docs/reliability.md)."""

    lwr_position_margin_deg: float = Field(0.0, ge=0, le=90, allow_inf_nan=False, description="keep the LWR joints this far inside their ranges (lwr.xml) [deg]")
    lwr_speed_limit_deg_s: tuple[float, ...] | None = Field(None, description="LWR joint speed limits, <= the datasheet's (110 110 128 128 204 184 184) [deg/s]")
    lwr_torque_limit_Nm: tuple[float, ...] | None = Field(None, description="LWR joint torque limits (commanded and sensed), <= lwr.xml's (176 176 100 100 100 38 38) [Nm]")
    torque_sensor_plausibility_Nm: tuple[float, ...] | None = Field(None, description="largest allowed |tau_sensor - K_m (theta - q)| per joint (flexible joints) [Nm]; default (and largest) 10 % of the torque limit")
    kuka_position_margin_deg: float = Field(0.0, ge=0, le=90, allow_inf_nan=False, description="keep the KUKA axes this far inside their ranges (kuka.xml) [deg]")
    kuka_speed_limit_deg_s: tuple[float, ...] | None = Field(None, description="KUKA axis speed limits, <= the datasheet's (156 156 156 330 330 615) [deg/s]")
    workspace_min_m: tuple[float, float, float] | None = Field(None, description="flange workspace box, lower corner, KUKA base frame [m]; must lie inside the cell's (0.6 -1.5 0.4)")
    workspace_max_m: tuple[float, float, float] | None = Field(None, description="flange workspace box, upper corner [m]; inside the cell's (2.6 1.5 2.4)")
    max_tracking_error_m: float = Field(0.10, gt=0, allow_inf_nan=False, description="tool position error that stops the run [m]")
    max_tracking_error_deg: float = Field(45.0, gt=0, le=180, allow_inf_nan=False, description="tool orientation error that stops the run [deg]")
    max_emulation_error_m: float = Field(0.005, gt=0, le=0.005, allow_inf_nan=False, description="facility: distance between the virtual base and where the KUKA put it that stops the run [m]; default (and largest) 5 mm, 5x the paper's emulation aim")
    max_emulation_error_deg: float = Field(0.5, gt=0, le=0.5, allow_inf_nan=False, description="facility: the same for orientation [deg]; default (and largest) 0.5 deg")
    ft_wrist_max_force_N: float = Field(FT_WRIST_RATING.force_N, gt=0, le=FT_WRIST_RATING.force_N, allow_inf_nan=False, description=f"wrist F/T sensor overload: largest |force| of the raw reading ft_wrist_f* [N]; default (and largest) the rated {FT_WRIST_RATING.force_N:g} N of an {FT_WRIST_RATING.sensor}")
    ft_wrist_max_torque_Nm: float = Field(FT_WRIST_RATING.torque_Nm, gt=0, le=FT_WRIST_RATING.torque_Nm, allow_inf_nan=False, description=f"wrist F/T sensor overload: largest |torque| of ft_wrist_t* [Nm]; default (and largest) the rated {FT_WRIST_RATING.torque_Nm:g} Nm")
    ft_client_max_force_N: float = Field(FT_CLIENT_RATING.force_N, gt=0, le=FT_CLIENT_RATING.force_N, allow_inf_nan=False, description=f"client-flange F/T sensor overload: largest |force| of ft_client_f* [N]; default (and largest) the rated {FT_CLIENT_RATING.force_N:g} N of an {FT_CLIENT_RATING.sensor}")
    ft_client_max_torque_Nm: float = Field(FT_CLIENT_RATING.torque_Nm, gt=0, le=FT_CLIENT_RATING.torque_Nm, allow_inf_nan=False, description=f"client-flange F/T sensor overload: largest |torque| of ft_client_t* [Nm]; default (and largest) the rated {FT_CLIENT_RATING.torque_Nm:g} Nm")
    max_contact_force_N: float | None = Field(None, gt=0, allow_inf_nan=False, description="largest |contact force| on the tool [N]: on the facility the wrist sensor's compensated reading ft_comp_f*, on the reference the truth contact_f*; null: no bound (the sensors' overload rules still hold)")
    stop_ramp_s: float = Field(0.1, ge=0, le=2, allow_inf_nan=False, description="controlled stop: time over which the controller's torque is ramped to zero [s]")

    @field_validator("lwr_speed_limit_deg_s", mode="before")
    @classmethod
    def _lwr_speed(cls, v):
        from facility.safety.limits import model_limits

        return _tighter(v, model_limits().lwr_speed_radps, 180 / math.pi, "deg/s", 7)

    @field_validator("lwr_torque_limit_Nm", mode="before")
    @classmethod
    def _lwr_torque(cls, v):
        from facility.safety.limits import model_limits

        return _tighter(v, model_limits().lwr_torque_Nm, 1.0, "Nm", 7)

    @field_validator("torque_sensor_plausibility_Nm", mode="before")
    @classmethod
    def _plausibility(cls, v):
        from facility.safety.limits import model_limits

        return _tighter(v, PLAUSIBILITY_FRACTION * model_limits().lwr_torque_Nm, 1.0, "Nm", 7)

    @field_validator("kuka_speed_limit_deg_s", mode="before")
    @classmethod
    def _kuka_speed(cls, v):
        from facility.safety.limits import model_limits

        return _tighter(v, model_limits().kuka_speed_radps, 180 / math.pi, "deg/s", 6)

    @field_validator("workspace_min_m", "workspace_max_m", mode="before")
    @classmethod
    def _box(cls, v, info):
        from facility.safety.limits import model_limits

        if v is None:
            return None
        v = finite_numbers(v, 3)
        lim = model_limits()
        lo, hi = lim.workspace_min_m, lim.workspace_max_m
        for i, x in enumerate(v):
            if not lo[i] <= x <= hi[i]:
                raise ValueError(f"{'xyz'[i]} = {x:g} m is outside the cell's box [{lo[i]:g}, {hi[i]:g}] m; "
                                 "the workspace can only be tightened")
        return v

    @model_validator(mode="after")
    def _box_order(self):
        from facility.safety.limits import model_limits

        lim = model_limits()
        lo = np.array(self.workspace_min_m if self.workspace_min_m is not None else lim.workspace_min_m)
        hi = np.array(self.workspace_max_m if self.workspace_max_m is not None else lim.workspace_max_m)
        if np.any(lo >= hi):
            raise ValueError(f"workspace_min_m {lo.tolist()} must be below workspace_max_m {hi.tolist()} on every axis")
        return self
