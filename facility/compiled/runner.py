"""The 1 ms loop over a compiled cycle, with the readable loop's contract.

Same rows, the same supervisor check before the physics step, the same controlled stop
(the readable stages run it: ``cycle.sync`` hands them the violating cycle's state),
the same status strings and the trace kept up to a fault (facility.rt_loop.loop.run_loop).
"""

from __future__ import annotations

import gc
import time

import numpy as np

from facility.rt_loop.loop import LoopResult, StopRequest, _controlled_stop, _HeldOutput, fault_status

__all__ = ["run_compiled_loop"]


def run_compiled_loop(cycle, steps: int, dt_s: float, recorder, clock, stop: StopRequest | None = None,
                      profile: bool = False, on_block=None, ramp_steps: int = 0) -> LoopResult:
    """Run ``steps`` cycles of ``cycle`` (facility.compiled.reference.ReferenceCycle).

    Profiling splits a cycle into ``cycle.stages``: the reference sample, the Pinocchio
    calls, the compiled pass (controller algebra, actuators, row, check, mj_step, next
    sensing) and the every-100-rows viewer/progress call.
    """
    stop = stop or StopRequest()
    plant, controller, supervisor = cycle.plant, cycle.controller, cycle.supervisor
    flexible = plant.joints == "flexible"
    # the cycle_us column: after the readable columns and the plant's extra ones (a cycle without extra columns
    # need not say)
    c = getattr(cycle, "cycle_us_column", 55 + (14 if flexible else 0))
    stage_ns = np.zeros((steps, len(cycle.stages)), dtype=np.int64) if profile else None
    perf = time.perf_counter_ns
    status, violation, k = "ok", None, 0
    marks = np.zeros(2, dtype=np.int64) if profile else None
    step = cycle.make_step(marks)
    flush = recorder.flush_rows
    row_of = recorder.row
    gc_was_enabled = gc.isenabled()
    gc.disable()  # a collector pass inside the loop stalls it for milliseconds
    clock.start()
    t_start = time.perf_counter()
    try:
        cycle.sense()
        for k in range(steps):
            clock.wait(k)
            t0 = perf()
            row = row_of()
            code = step(k * dt_s, row)
            t8 = perf()
            row[c] = (t8 - t0) * 1e-3
            if code >= 0:
                cycle.sync(code)
                violation = supervisor.violation(code, k * dt_s)
                k += 1
                break
            t9 = t8
            if (k + 1) % flush == 0 and on_block is not None:
                on_block(k + 1)
                t9 = perf()
            if profile:
                stage_ns[k] = (marks[0] - t0, marks[1] - marks[0], t8 - marks[1], t9 - t8)
            if stop.requested:
                status = stop.reason
                k += 1
                break
        else:
            k = steps
        if violation is not None:
            status = "safety_stop"
            if violation.rampable and plant.physics_ok():
                held = _HeldOutput(len(cycle.last_tau))
                k, violation.stop_note = _controlled_stop(plant, controller, trajectory_sampler(cycle), recorder,
                                                          k, dt_s, cycle.last_tau.copy(), ramp_steps, clock, flexible,
                                                          getattr(cycle, "n_extra", 0), held, controller.out)
            else:
                violation.stop_note = "no controlled stop: the simulated state is not trustworthy"
    except Exception as exc:  # noqa: BLE001 - a fault ends the run, the trace is kept
        status, violation = fault_status(exc, plant, k * dt_s, supervised=True)  # the compiled pass always checks rows
    finally:
        clock.stop()
        if gc_was_enabled:
            gc.enable()
    wall = time.perf_counter() - t_start
    if stage_ns is not None:
        stage_ns = stage_ns[:k]
    return LoopResult(steps_done=recorder.rows, status=status, wall_s=wall, stage_ns=stage_ns,
                      clock=clock.report(), violation=violation, stage_names=cycle.stages, path=cycle.path)


def trajectory_sampler(cycle):
    return getattr(cycle.trajectory, "sample", cycle.trajectory)
