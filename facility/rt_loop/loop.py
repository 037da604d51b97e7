"""One cycle of Fig. 8, repeated: sense -> base -> controller -> actuate -> command -> record -> check -> step."""

from __future__ import annotations

import gc
import time
from dataclasses import dataclass, field

import numpy as np

from controllers.base import ControlOutput, Controller
from facility.errors import FacilityError, SafetyStop
from facility.kernels import record_row_into
from facility.plants.base import Plant
from facility.safety.supervisor import Supervisor, Violation
from facility.trace import TraceRecorder

__all__ = ["run_loop", "LoopResult", "STAGES", "stop_after", "fault_status"]

# Stage names of one cycle, in order (benchmarks print them). "base_integrator" reads
# MuJoCo's base on the reference plant; "gravity_torque_loop" and "kuka_ik_servo" are the
# facility's. The row is recorded and checked before the physics step, so a command the
# supervisor refuses is never applied.
STAGES = ("sensors", "base_integrator", "controller", "gravity_torque_loop", "kuka_ik_servo",
          "recording", "supervisor", "mujoco_step", "viewer")


@dataclass
class LoopResult:
    steps_done: int
    status: str
    wall_s: float
    stage_ns: np.ndarray | None = None  # (steps, len(STAGES)) when profiling
    clock: dict = field(default_factory=dict)
    violation: Violation | None = None  # what stopped the run, when status is "safety_stop"
    stage_names: tuple = STAGES  # the columns of stage_ns (the compiled cycle has its own: facility.compiled)
    path: str = "readable"  # which cycle ran: "readable" (these stages) or "compiled" (facility.compiled)


class StopRequest:
    """Set ``requested`` (e.g. from a SIGINT handler) to end the loop after this cycle."""

    def __init__(self) -> None:
        self.requested = False
        self.reason = "interrupted"


