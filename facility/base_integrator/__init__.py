"""The virtual satellite base: integrated every cycle from the measured LWR joints (Fig. 8)."""

from facility.base_integrator.integrator import MODES, VirtualBaseIntegrator

__all__ = ["VirtualBaseIntegrator", "MODES"]
