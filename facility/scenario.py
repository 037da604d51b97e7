"""Scenario files: one typed schema, YAML with line numbers in every error.

A scenario is YAML validated by the pydantic models below: unknown keys are rejected,
vectors are length-checked, physical ranges are checked. Every error names the file,
the line and the field path, all errors at once, one per line::

    paper.yaml:12: controller.kp: expected 6 values, got 5

``extends: other.yaml`` (relative to the file) merges this file over a base file.
"""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from facility.errors import ScenarioError

__all__ = ["Scenario", "load_scenario", "scenario_from_text"]


def _vec(n: int, positive: bool = False, nonneg: bool = False):
    def check(v):
        if v is None:
            return v
        if not isinstance(v, (list, tuple)):
            raise ValueError(f"expected a list of {n} numbers")
        if len(v) != n:
            raise ValueError(f"expected {n} values, got {len(v)}")
        out = []
        for x in v:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise ValueError(f"expected numbers, got {x!r}")
            if not math.isfinite(x):
                raise ValueError(f"expected finite numbers, got {x!r}")
            if positive and x <= 0:
                raise ValueError(f"expected positive values, got {x!r}")
            if nonneg and x < 0:
                raise ValueError(f"expected non-negative values, got {x!r}")
            out.append(float(x))
        return tuple(out)

    return check


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SatelliteCfg(_Strict):
    """The servicer satellite (paper Table 1)."""

    mass_kg: float = Field(150.0, gt=0, allow_inf_nan=False, description="satellite mass [kg]")
    inertia_kgm2: tuple[float, float, float] = Field(
        (38.0, 20.0, 23.0), description="principal inertia about the satellite COM [kg m^2]"
    )

    _v = field_validator("inertia_kgm2", mode="before")(_vec(3, positive=True))

    @model_validator(mode="after")
    def _physical(self):
        a, b, c = self.inertia_kgm2
        if a + b < c or a + c < b or b + c < a:
            raise ValueError(f"inertia_kgm2 {self.inertia_kgm2} violates the triangle inequality")
        return self


class MountCfg(_Strict):
    """Pose of the LWR base in the satellite COM frame."""

    pos_m: tuple[float, float, float] = Field((0.0, 0.0, 0.59), description="position [m]")
    quat_wxyz: tuple[float, float, float, float] = Field((1.0, 0.0, 0.0, 0.0), description="orientation, wxyz")

    _p = field_validator("pos_m", mode="before")(_vec(3))
    _q = field_validator("quat_wxyz", mode="before")(_vec(4))

    @field_validator("quat_wxyz")
    @classmethod
    def _unit(cls, v):
        if abs(np.linalg.norm(v) - 1.0) > 1e-6:
            raise ValueError(f"expected a unit quaternion, norm is {np.linalg.norm(v):.6g}")
        return v


class FrictionCfg(_Strict):
    """Joint friction (hardware only; zero in orbit)."""

    coulomb_Nm: tuple[float, ...] = Field((0.0,) * 7, description="Coulomb friction per joint [Nm]")
    viscous_Nms_per_rad: tuple[float, ...] = Field((0.0,) * 7, description="viscous friction per joint [Nm s/rad]")

    _c = field_validator("coulomb_Nm", "viscous_Nms_per_rad", mode="before")(_vec(7, nonneg=True))


class TorqueLoopCfg(_Strict):
    """LWR joint-torque loop on flexible joints: tau_m = tau_d + kt (tau_d - tau_s) - dt tau_s'."""

    kt: float = Field(2.0, ge=0, allow_inf_nan=False, description="torque feedback gain [-]")
    dt_s: float = Field(0.012, ge=0, allow_inf_nan=False, description="torque-derivative gain [s]")


class ArmCfg(_Strict):
    """The LWR: initial configuration and joint model."""

    q0_deg: tuple[float, ...] = Field((0.0, -40.0, 0.0, 90.0, 0.0, -40.0, 0.0), description="initial joint positions [deg]")
    joints: Literal["rigid", "flexible"] = Field("rigid", description="joint model: rigid or flexible (eq. 17-18)")
    stiffness_Nm_per_rad: tuple[float, ...] | None = Field(None, description="K_m per joint [Nm/rad]; default lwr.xml")
    damping_Nms_per_rad: tuple[float, ...] | None = Field(None, description="D_m per joint [Nm s/rad]; default lwr.xml")
    rotor_inertia_kgm2: tuple[float, ...] | None = Field(None, description="B per joint [kg m^2]; default lwr.xml")
    torque_loop: TorqueLoopCfg = TorqueLoopCfg()
    friction: FrictionCfg = FrictionCfg()

    _q0 = field_validator("q0_deg", mode="before")(_vec(7))
    _k = field_validator("stiffness_Nm_per_rad", "rotor_inertia_kgm2", mode="before")(_vec(7, positive=True))
    _d = field_validator("damping_Nms_per_rad", mode="before")(_vec(7, nonneg=True))


