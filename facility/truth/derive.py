"""The orbit truth of a facility scenario: one mapping, field by field (docs/truth.md).

A facility run emulates an orbit; its truth is the same scenario on the reference plant
(paper Sec. 4), keeping everything that is the robot or the flight software and dropping
everything that is the facility's emulation, so that truth minus facility measures the
emulation only:

* kept as they are: ``dt_s``, ``duration_s``, ``seed``, ``satellite``, ``mount``, ``arm``
  (the facility's LWR: joint model, stiffness, damping, rotor inertia, torque loop,
  friction, tool), ``client``, ``controller``, ``trajectory``, ``metrics``,
  ``initial_momentum``;
* moved: ``facility.initial_momentum`` (the older spelling of the servicer's initial
  momentum) to ``initial_momentum``, which the reference plant reads;
* dropped (reset to its default, and every field listed in ``DerivedTruth.dropped`` with
  the facility's value, default or not): the whole ``facility`` block (the KUKAs, the RSI
  period, delay and interpolation, the KUKA servo, the virtual-base integrator, gravity
  compensation, the feasibility check, the wrench feedback, the client's KUKA and mockup,
  passivity, ``facility.truth`` itself); the ``safety`` limits of the facility's hardware
  (``_SAFETY_FACILITY_ONLY``: KUKA axes and workspace, emulation error, F/T overloads);
  the faults of the facility's hardware (``_FACILITY_FAULTS``: KUKA packets, the F/T
  sensors, which only the facility computer reads);
* renamed: ``name`` gets ``_truth``, ``description`` says whose truth it is; ``plant``
  becomes ``reference``.

The faults kept keep their order. The injector draws fault i's noise from stream i of the
seed (facility/faults/injector.py), so a random fault that moves up the list because a
dropped fault stood before it draws another realisation of the same statistics: the
derivation says so in ``notes``.

The derived scenario is validated by the scenario loader from its YAML text, so a field
the reference plant refuses gives the usual ``file:line: field: message`` error
(``ScenarioError``), the file being the truth's ``scenario.resolved.yaml``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import yaml

from facility.errors import ScenarioError
from facility.scenario.record import scenario_data
from facility.scenario.schema import FacilityCfg, Scenario
from facility.safety.config import SafetyCfg

__all__ = ["Dropped", "DerivedTruth", "derive_truth", "truth_data", "truth_yaml", "truth_from_yaml",
           "TRUTH_SUFFIX", "FIELD_MAP"]

TRUTH_SUFFIX = "_truth"
_SAFETY_FACILITY_ONLY = {
    "kuka_position_margin_deg": "the KUKA's axes: no KUKA in orbit",
    "kuka_speed_limit_deg_s": "the KUKA's axes: no KUKA in orbit",
    "workspace_min_m": "the KUKA flange's workspace box: no KUKA in orbit",
    "workspace_max_m": "the KUKA flange's workspace box: no KUKA in orbit",
    "max_emulation_error_m": "the emulation error: in orbit the base is the truth",
    "max_emulation_error_deg": "the emulation error: in orbit the base is the truth",
    "ft_wrist_max_force_N": "the wrist F/T sensor's overload: only the facility reads the sensor",
    "ft_wrist_max_torque_Nm": "the wrist F/T sensor's overload: only the facility reads the sensor",
    "ft_client_max_force_N": "the client KUKA's flange sensor: no client KUKA in orbit",
    "ft_client_max_torque_Nm": "the client KUKA's flange sensor: no client KUKA in orbit",
}
_FACILITY_FAULTS = {
    "kuka_command_drop": "a KUKA command packet: no KUKA in orbit",
    "kuka_command_delay": "a KUKA command packet: no KUKA in orbit",
    "ft_noise": "an F/T sensor's reading, which only the facility computer uses (integrators, compensation)",
    "ft_bias": "an F/T sensor's reading, which only the facility computer uses (integrators, compensation)",
}
_RANDOM_FAULTS = ("encoder_noise", "torque_sensor_noise")
# Every top-level scenario field and its rule (a test checks the schema has no other): the
# table of docs/truth.md.
FIELD_MAP = {
    "name": "renamed: <name>_truth",
    "description": "renamed: orbit truth of <name>: <description>",
    "plant": "set: reference",
    "dt_s": "kept",
    "duration_s": "kept (a facility run that stopped early still gets the whole duration)",
    "seed": "kept (the LWR sensors' noise draws from it)",
    "satellite": "kept",
    "mount": "kept",
    "arm": "kept: the facility's LWR (joint model, stiffness, damping, rotors, torque loop, friction, tool)",
    "client": "kept (its bumper, gripper and start)",
    "controller": "kept: the flight software and its gains",
    "trajectory": "kept (relative_to: client_handle included)",
    "facility": "dropped, every field listed; initial_momentum moved to initial_momentum",
    "metrics": "kept",
    "safety": "kept but the facility hardware's limits (KUKA, workspace, emulation, F/T overload), dropped and listed",
    "initial_momentum": "kept (or facility.initial_momentum moved here)",
    "faults": "kept in order but the facility hardware's (kuka_command_drop, kuka_command_delay, ft_noise, ft_bias), "
              "dropped and listed",
}
_FACILITY_WHY = {
    "kuka_period_cycles": "the KUKA's RSI command period",
    "kuka_delay_periods": "the KUKA command's transport delay",
    "kuka_interpolate": "the KUKA's command interpolation",
    "kuka_home_deg": "the KUKA's start configuration",
    "kuka_servo": "the KUKA's joint servo",
    "kuka_lead_s": "the KUKAs' latency compensation (a lead on their commanded pose)",
    "base_integrator": "the facility computer's virtual-base integrator: in orbit the base is a free body",
    "gravity_compensation": "the lab's gravity compensation: no gravity in orbit",
    "feasibility_check": "the KUKA's pre-run feasibility check",
    "wrench_feedback": "the F/T emulation (the measured wrench fed to the virtual base): in orbit the wrench acts itself",
    "client_robot": "the client's KUKA and mockup: in orbit the client is a free body",
    "passivity": "the emulation's passivity observer and controller",
    "kuka_timeout_periods": "the KUKA's command watchdog",
    "truth": "the truth has no truth of its own",
}


@dataclass(frozen=True)
class Dropped:
    """A field of the facility scenario the truth does not have.

    Attributes:
        field: its dotted path in the facility scenario (``facility.kuka_period_cycles``,
            ``faults.2``).
        value: its value there (plain data).
        why: why it has no meaning in orbit.
    """

    field: str
    value: Any
    why: str

    def as_dict(self) -> dict:
        return {"field": self.field, "value": self.value, "why": self.why}


@dataclass(frozen=True)
class DerivedTruth:
    """The truth's scenario data (not yet validated), what was dropped, and notes."""

    data: dict
    dropped: tuple[Dropped, ...]
    notes: tuple[str, ...]


