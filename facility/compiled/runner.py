"""The 1 ms loop over a compiled cycle, with the readable loop's contract.

Same rows, the same supervisor check before the physics step, the same controlled stop
(the readable stages run it: ``cycle.sync`` hands them the violating cycle's state),
the same status strings and the trace kept up to a fault (facility.rt_loop.loop.run_loop).
"""

from __future__ import annotations

import gc
import time

import numpy as np

from facility.rt_loop.loop import LoopResult, StopRequest, _HeldOutput, fault_status, stop_after
from facility.safety.supervisor import Violation

__all__ = ["run_compiled_loop"]


def run_compiled_loop(cycle, steps: int, dt_s: float, recorder, clock, stop: StopRequest | None = None,
                      profile: bool = False, on_block=None, ramp_steps: int = 0) -> LoopResult:
    """Run ``steps`` cycles of ``cycle`` (facility.compiled.reference.ReferenceCycle or
    facility.compiled.facility.FacilityCycle).

    Profiling splits a cycle into ``cycle.stages`` (the reference's: the Python glue, the
    Pinocchio calls, the compiled pass (controller algebra, actuators, row, check, mj_step,
    next sensing); the facility's: facility.compiled.facility), the last one the
    every-100-rows viewer/progress call.
    """
    stop = stop or StopRequest()
    plant, controller, supervisor = cycle.plant, cycle.controller, cycle.supervisor
    flexible = plant.joints == "flexible"
    n_extra = getattr(cycle, "n_extra", 0)  # the plant's extra columns the compiled pass writes (facility: 35)
    c = 55 + (14 if flexible else 0) + n_extra  # the cycle_us column, after the readable and the extra columns
    stage_ns = np.zeros((steps, len(cycle.stages)), dtype=np.int64) if profile else None
    perf = time.perf_counter_ns
    status, violation, k = "ok", None, 0
    marks = np.zeros(len(cycle.stages) - 2, dtype=np.int64) if profile else None
    step = cycle.make_step(marks)
    flush = recorder.flush_rows
    row_of = recorder.row
    refusable = hasattr(cycle, "refused")  # the facility's cycle; the reference's has no Python stage that refuses
    gc_was_enabled = gc.isenabled()
    gc.disable()  # a collector pass inside the loop stalls it for milliseconds
    t_start = time.perf_counter()
    try:
        # The first cycle's sensing before the clock starts: it is no cycle's work (the loop's first deadline is
        # t0), and a paced run's first cycle started late by it (634 us on a quiet machine, paper_hil_jt).
        cycle.sense()
        clock.start()
        t_start = time.perf_counter()
        for k in range(steps):
            clock.wait(k)
            t0 = perf()
            row = row_of()
            code = step(k * dt_s, row)
            t8 = perf()
            row[c] = (t8 - t0) * 1e-3
            refused = cycle.refused if refusable else None  # a Python stage's SafetyStop (the facility's KUKA IK)
            if code >= 0 or refused is not None:
                cycle.sync(code if code >= 0 else None)
                # As the readable loop: the stage's own failure is the cause unless the row broke a rule too.
                violation = (Violation.from_safety_stop(refused, k * dt_s, "safety_stop") if code < 0
                             else supervisor.violation(code, k * dt_s))
                k += 1
                break
            t9 = t8
            if (k + 1) % flush == 0 and on_block is not None:
                on_block(k + 1)
                t9 = perf()
            if profile:
                stage_ns[k, 0] = marks[0] - t0
                stage_ns[k, 1:-2] = np.diff(marks)
                stage_ns[k, -2:] = (t8 - marks[-1], t9 - t8)
            if stop.requested:
                status = stop.reason
                k += 1
                break
        else:
            k = steps
        if violation is None:  # the readable objects end where the run ended (as after the readable loop)
            cycle.sync()
        if violation is not None:
            status = "safety_stop"
            k = stop_after(violation, plant, controller, trajectory_sampler(cycle), recorder, k, dt_s,
                           cycle.last_tau.copy(), ramp_steps, clock, flexible, n_extra,
                           _HeldOutput(len(cycle.last_tau)), controller.out)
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