class JacobianTransposeCfg(_Strict):
    """Generalized-Jacobian-transpose impedance controller (eq. 8, 11)."""

    type: Literal["jacobian_transpose"]
    kp: tuple[float, ...] = Field(description="K_P diagonal: [N/m] x3, [Nm/rad] x3")
    kd: tuple[float, ...] = Field(description="K_D diagonal: [N s/m] x3, [Nm s/rad] x3")
    null_damping_Nms_per_rad: tuple[float, ...] = Field((1.0,) * 7, description="D_n diagonal of Gamma = -D_n qd")

    _g = field_validator("kp", "kd", mode="before")(_vec(6, positive=True))
    _n = field_validator("null_damping_Nms_per_rad", mode="before")(_vec(7, nonneg=True))


class FeedbackLinearizationCfg(_Strict):
    """Feedback linearization of the free-floating dynamics (eq. 13, 15)."""

    type: Literal["feedback_linearization"]
    kp: tuple[float, ...] = Field(description="K_p diagonal [1/s^2]")
    kd: tuple[float, ...] = Field(description="K_d diagonal [1/s]")
    mass: tuple[float, ...] = Field((1.0,) * 6, description="M diagonal of eq. 15-16 [-]")
    null_damping_Nms_per_rad: tuple[float, ...] = Field((1.0,) * 7, description="D_n diagonal of Gamma = -D_n qd")

    _g = field_validator("kp", "kd", "mass", mode="before")(_vec(6, positive=True))
    _n = field_validator("null_damping_Nms_per_rad", mode="before")(_vec(7, nonneg=True))


ControllerCfg = Annotated[Union[JacobianTransposeCfg, FeedbackLinearizationCfg], Field(discriminator="type")]


class WaypointCfg(_Strict):
    """A tool pose reached at t_s, as offsets from the start pose (inertial frame)."""

    t_s: float = Field(ge=0, allow_inf_nan=False, description="time the pose is reached [s]")
    pos_offset_m: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="position offset [m]")
    euler321_deg: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="[psi, theta, phi] applied in the inertial frame [deg]")

    _v = field_validator("pos_offset_m", "euler321_deg", mode="before")(_vec(3))


class TrajectoryCfg(_Strict):
    """Minimum-jerk, rest-to-rest segments between waypoints."""

    waypoints: tuple[WaypointCfg, ...] = Field(description="at least one waypoint, times increasing")

    @field_validator("waypoints")
    @classmethod
    def _increasing(cls, v):
        times = [w.t_s for w in v]
        if not times:
            raise ValueError("expected at least one waypoint")
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError(f"waypoint times must increase strictly, got {times}")
        return v


class KukaServoCfg(_Strict):
    """The KUKA's joint position servo: PD + integral + velocity and model feed-forward."""

    bandwidth_hz: float = Field(15.0, gt=0, le=100, allow_inf_nan=False, description="closed-loop bandwidth of each axis [Hz]")
    damping_ratio: float = Field(1.0, gt=0, allow_inf_nan=False, description="damping ratio of each axis [-]")
    integral_time_s: float = Field(0.2, gt=0, allow_inf_nan=False, description="integral time constant [s]")


