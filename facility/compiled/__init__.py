"""The 1 ms cycle as compiled passes around the Pinocchio calls (issue 15).

The readable stages (facility.plants, controllers, facility.rt_loop.loop) stay the
reference implementation; ``compiled_cycle`` offers a compiled form of a run when every
stage of it has one (the reference plant: facility.compiled.reference; the facility in
free motion: facility.compiled.facility), and ``run_compiled_loop`` drives it with the readable loop's
contract (rows, supervisor, controlled stop, status). docs/architecture.md, Speed.
"""

from facility.compiled.select import compiled_cycle
from facility.compiled.runner import run_compiled_loop

__all__ = ["compiled_cycle", "run_compiled_loop"]
