"""One batch of bare 1 ms cycles, timed: the loop the interleaved plant benchmarks share.

sense, base state, controller, actuate, (command,) step, with no recording, no supervisor
and no viewer: what a stage added to a plant costs, without the loop's bookkeeping.
"""

from __future__ import annotations

import time


def batch_us(setup, k0: int, n: int, command: bool = True, dt_s: float = 1e-3) -> float:
    """Cycles k0 .. k0+n-1 of ``setup`` (facility.build's Setup) [us a cycle, mean of the batch].

    ``command``: include the plant's command stage (the facility's KUKAs; a no-op call on
    the reference plant).
    """
    plant, ctrl, traj = setup.plant, setup.controller, setup.trajectory
    ref = getattr(traj, "sample", traj)
    t = time.perf_counter()
    for k in range(k0, k0 + n):
        meas = plant.sense()
        out = ctrl(plant.base_state(meas, k * dt_s), ref(k * dt_s))
        plant.actuate(out.tau_Nm)
        if command:
            plant.command(k)
        plant.step()
    return (time.perf_counter() - t) / n * 1e6