class FacilityCfg(_Strict):
    """The emulated facility (used when plant: facility)."""

    kuka_period_cycles: Literal[1, 4, 12] = Field(4, description="KUKA command period in control cycles of dt_s (4 at dt_s = 1 ms is RSI's 4 ms)")
    kuka_delay_periods: int = Field(0, ge=0, le=10, description="transport delay of a KUKA command, in KUKA command periods")
    kuka_interpolate: bool = Field(True, description="interpolate linearly between delivered KUKA commands")
    kuka_home_deg: tuple[float, ...] | None = Field(None, description="KUKA start configuration [deg]; default: kuka.xml keyframe home")
    kuka_servo: KukaServoCfg = KukaServoCfg()
    base_integrator: Literal["momentum", "acceleration"] = Field("momentum", description="virtual base: momentum form (default) or acceleration form of eq. 1's first row")
    initial_momentum: tuple[float, ...] = Field((0.0,) * 6, description="system momentum [P (N s) x3, L (N m s) x3] about the COM, inertial axes")
    gravity_compensation: bool = Field(True, description="add g(q) for the LWR base's current orientation in the lab")
    feasibility_check: bool = Field(True, description="predict the base motion before the run and refuse runs the KUKA cannot follow")

    _h = field_validator("initial_momentum", mode="before")(_vec(6))
    _k = field_validator("kuka_home_deg", mode="before")(_vec(6))


class MetricsCfg(_Strict):
    """How summary windows are chosen."""

    settle_s: float = Field(5.0, ge=0, allow_inf_nan=False, description="time after the last waypoint before the steady window starts [s]")


class Scenario(_Strict):
    """A run: which plant, how long, the servicer, the controller and the trajectory."""

    name: str = Field(description="scenario name (used in outputs)")
    description: str = Field("", description="free text")
    plant: Literal["reference", "facility"] = Field("reference", description="reference: free-floating simulation; facility: the emulated lab")
    duration_s: float = Field(gt=0, allow_inf_nan=False, description="simulated time [s]")
    dt_s: float = Field(0.001, gt=0, le=0.01, allow_inf_nan=False, description="control and physics period [s]")
    seed: int = Field(0, ge=0, description="random seed of the run (recorded; the plants have no random element yet, sweeps set it per case)")
    satellite: SatelliteCfg = SatelliteCfg()
    mount: MountCfg = MountCfg()
    arm: ArmCfg = ArmCfg()
    controller: ControllerCfg
    trajectory: TrajectoryCfg
    facility: FacilityCfg = FacilityCfg()
    metrics: MetricsCfg = MetricsCfg()


# ---------------------------------------------------------------- YAML loading
class _LineLoader(yaml.SafeLoader):
    """SafeLoader that remembers the line of every mapping key and sequence item."""


# YAML 1.1 (PyYAML) reads 1e9 or 2e-3 as strings; engineers write stiffnesses that way.
_LineLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                |[-+]?\.(?:inf|Inf|INF)
                |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."),
)


def yaml_value(text: str):
    """One YAML value (e.g. a --set override) read the way scenario files are read."""
    return yaml.load(text, Loader=_LineLoader)


def _compose_lines(node, path=(), lines=None):
    lines = {} if lines is None else lines
    lines.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            sub = path + (key.value,)
            lines[sub] = key.start_mark.line + 1
            _compose_lines(value, sub, lines)
            lines[sub] = key.start_mark.line + 1
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _compose_lines(item, path + (i,), lines)
    return lines


def _parse(text: str, source: str) -> tuple[dict, dict]:
    try:
        node = yaml.compose(text, Loader=_LineLoader)
        data = yaml.load(text, Loader=_LineLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f"{mark.line + 1}" if mark is not None else "1"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(f"{source}:{line}: not valid YAML: {problem}") from None
    if node is None or data is None:
        raise ScenarioError(f"{source}:1: the file is empty; a scenario needs at least name, duration_s, controller, trajectory")
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}:1: expected a mapping of scenario fields, got {type(data).__name__}")
    return data, _compose_lines(node)


# Blocks a child file replaces whole instead of merging: a different controller type
# has different fields, so merging two controller blocks would mix them.
_REPLACED_WHOLE = {("controller",)}


def _merge(base: dict, over: dict, path: tuple = ()) -> dict:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict) and path + (key,) not in _REPLACED_WHOLE:
            out[key] = _merge(out[key], value, path + (key,))
        else:
            out[key] = value
    return out


def _replaced_paths(base: dict, over: dict, path: tuple = ()):
    """Field paths where ``over`` replaces (rather than merges into) ``base``."""
    for key, value in over.items():
        sub = path + (key,)
        if isinstance(value, dict) and isinstance(base.get(key), dict) and sub not in _REPLACED_WHOLE:
            yield from _replaced_paths(base[key], value, sub)
        else:
            yield sub


