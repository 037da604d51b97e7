"""Energy-consistent emulation (issue 13): the delayed bounce on paper, time-domain passivity, port energy.

Modules: ``analysis`` (closed forms of the delayed spring-damper bounce), ``observer``
(passivity observer and controller, per axis), ``energy`` (port-energy bookkeeping and the
summary ``energy`` block), ``delay_id`` (the facility's effective loop delay from a trace),
``loop`` (a sampled admittance loop with delay: the facility's contact loop in one dimension),
``in_flight`` (the energy in flight at a contact port to second order, the energy rule's option).
Pure: nothing here imports a plant.
"""
