"""``facility.passivity``: the facility's energy compensation at the client F/T port (issue 13).

Only a facility run with a client uses it (facility.client_robot.rig); without a client the
block is inert (no observer, no columns, whatever it says). With a client the observer's
bookkeeping is on by default (``observe``: port_energy_J in the trace, port_energy_min_J and
emulation_energy_J in the summary; it acts on nothing, every other column is bit-identical
to ``observe: false``); the compensation (``delay``, ``integrator``) is off by default.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from facility.passivity.observer import ALPHA_MAX_NS_PER_M, F_FLOOR_N, V_FLOOR_MPS
from facility.validation import Strict

__all__ = ["PassivityCfg"]


class PassivityCfg(Strict):
    """Time-domain passivity at the client F/T port (docs/passivity.md)."""

    observe: bool = Field(True, description="with a client: run the client port's passivity observer and record port_energy_J, passivity_alpha_{x,y,z} (bookkeeping only, no action unless delay: true); on by default, false turns it off")
    delay: bool = Field(False, description="the delay's passivity controller: variable damping on the virtual client that dissipates the energy the loop's delay creates (implies observe)")
    integrator: bool = Field(False, description="the virtual client's passive integrator (facility.client.virtual 'passive': its rotational excess paid back) instead of 'midpoint'")
    alpha_max_Ns_per_m: float = Field(ALPHA_MAX_NS_PER_M, gt=0.0, le=1e7, allow_inf_nan=False, description="cap of the damping [N s/m]; default 2 sqrt(1e5 N/m x 200 kg), the map's stiffest contact critically damped. Above it the damper's own limit 1 / (2 b) always holds (b the body's mobility in the step: m / h = 2e5 N s/m for the 200 kg client at 1 ms), where a step keeps at least a third of the velocity and never reverses it (docs/passivity.md section 2)")
    f_floor_N: float = Field(F_FLOOR_N, ge=0.0, le=100.0, allow_inf_nan=False, description="a contact between the servicer's tool and the client (the two-body port): the controller acts only while the measured contact force is at least this [N] (the port closed: after the bodies separate a force between them would act at a distance); default a plausible F/T sensor resolution. Not used against a bumper")
    v_floor_mps: float = Field(V_FLOOR_MPS, ge=0.0, le=1.0, allow_inf_nan=False, description="no damping below this commanded speed [m/s] (the KUKA's resolution per second)")
    in_flight: Literal["net", "reserve", "none"] = Field("net", description="what the delay's controller does with the energy in flight, F d (d = x_c - x_r, the displacement the virtual client has commanded and the KUKA has not rendered yet): net (default) drives the port's E to -F d, both signs, so it dissipates only the net energy the loop creates; reserve drives E to max(-F d, 0) (pays energy owed to the environment early, keeps E >= -1e-3 J longer, over-dissipates); none drives E to 0 (the textbook controller: pays the energy in flight as if created) (docs/passivity.md section 2b)")
    port_axes: Literal["inertial", "normal", "velocity"] = Field("inertial", description="a contact between the servicer's tool and the client (the two-body port): inertial (default) runs the delay's controller per inertial axis, each axis damped when its own share of E falls short; normal controls the port's total E and damps only along the measured force's direction (the contact normal); velocity controls the total and damps along the relative velocity (the least momentum for the energy removed) (docs/passivity.md section 7d). Not used against a bumper")
    rule_in_flight: Literal["first_order", "second_order"] = Field("first_order", description="the energy rule's estimate of the energy the loop created, -(E + W), W the energy in flight (the contact force's work over the displacement commanded and not yet rendered): first_order (default) W = F . d, a lower bound of the created energy for any unilateral spring (never reads more than a passive contact lets the loop hold); second_order W = F . d - k (n . d)^2 / 2 (|F|^2 / 2k once the contact opens within d), exact for a linear spring, k estimated from the force's rate over the rendered motion's: it reads at least as much, so it stops an unstable loop sooner (facility/passivity/in_flight.py, docs/passivity.md section 6d). Only against a bumper")
    max_emulation_energy_J: float | None = Field(None, gt=0.0, allow_inf_nan=False, description="safety stop (rule emulation_energy) when the observed energy the loop created exceeds this [J]; null: no rule (needs observe or delay)")

    @model_validator(mode="after")
    def _rule_needs_the_observer(self):
        if self.max_emulation_energy_J is not None and not (self.observe or self.delay):
            raise ValueError("max_emulation_energy_J needs the observer: set observe: true (or delay: true)")
        return self