def _resolve(text: str, source: str, base_dir: Path, seen: tuple) -> tuple[dict, dict]:
    """Parse a scenario file and its ``extends`` chain.

    Returns the merged data and, for every field path, the (file, line) that set it.
    """
    data, lines = _parse(text, source)
    located = {k: (source, v) for k, v in lines.items()}
    if "extends" not in data:
        return data, located
    parent_name = data.pop("extends")
    line = lines.get(("extends",), 1)
    if not isinstance(parent_name, str):
        raise ScenarioError(f"{source}:{line}: extends: expected a file name, got {parent_name!r}")
    parent = base_dir / parent_name
    if parent.resolve() in seen:
        raise ScenarioError(f"{source}:{line}: extends: {parent_name} forms a cycle")
    try:
        parent_text = _read(parent)
    except ScenarioError as exc:
        raise ScenarioError(f"{source}:{line}: extends: {exc}") from None
    base_data, base_located = _resolve(parent_text, str(parent), parent.parent, seen + (parent.resolve(),))
    replaced = list(_replaced_paths(base_data, data))
    # A replaced block's fields come from the child only: errors must point there.
    base_located = {k: v for k, v in base_located.items()
                    if not any(k[:len(r)] == r for r in replaced)}
    base_located.update(located)
    return _merge(base_data, data), base_located


def scenario_from_text(text: str, source: str = "<scenario>", base_dir: Path | None = None,
                       overrides: dict | None = None, _seen: tuple = ()) -> Scenario:
    """Validate scenario text; raise ScenarioError listing every problem, one per line."""
    data, all_lines = _resolve(text, source, base_dir or Path("."), _seen)
    if overrides:
        for dotted, value in overrides.items():
            _set_dotted(data, dotted, value)
            path = tuple(_split_dotted(dotted))
            all_lines = {k: v for k, v in all_lines.items() if k[:len(path)] != path}
            all_lines[path] = ("--set " + dotted, 0)
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError("\n".join(_format_errors(exc, all_lines))) from None


def _format_errors(exc: ValidationError, all_lines: dict) -> list[str]:
    out = []
    for err in exc.errors():
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p in ("jacobian_transpose", "feedback_linearization")))
        key = loc
        while key and key not in all_lines:
            key = key[:-1]
        src, line = all_lines.get(key, (next(iter(all_lines.values()), ("<scenario>", 1))[0], 1))
        field = ".".join(str(p) for p in loc) or "(top level)"
        msg = err["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        if err["type"] == "extra_forbidden":
            msg = "unknown field"
        elif err["type"] == "missing":
            msg = "missing required field"
        elif err["type"] == "union_tag_invalid":
            msg = f"unknown type {err.get('input', {}).get('type')!r}; choose one of ['feedback_linearization', 'jacobian_transpose']"
        elif err["type"] == "union_tag_not_found":
            msg = "missing 'type'; choose one of ['feedback_linearization', 'jacobian_transpose']"
        where = f"{src}:{line}" if line else src
        out.append(f"{where}: {field}: {msg}")
    return out


def _split_dotted(dotted: str) -> list:
    return [int(p) if p.isdigit() else p for p in dotted.split(".")]


def _set_dotted(data: dict, dotted: str, value: Any) -> None:
    parts = _split_dotted(dotted)
    node = data
    for p in parts[:-1]:
        if isinstance(node, list) and isinstance(p, int) and p < len(node):
            node = node[p]
            continue
        if not isinstance(node, dict):
            raise ScenarioError(f"--set {dotted}: {p!r} is not a mapping")
        node = node.setdefault(p, {})
    last = parts[-1]
    if isinstance(node, list) and isinstance(last, int) and last < len(node):
        node[last] = copy.deepcopy(value)  # the caller keeps its value unchanged
    elif isinstance(node, dict):
        node[last] = copy.deepcopy(value)
    else:
        raise ScenarioError(f"--set {dotted}: cannot set {last!r} here")


def _read(path: Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a directory, expected a scenario YAML file") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{path}:1: not valid YAML: the file is not UTF-8 text") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None


def load_scenario(path: str | Path, overrides: dict | None = None) -> Scenario:
    """Load and validate a scenario file (``extends`` resolved relative to it)."""
    path = Path(path)
    text = _read(path)
    return scenario_from_text(text, str(path), base_dir=path.parent, overrides=overrides,
                              _seen=(path.resolve(),))