def _fill_row(row, t_s, meas, tau, state, out, ref, plant, flexible, n_extra) -> int:
    """Write one cycle into ``row``; returns the index of the cycle_us column."""
    record_row_into(row, t_s, meas.q_rad, meas.qd_radps, tau, state.base_pos_m,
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
    return c


class _HeldOutput:
    """The output of a cycle whose controller raised SafetyStop: the last applied torque
    (held for the one row that records the failure; never stepped) and the controller's
    last pose and error, NaN if it never produced one."""

    def __init__(self, n: int) -> None:
        self.out = ControlOutput(n)

    def hold(self, last_tau: np.ndarray, last_out: ControlOutput | None) -> ControlOutput:
        o = self.out
        o.tau_Nm[:] = last_tau
        if last_out is None or last_out is o:
            o.error[:] = np.nan
            o.ee_pos_m[:] = np.nan
            o.ee_rot[:] = np.nan
        else:
            o.error[:] = last_out.error
            o.ee_pos_m[:] = last_out.ee_pos_m
            o.ee_rot[:] = last_out.ee_rot
        return o


def run_loop(plant: Plant, controller: Controller, trajectory, steps: int, dt_s: float,
             recorder: TraceRecorder, clock, stop: StopRequest | None = None,
             profile: bool = False, on_block=None, supervisor: Supervisor | None = None,
             ramp_steps: int = 0) -> LoopResult:
    """Run ``steps`` cycles. Every cycle records one row of the documented columns.

    With a ``supervisor`` every row is checked before the physics step; a violation (or a
    SafetyStop from the KUKA command path) ends the run in a controlled way: the KUKA
    holds, the controller's torque is ramped to zero over ``ramp_steps`` further cycles
    (recorded like the others), and the status is "safety_stop". Without one, a
    non-finite state ends the run as "diverged". Every row recorded stays in the recorder.
    """
    stop = stop or StopRequest()
    extra = plant.extra_channels()
    n_extra = len(extra)
    flexible = plant.joints == "flexible"
    stage_ns = np.zeros((steps, len(STAGES)), dtype=np.int64) if profile else None
    perf = time.perf_counter_ns
    status = "ok"
    violation = None
    k = 0
    last_tau = np.zeros(len(plant.tau_limit_Nm)) if hasattr(plant, "tau_limit_Nm") else np.zeros(7)
    # ^ the last torque applied: where a controlled stop ramps down from (zero before the first step)
    check = supervisor.check if supervisor is not None else None
    reference_at = getattr(trajectory, "sample", trajectory)  # the allocation-free path if there is one
    held = _HeldOutput(len(last_tau))  # what a cycle whose controller failed records and applies
    out = None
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
            refused = None
            try:
                out = controller(state, ref)
            except SafetyStop as exc:  # the flight software failed (a plug-in, a bad packet): recorded, then a controlled stop
                refused = exc
                out = held.hold(last_tau, out)
            t3 = perf()
            plant.actuate(out.tau_Nm)
            t4 = perf()
            try:
                plant.command(k)
            except SafetyStop as exc:  # the KUKA cannot follow: recorded, then a controlled stop
                refused = refused or exc
            t5 = perf()
            row = recorder.row()
            c = _fill_row(row, t_s, meas, out.tau_Nm, state, out, ref, plant, flexible, n_extra)
            t6 = perf()
            if check is not None:
                code = check(row)
                if code >= 0 or refused is not None:
                    # The controller's own failure is the cause even when the row it left trips a rule.
                    if refused is not None and (code < 0 or out is held.out):
                        violation = Violation.from_safety_stop(refused, t_s, "safety_stop")
                    else:
                        violation = supervisor.violation(code, t_s)
                    row[c] = (perf() - t0) * 1e-3
                    k += 1
                    break
            elif refused is not None:
                raise refused
            t7 = perf()
            plant.step()
            t8 = perf()
            row[c] = (t8 - t0) * 1e-3
            last_tau[:] = out.tau_Nm
            t9 = t8
            if (k + 1) % recorder.flush_rows == 0:
                if check is None:
                    why = plant.instability()  # the supervisor checks MuJoCo's warnings every cycle
                    if why is not None:
                        status = f"diverged by t={t_s:.3f} s: {why}"
                        k += 1
                        break
                if on_block is not None:
                    on_block(k + 1)
                    t9 = perf()
            if profile:
                stage_ns[k] = (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t7 - t6, t8 - t7, t9 - t8)
            if check is None and (not np.isfinite(out.tau_Nm).all() or not np.isfinite(meas.q_rad).all()):
                status = f"diverged: non-finite state or torque at t={t_s:.3f} s"
                k += 1
                break
            if stop.requested:
                status = stop.reason
                k += 1
                break
        else:
            k = steps
        if violation is not None:
            status = "safety_stop"
            k = stop_after(violation, plant, controller, reference_at, recorder, k, dt_s, last_tau, ramp_steps,
                           clock, flexible, n_extra, held, out)
    except Exception as exc:  # noqa: BLE001 - a fault ends the run, the trace is kept
        status, violation = fault_status(exc, plant, k * dt_s, supervised=check is not None)
    finally:
        clock.stop()
        if gc_was_enabled:
            gc.enable()
    wall = time.perf_counter() - t_start
    if stage_ns is not None:
        stage_ns = stage_ns[:k]
    return LoopResult(steps_done=recorder.rows, status=status, wall_s=wall, stage_ns=stage_ns,
                      clock=clock.report(), violation=violation)


def fault_status(exc: Exception, plant, t_s: float, supervised: bool) -> tuple[str, Violation | None]:
    """The run's status (and violation) after ``exc`` ended its loop at ``t_s``.

    If MuJoCo reset an unstable state and the cycle on it failed before the row was
    checked: the supervisor's mujoco_warning rule, without a controlled stop (unsupervised:
    "diverged"). Otherwise the error's own message (a FacilityError) or a fault.
    """
    why = plant.instability()
    if why is not None and supervised:
        return "safety_stop", Violation(
            "mujoco_warning", "mujoco", None, None, t_s,
            f"mujoco_warning: {why} (by t={t_s:.3f} s; then {type(exc).__name__}: {exc})",
            rampable=False, stop_note="no controlled stop: the simulated state is not trustworthy")
    if why is not None:
        return f"diverged by t={t_s:.3f} s: {why}", None
    if isinstance(exc, FacilityError):
        return f"{type(exc).__name__}: {exc}", None
    return f"fault: {type(exc).__name__}: {exc}", None


def stop_after(violation: Violation, plant, controller, reference_at, recorder, k: int, dt_s: float, last_tau,
               ramp_steps: int, clock, flexible: bool, n_extra: int, held: _HeldOutput,
               last_out: ControlOutput | None) -> int:
    """After ``violation`` at cycle k-1 (the readable and the compiled loop): the controlled
    stop (``_controlled_stop``) if the rule allows one and the physics is still trustworthy,
    else the note why not, in ``violation.stop_note``. Returns the cycles done."""
    if violation.rampable and plant.physics_ok():
        k, violation.stop_note = _controlled_stop(plant, controller, reference_at, recorder, k, dt_s, last_tau,
                                                  ramp_steps, clock, flexible, n_extra, held, last_out)
    else:
        violation.stop_note = "no controlled stop: the simulated state is not trustworthy"
    return k


def _controlled_stop(plant, controller, reference_at, recorder, k: int, dt_s: float, last_tau,
                     ramp_steps: int, clock, flexible: bool, n_extra: int, held: _HeldOutput,
                     last_out: ControlOutput | None) -> tuple[int, str | None]:
    """After a violation at cycle k-1: the KUKA holds and the controller's torque goes
    linearly to zero over ``ramp_steps`` cycles, each recorded (the flight software keeps
    running for the record; its torque is not applied). The stop runs to its end even
    past the scenario's duration. Returns the cycles done and, if the stop was cut
    short, why.

    The violating cycle's own command is not applied: its step runs on the previous
    cycle's torque (zero if there was none; the supervisor passed it, so it is finite).
    """
    tau0 = np.nan_to_num(last_tau)
    plant.hold()
    if ramp_steps <= 0:
        return k, None
    try:
        plant.actuate(tau0)
        plant.command(k - 1)
        plant.step()
        out = last_out
        for i in range(1, ramp_steps + 1):
            if not plant.physics_ok():
                return k, f"cut short at t={k * dt_s:.3f} s: {plant.instability() or 'non-finite state'}"
            clock.wait(k)
            t0 = time.perf_counter_ns()
            t_s = k * dt_s
            meas = plant.sense()
            state = plant.base_state(meas, t_s)
            ref = reference_at(t_s)
            try:
                out = controller(state, ref)
            except Exception:  # noqa: BLE001 - its torque is not applied; the record keeps its last pose (NaN if none)
                out = held.hold(tau0, out)
            tau = tau0 * (1.0 - i / ramp_steps)
            plant.actuate(tau)
            plant.command(k)
            row = recorder.row()
            c = _fill_row(row, t_s, meas, tau, state, out, ref, plant, flexible, n_extra)
            plant.step()
            row[c] = (time.perf_counter_ns() - t0) * 1e-3
            k += 1
    except Exception as exc:  # noqa: BLE001 - the stop ends here; the status stays safety_stop
        return recorder.rows, f"cut short at t={k * dt_s:.3f} s: {type(exc).__name__}: {exc}"
    return k, None
