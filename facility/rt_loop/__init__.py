"""The multi-rate 1 ms loop of the paper's Fig. 8, shared by both plants."""

from facility.rt_loop.clock import AsFastAsPossible, PacedClock
from facility.rt_loop.loop import LoopResult, run_loop

__all__ = ["AsFastAsPossible", "PacedClock", "LoopResult", "run_loop"]