def truth_data(scn: Scenario) -> DerivedTruth:
    """The mapping of the module docstring, applied to the resolved facility scenario ``scn``.

    Raises:
        ScenarioError: ``scn`` is not a facility scenario (a reference run is its own truth).
    """
    if scn.plant != "facility":
        raise ScenarioError(f"scenario {scn.name!r}: plant: {scn.plant}: only a facility run has an orbit truth "
                            "to derive (a reference run is the truth)")
    data = copy.deepcopy(scenario_data(scn))
    dropped: list[Dropped] = []
    notes: list[str] = []
    # --- facility: the emulation, all of it; its old initial_momentum moves to the top level
    fac = data.pop("facility")
    default_fac = scenario_data_of(FacilityCfg())
    if any(fac["initial_momentum"]):
        data["initial_momentum"] = list(fac["initial_momentum"])
        notes.append("facility.initial_momentum moved to initial_momentum (the reference plant reads that)")
    for key, value in fac.items():  # every field, default or not: none of it exists in orbit
        if key != "initial_momentum":
            dropped.append(Dropped(f"facility.{key}", value, _FACILITY_WHY.get(key, "the facility's emulation")))
    data["facility"] = default_fac
    # --- safety: the limits of the facility's hardware
    default_safety = scenario_data_of(SafetyCfg())
    for key, why in _SAFETY_FACILITY_ONLY.items():
        dropped.append(Dropped(f"safety.{key}", data["safety"][key], why))
        data["safety"][key] = default_safety[key]
    # --- faults: those of the facility's hardware; the others keep their order
    kept = []
    for i, f in enumerate(data["faults"]):
        if f["type"] in _FACILITY_FAULTS:
            dropped.append(Dropped(f"faults.{i}", f, _FACILITY_FAULTS[f["type"]]))
            continue
        if f["type"] in _RANDOM_FAULTS and len(kept) != i:
            notes.append(f"faults.{i} ({f['type']}) is faults.{len(kept)} of the truth: the injector draws fault "
                         "i's noise from the seed's stream i, so its noise is another draw of the same statistics")
        kept.append(f)
    data["faults"] = kept
    # --- identity
    data["plant"] = "reference"
    data["name"] = _truth_name(scn.name)
    data["description"] = f"orbit truth of {scn.name} (facility/truth/derive.py)" + (
        f": {scn.description}" if scn.description else "")
    return DerivedTruth(data, tuple(dropped), tuple(notes))


def scenario_data_of(model) -> dict:
    """A schema block's defaults as plain data (as ``scenario_data`` writes them)."""
    from facility.scenario.record import _plain

    return _plain(model.model_dump(mode="python"))


def _truth_name(name: str) -> str:
    """``<name>_truth``, cut so that it stays a safe name (at most 100 characters)."""
    from facility.run_folder import SAFE_NAME_MAX

    return name[:SAFE_NAME_MAX - len(TRUTH_SUFFIX)] + TRUTH_SUFFIX


def truth_yaml(derived: DerivedTruth, facility_name: str) -> str:
    """The truth's scenario as YAML, the dropped fields listed as comments at its top."""
    head = [f"# The orbit truth of the facility scenario {facility_name} (facility/truth/derive.py, docs/truth.md):",
            "# the same robot, flight software, reference and client on the reference plant; dropped:"]
    head += [f"#   {d.field} = {_one_line(d.value)}  ({d.why})" for d in derived.dropped] or ["#   nothing"]
    head += [f"# note: {n}" for n in derived.notes]
    return "\n".join(head) + "\n" + yaml.safe_dump(derived.data, sort_keys=False, allow_unicode=True, width=120)


def _one_line(value) -> str:
    import json

    return " ".join(json.dumps(value, allow_nan=True).split())


def truth_from_yaml(text: str, source: str) -> Scenario:
    """Validate the truth's YAML (``truth_yaml``) as a scenario file named ``source``.

    Raises:
        ScenarioError: one ``source:line: field: message`` line per problem.
    """
    from facility.scenario.loader import scenario_from_text

    return scenario_from_text(text, source)


def derive_truth(scn: Scenario, source: str = "<orbit truth>") -> tuple[Scenario, DerivedTruth, str]:
    """(the truth's validated Scenario, the derivation, its YAML text) of the facility scenario ``scn``.

    Raises:
        ScenarioError: ``scn`` is not a facility scenario, or the derived scenario is refused
            (``source:line: field: message``).
    """
    derived = truth_data(scn)
    text = truth_yaml(derived, scn.name)
    return truth_from_yaml(text, source), derived, text
