"""One cycle of Fig. 8, repeated: sense -> base -> controller -> actuate -> command -> step -> record."""

from __future__ import annotations

import gc
import time
from dataclasses import dataclass, field

import numpy as np

from controllers.base import Controller
from facility.kernels import record_row_into
from facility.plants.base import Plant
from facility.trace import TraceRecorder

__all__ = ["run_loop", "LoopResult", "STAGES"]

# Stage names of one cycle (benchmarks print them). "base_integrator" reads MuJoCo's base
# on the reference plant; "gravity_torque_loop" and "kuka_ik_servo" are the facility's.
STAGES = ("sensors", "base_integrator", "controller", "gravity_torque_loop", "kuka_ik_servo",
          "mujoco_step", "recording", "viewer")


@dataclass
class LoopResult:
    steps_done: int
    status: str
    wall_s: float
    stage_ns: np.ndarray | None = None  # (steps, len(STAGES)) when profiling
    clock: dict = field(default_factory=dict)


class StopRequest:
    """Set ``requested`` (e.g. from a SIGINT handler) to end the loop after this cycle."""

    def __init__(self) -> None:
        self.requested = False
        self.reason = "interrupted"


def run_loop(plant: Plant, controller: Controller, trajectory, steps: int, dt_s: float,
             recorder: TraceRecorder, clock, stop: StopRequest | None = None,
             profile: bool = False, on_block=None) -> LoopResult:
    """Run ``steps`` cycles. Every cycle records one row of the documented columns.

    A fault (a non-finite state, a SafetyStop from the plant) ends the loop with a
    status naming it; every row recorded up to then stays in the recorder.
    """
    stop = stop or StopRequest()
    extra = plant.extra_channels()
    n_extra = len(extra)
    flexible = plant.joints == "flexible"
    stage_ns = np.zeros((steps, len(STAGES)), dtype=np.int64) if profile else None
    perf = time.perf_counter_ns
    status = "ok"
    k = 0
    reference_at = getattr(trajectory, "sample", trajectory)  # the allocation-free path if there is one
    gc_was_enabled = gc.isenabled()
    gc.disable()  # a collector pass inside the loop stalls it for milliseconds
    clock.start()
    t_start = time.perf_counter()
    try:
        for k in range(steps):
            clock.wait(k)
            t0 = perf()
            t_s = k * dt_s
            meas = plant.sense()
            t1 = perf()
            state = plant.base_state(meas, t_s)
            t2 = perf()
            ref = reference_at(t_s)
            out = controller(state, ref)
            t3 = perf()
            plant.actuate(out.tau_Nm)
            t4 = perf()
            plant.command(k)
            t5 = perf()
            plant.step()
            t6 = perf()
            row = recorder.row()
            record_row_into(row, t_s, meas.q_rad, meas.qd_radps, out.tau_Nm, state.base_pos_m,
                            state.base_quat_wxyz, state.base_lin_vel_mps, state.base_ang_vel_radps,
                            out.ee_pos_m, out.ee_rot, ref.pos_m, ref.rot, out.error)
            c = 55
            if flexible:
                row[c:c + 7] = meas.theta_rad
                row[c + 7:c + 14] = meas.tau_sensor_Nm
                c += 14
            if n_extra:
                plant.record_extra(row[c:c + n_extra])
                c += n_extra
            t7 = perf()
            row[c] = (t7 - t0) * 1e-3
            t8 = t7
            if (k + 1) % recorder.flush_rows == 0:
                why = plant.instability()  # checked per block: cheap, and before the viewer sees it
                if why is not None:
                    status = f"diverged by t={t_s:.3f} s: {why}"
                    k += 1
                    break
                if on_block is not None:
                    on_block(k + 1)
                    t8 = perf()
            if profile:
                stage_ns[k] = (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t7 - t6, t8 - t7)
            if not np.isfinite(out.tau_Nm).all() or not np.isfinite(meas.q_rad).all():
                status = f"diverged: non-finite state or torque at t={t_s:.3f} s"
                k += 1
                break
            if stop.requested:
                status = stop.reason
                k += 1
                break
        else:
            k = steps
    except Exception as exc:  # noqa: BLE001 - a fault ends the run, the trace is kept
        from facility.errors import FacilityError

        why = plant.instability()
        if why is not None:
            status = f"diverged by t={k * dt_s:.3f} s: {why}"
        elif isinstance(exc, FacilityError):
            status = f"{type(exc).__name__}: {exc}"
        else:
            status = f"fault: {type(exc).__name__}: {exc}"
    finally:
        clock.stop()
        if gc_was_enabled:
            gc.enable()
    wall = time.perf_counter() - t_start
    if stage_ns is not None:
        stage_ns = stage_ns[:k]
    return LoopResult(steps_done=k, status=status, wall_s=wall, stage_ns=stage_ns, clock=clock.report())
