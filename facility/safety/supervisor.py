"""The safety supervisor: every recorded row checked against the facility's limits.

The trace row of a cycle already holds everything a supervisor watches (sensed joints,
commanded and sensed torques, the KUKA's axes and flange, virtual and emulated base,
tool and reference pose), so the check is one compiled pass over the row against
per-column bounds, plus a few derived quantities (distances, angles, the torque
sensor's agreement with the encoders) and MuJoCo's warning counters. About 1 us.

Rules (names appear in summary.json's ``safety_stop.rule``; docs/reliability.md):
    non_finite                 any recorded value is NaN or infinite
    lwr_joint_position         sensed q outside the joint range (minus the margin)
    lwr_joint_velocity         sensed qd above the speed limit
    lwr_torque_commanded       joint torque asked of the LWR above its limit
    lwr_torque_sensed          joint torque sensor above the limit (flexible joints)
    torque_sensor_plausibility |tau_sensor - K_m (theta - q)| too large (flexible joints)
    kuka_joint_position        sensed KUKA axis outside its range (minus the margin)
    kuka_joint_velocity        sensed KUKA axis speed above its limit
    kuka_workspace             KUKA flange outside the workspace box
    emulation_position/_orientation  the KUKA no longer puts the LWR base where the
                               virtual base is (the base motion is beyond what it can emulate)
    tracking_position/_orientation   tool error beyond the scenario's bound
    mujoco_warning             the simulator raised a warning (data.warning)
The KUKA command path adds kuka_ik_unreachable, kuka_joint_position_command,
kuka_joint_velocity_command and kuka_command_timeout (raised as SafetyStop there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from facility.plants.base import RESET_WARNINGS
from facility.safety.config import PLAUSIBILITY_FRACTION, SafetyCfg
from facility.safety.limits import model_limits

__all__ = ["Supervisor", "Violation", "UNRAMPABLE_WARNINGS"]

# Derived checks: kind codes of the compiled pass.
_DIST3, _QUAT_ANGLE, _PLAUSIBLE = 0, 1, 2
# Warnings after which MuJoCo has reset the state: no controlled stop is possible.
UNRAMPABLE_WARNINGS = RESET_WARNINGS


@njit(cache=True)
def check_row(row, lo, hi, groups, limits, gains, warn, warn_mask, info):
    """Index of the first violated check, or -1; ``info`` gets (value, limit) and, for a
    torque-sensor plausibility check, (sensor reading, model's expectation) after them.

    Codes: 0..ncols-1 a column (non-finite or outside [lo, hi]); ncols + g derived
    check g; ncols + ngroups + w MuJoCo warning w (checked first).
    """
    n = row.shape[0]
    # Warnings first: after MuJoCo resets a state, the reset row breaks other rules too,
    # and the reason (and that no controlled stop is possible) is the warning.
    for w in range(warn.shape[0]):
        if warn_mask[w] and warn[w] > 0:
            info[0] = warn[w]
            info[1] = 0.0
            return n + groups.shape[0] + w
    for i in range(n):
        x = row[i]
        if not np.isfinite(x):
            info[0] = x
            info[1] = np.nan
            return i
        if x < lo[i]:
            info[0] = x
            info[1] = lo[i]
            return i
        if x > hi[i]:
            info[0] = x
            info[1] = hi[i]
            return i
    for g in range(groups.shape[0]):
        kind, a, b, c = groups[g, 0], groups[g, 1], groups[g, 2], groups[g, 3]
        if kind == 0:
            dx, dy, dz = row[a] - row[b], row[a + 1] - row[b + 1], row[a + 2] - row[b + 2]
            v = math.sqrt(dx * dx + dy * dy + dz * dz)
        elif kind == 1:  # 2 atan2(|vec(qa^-1 qb)|, |w|), full precision at small angles
            wa, xa, ya, za = row[a], row[a + 1], row[a + 2], row[a + 3]
            wb, xb, yb, zb = row[b], row[b + 1], row[b + 2], row[b + 3]
            w = wa * wb + xa * xb + ya * yb + za * zb
            vx = wa * xb - wb * xa - (ya * zb - za * yb)
            vy = wa * yb - wb * ya - (za * xb - xa * zb)
            vz = wa * zb - wb * za - (xa * yb - ya * xb)
            v = 2.0 * math.atan2(math.sqrt(vx * vx + vy * vy + vz * vz), abs(w))
        else:  # torque sensor vs spring deflection: a = q, b = theta, c = tau_sensor
            v = abs(row[c] - gains[g] * (row[b] - row[a]))
        if v > limits[g]:
            info[0] = v
            info[1] = limits[g]
            if kind == 2:  # what the sensor read and what the spring model expected
                info[2] = row[c]
                info[3] = gains[g] * (row[b] - row[a])
            return n + g
    return -1


@dataclass
class Violation:
    """What stopped a run (summary.json ``safety_stop``)."""

    rule: str
    channel: str
    value: float | None
    limit: float | None
    t_s: float
    message: str
    rampable: bool = True  # False: the physics is not trustworthy, stop at once
    stop_note: str | None = None  # why the controlled stop was skipped or cut short

    @classmethod
    def from_safety_stop(cls, exc, t_s: float, default_rule: str) -> "Violation":
        """The violation a SafetyStop raised outside the row check describes (the KUKA
        command path, the feasibility check); ``t_s`` where it does not say."""
        return cls(exc.rule or default_rule, exc.channel or "", exc.value, exc.limit,
                   exc.t_s if exc.t_s is not None else t_s, str(exc))

    def as_dict(self) -> dict:
        def num(x):
            return None if x is None or not math.isfinite(x) else float(x)

        return {"rule": self.rule, "channel": self.channel, "value": num(self.value),
                "value_text": None if self.value is None else repr(float(self.value)),
                "limit": num(self.limit), "t_s": float(self.t_s), "message": self.message,
                "controlled_stop_note": self.stop_note}


_COLUMN_RULES = (  # (column prefix, rule, unit for messages)
    ("q_", "lwr_joint_position", "rad"), ("qd_", "lwr_joint_velocity", "rad/s"),
    ("tau_cmd_", "lwr_torque_commanded", "Nm"), ("tau_joint_cmd_", "lwr_torque_commanded", "Nm"),
    ("tau_sensor_", "lwr_torque_sensed", "Nm"), ("kuka_qd_", "kuka_joint_velocity", "rad/s"),
    ("kuka_q_", "kuka_joint_position", "rad"), ("kuka_flange_pos_", "kuka_workspace", "m"),
    # The client's KUKA (facility with a client): the same rules, its own columns.
    ("client_kuka_qd_", "kuka_joint_velocity", "rad/s"), ("client_kuka_q_", "kuka_joint_position", "rad"),
    ("client_kuka_flange_pos_", "kuka_workspace", "m"),
)


class Supervisor:
    """Checks each recorded row; built from the model limits, tightened by ``cfg``.

    Args:
        cfg: the scenario's safety block.
        plant: the plant (its MuJoCo ``data`` for warnings, its torque-sensor gains).
        columns: the trace columns, in row order.
    """

    def __init__(self, cfg: SafetyCfg, plant, columns: list[str]) -> None:
        self.cfg = cfg
        self.columns = list(columns)
        col = {c: i for i, c in enumerate(self.columns)}
        n = len(self.columns)
        self.lo = np.full(n, -np.inf)
        self.hi = np.full(n, np.inf)
        lim = model_limits()
        margin = math.radians(cfg.lwr_position_margin_deg)
        speed = np.deg2rad(cfg.lwr_speed_limit_deg_s) if cfg.lwr_speed_limit_deg_s else lim.lwr_speed_radps
        torque = np.asarray(cfg.lwr_torque_limit_Nm or lim.lwr_torque_Nm, float)
        self.limits = {"lwr_position_rad": [lim.lwr_lower_rad + margin, lim.lwr_upper_rad - margin],
                       "lwr_speed_radps": speed, "lwr_torque_Nm": torque}
        self._bound(col, "q", lim.lwr_lower_rad + margin, lim.lwr_upper_rad - margin)
        self._bound(col, "qd", -speed, speed)
        # The torque asked of the joint: the controller's, plus the facility's gravity
        # compensation where the plant records it (tau_joint_cmd).
        self._bound(col, "tau_joint_cmd" if "tau_joint_cmd_1" in col else "tau_cmd", -torque, torque)
        self._bound(col, "tau_sensor", -torque, torque)
        groups, glimits, ggains, self._group_info = [], [], [], []

        def group(kind, a, b, c, limit, gain, rule, channel):
            groups.append((kind, a, b, c))
            glimits.append(limit)
            ggains.append(gain)
            self._group_info.append((rule, channel))

        group(_DIST3, col["ee_pos_x"], col["ref_pos_x"], 0, cfg.max_tracking_error_m, 0.0,
              "tracking_position", "ee_pos")
        group(_QUAT_ANGLE, col["ee_quat_w"], col["ref_quat_w"], 0, math.radians(cfg.max_tracking_error_deg), 0.0,
              "tracking_orientation", "ee_quat")
        if "tau_sensor_1" in col and hasattr(plant, "lwr") and getattr(plant.lwr, "flexible", False):
            tol = np.asarray(cfg.torque_sensor_plausibility_Nm or PLAUSIBILITY_FRACTION * lim.lwr_torque_Nm, float)
            self.limits["torque_sensor_plausibility_Nm"] = tol
            for j in range(7):
                group(_PLAUSIBLE, col[f"q_{j + 1}"], col[f"theta_{j + 1}"], col[f"tau_sensor_{j + 1}"],
                      float(tol[j]), float(plant.lwr.K[j]), "torque_sensor_plausibility", f"tau_sensor_{j + 1}")
        if "kuka_q_1" in col:
            km = math.radians(cfg.kuka_position_margin_deg)
            kspeed = np.deg2rad(cfg.kuka_speed_limit_deg_s) if cfg.kuka_speed_limit_deg_s else lim.kuka_speed_radps
            box_lo = np.asarray(cfg.workspace_min_m or lim.workspace_min_m, float)
            box_hi = np.asarray(cfg.workspace_max_m or lim.workspace_max_m, float)
            self._bound(col, "kuka_q", lim.kuka_lower_rad + km, lim.kuka_upper_rad - km, n=6)
            self._bound(col, "kuka_qd", -kspeed, kspeed, n=6)
            self._bound(col, "kuka_flange_pos", box_lo, box_hi, names="xyz")
            self.limits.update({"kuka_position_rad": [lim.kuka_lower_rad + km, lim.kuka_upper_rad - km],
                                "kuka_speed_radps": kspeed, "workspace_m": [box_lo, box_hi]})
            group(_DIST3, col["base_pos_x"], col["lab_base_pos_x"], 0, cfg.max_emulation_error_m, 0.0,
                  "emulation_position", "lab_base_pos")
            group(_QUAT_ANGLE, col["base_quat_w"], col["lab_base_quat_w"], 0,
                  math.radians(cfg.max_emulation_error_deg), 0.0, "emulation_orientation", "lab_base_quat")
            if "client_kuka_q_1" in col:  # the client's KUKA: the same limits (its flange box in its base frame)
                self._bound(col, "client_kuka_q", lim.kuka_lower_rad + km, lim.kuka_upper_rad - km, n=6)
                self._bound(col, "client_kuka_qd", -kspeed, kspeed, n=6)
                self._bound(col, "client_kuka_flange_pos", box_lo, box_hi, names="xyz")
                group(_DIST3, col["client_pos_x"], col["lab_client_pos_x"], 0, cfg.max_emulation_error_m, 0.0,
                      "emulation_position", "lab_client_pos")
                group(_QUAT_ANGLE, col["client_quat_w"], col["lab_client_quat_w"], 0,
                      math.radians(cfg.max_emulation_error_deg), 0.0, "emulation_orientation", "lab_client_quat")
        self.groups = np.array(groups, dtype=np.int64).reshape(-1, 4)
        self.group_limits = np.array(glimits, float)
        self.group_gains = np.array(ggains, float)
        data = getattr(plant, "data", None)
        self.warn = data.warning.number if data is not None else np.zeros(0, dtype=np.int32)  # a live view
        self.warn_mask = np.ones(len(self.warn), dtype=np.bool_)  # every warning of mujoco 4 is physics
        self.info = np.zeros(4)  # value, limit; plausibility: reading, expectation

    def _bound(self, col: dict, prefix: str, lo, hi, n: int = 7, names=None) -> None:
        keys = [f"{prefix}_{a}" for a in names] if names else [f"{prefix}_{i}" for i in range(1, n + 1)]
        for k, key in enumerate(keys):
            if key in col:
                self.lo[col[key]] = float(np.broadcast_to(lo, (len(keys),))[k])
                self.hi[col[key]] = float(np.broadcast_to(hi, (len(keys),))[k])

    def check(self, row: np.ndarray) -> int:
        """-1, or the code of the first violation in ``row`` (see ``violation``)."""
        return check_row(row, self.lo, self.hi, self.groups, self.group_limits, self.group_gains,
                         self.warn, self.warn_mask, self.info)

    def violation(self, code: int, t_s: float) -> Violation:
        """Describe violation ``code`` of the row just checked."""
        value, limit = float(self.info[0]), float(self.info[1])
        n, ng = len(self.columns), len(self.group_limits)
        if code < n:
            name = self.columns[code]
            if not math.isfinite(value):
                return Violation("non_finite", name, value, None, t_s,
                                 f"{name} is {value} at t={t_s:.3f} s", rampable=not name.startswith(("q_", "qd_", "theta_")))
            rule, unit = next(((r, u) for p, r, u in _COLUMN_RULES if name.startswith(p)), ("limit", ""))
            return Violation(rule, name, value, limit, t_s,
                             f"{rule}: {name} = {value:.6g} {unit} beyond the limit {limit:.6g} {unit} at t={t_s:.3f} s")
        if code < n + ng:
            rule, channel = self._group_info[code - n]
            if rule == "torque_sensor_plausibility":
                read, expected = float(self.info[2]), float(self.info[3])
                return Violation(rule, channel, value, limit, t_s,
                                 f"{rule}: {channel} read {read:.4g} Nm, the joint spring K_m (theta - q) "
                                 f"says {expected:.4g} Nm: they differ by {value:.4g} Nm, beyond the bound "
                                 f"{limit:.4g} Nm at t={t_s:.3f} s")
            unit = "rad" if "orientation" in rule else ("Nm" if "torque" in rule else "m")
            return Violation(rule, channel, value, limit, t_s,
                             f"{rule}: {channel} {value:.6g} {unit} beyond the bound {limit:.6g} {unit} at t={t_s:.3f} s")
        w = code - n - ng
        name = mujoco.mjtWarning(w).name
        return Violation("mujoco_warning", name, value, 0.0, t_s,
                         f"mujoco_warning: MuJoCo raised {name} (x{int(value)}) by t={t_s:.3f} s",
                         rampable=w not in UNRAMPABLE_WARNINGS)

    def limits_summary(self) -> dict:
        """The limits in force, JSON-ready (summary.json ``safety.limits``)."""
        def out(v):
            if isinstance(v, list):
                return [np.round(np.asarray(x, float), 6).tolist() for x in v]
            return np.round(np.asarray(v, float), 6).tolist()

        d = {k: out(v) for k, v in self.limits.items()}
        d.update({"max_tracking_error_m": self.cfg.max_tracking_error_m,
                  "max_tracking_error_deg": self.cfg.max_tracking_error_deg, "stop_ramp_s": self.cfg.stop_ramp_s})
        if "kuka_speed_radps" in self.limits:
            d.update({"max_emulation_error_m": self.cfg.max_emulation_error_m,
                      "max_emulation_error_deg": self.cfg.max_emulation_error_deg})
        return d
