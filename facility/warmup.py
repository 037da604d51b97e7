"""Compile a scenario's 1 ms kernels before its clock starts, and say so when it takes long.

numba compiles each kernel the first time it is called and keeps the machine code in its
cache (``cache=True``: ``__pycache__`` beside the sources, or ``NUMBA_CACHE_DIR``). On a
fresh clone nothing is cached and the compile takes ~25 s on a 2-core machine
(docs/architecture.md, Start-up); afterwards a run loads the cache in ~0.2 s. This
module compiles only the kernels the scenario's plant, joints, controller and faults
use, each for the argument types the loop passes (so the loop itself never compiles:
tests/test_kernels.py checks that no kernel gains a specialization once a run has
started), and tells a caller before a cold compile starts.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["warm_up_for", "warm_up_check_row", "COMPILE_MESSAGE"]

COMPILE_MESSAGE = ("compiling the 1 ms kernels, first run only (about 30 s on 2 cores; "
                   "later runs load them from numba's cache)")
# Past this, a warm-up that found every cache file is compiling anyway (a stale cache,
# e.g. after a source edit): say so then. A cache load takes ~0.2 s.
_SLOW_S = 3.0


def _dispatchers(scn) -> list:
    """The numba dispatchers whose cache decides whether this scenario's warm-up compiles."""
    import controllers.kernels as ck
    import facility.kernels as fk
    from facility.safety.supervisor import check_row

    out = [ck.reduce_free_floating, ck.load_servicer_state, ck.pose_error_into, ck.min_jerk_segment_into,
           fk.record_row_into, check_row]
    out.append(ck.jacobian_transpose_law if scn.controller.type == "jacobian_transpose"
               else ck.feedback_linearization_law)
    if scn.plant == "facility":
        from facility.kuka_ik import kernels as ikk

        out += [fk.servo_into, fk.solve6, fk.momentum_form_advance, fk.rotate_t_into, ikk.ik_solve_into,
                ikk.flange_target_into]
    if _wrench_feedback(scn):
        from facility.base_integrator.wrench import wrench_impulse_into

        out.append(wrench_impulse_into)
    if scn.arm.friction.model == "stribeck":
        from facility.friction import _friction_into

        out.append(_friction_into)
    if _ft_sensor(scn):
        from facility.tool.ft_sensor import process_into

        out.append(process_into)
    out += [d for d, _ in _contact_kernels(scn)]
    if _virtual_client(scn):
        import facility.client.virtual_kernels as vk

        out += [vk.step_into, vk.set_state_into, vk.wrench_to_com_into]
    return out


def _compiled_cycle(scn) -> bool:
    """The run will take the compiled cycle (facility.compiled) unless asked not to."""
    from facility.compiled.warmup import takes_compiled_cycle

    return takes_compiled_cycle(scn)


def _contact_kernels(scn) -> list:
    """(dispatcher, warm-up call) of issue 12's kernels this scenario runs: the target-relative
    reference, the facility's client side (the handle pose, the flange wrench's mapping)."""
    out = []
    z3, z6 = np.zeros(3), np.zeros(6)
    if scn.trajectory.relative_to is not None:
        from controllers.relative_trajectory import compose_into

        out.append((compose_into, lambda: compose_into(z3, np.eye(3), z3, z3, z3, np.eye(3), z6, z6, z3.copy(),
                                                       np.eye(3), z6.copy(), z6.copy())))
    if _virtual_client(scn):
        from controllers.kernels import cross_into
        from facility.client_robot import kernels as crk

        out.append((cross_into, lambda: cross_into(z3, z3, z3.copy())))
        out.append((crk.flange_wrench_to_com_into, crk.warm_up))
    return out


def _ft_sensor(scn) -> bool:
    """The facility reads an F/T sensor: the wrist's (arm.tool with ft_sensor), or the client flange's."""
    tool = getattr(scn.arm, "tool", None)
    return scn.plant == "facility" and ((tool is not None and tool.ft_sensor) or getattr(scn, "client", None) is not None)


def _virtual_client(scn) -> bool:
    """The facility renders a client: its virtual rigid body (facility/client/virtual.py) runs each cycle."""
    return scn.plant == "facility" and getattr(scn, "client", None) is not None


def _wrench_feedback(scn) -> bool:
    """The facility's virtual base integrates the wrist F/T wrench (eq. 1 with F_e) each cycle."""
    return scn.plant == "facility" and bool(getattr(scn, "wrench_feedback", False))


def _cache_missing(dispatchers) -> bool:
    """True if some kernel has no fresh numba cache index (it will compile): no index file, or one
    whose stamp is not its sources' any more (controllers.numba_cache: an edit to the kernel's file
    or to a module it imports).

    Reads numba's cache file object (an internal of numba 0.6x); if that is not there, says
    False and leaves the message to the slow-warm-up timer.
    """
    for d in dispatchers:
        try:
            cache_file = d._cache._cache_file
            index = cache_file._index_path
        except AttributeError:
            return False
        if not Path(index).exists():
            return True
        try:
            if not cache_file._load_index():  # {}: stale (another stamp, another numba) or empty
                return True
        except Exception:  # noqa: BLE001 - an unreadable index is a compile, as numba treats it
            return True
    return False


def warm_up_check_row() -> None:
    """The supervisor's check, with the types it is called with (MuJoCo's warning counters are a
    strided int32 view)."""
    from facility.safety.supervisor import check_row

    warn = np.zeros(4, dtype=np.int32)[::2]
    check_row(np.zeros(3), np.zeros(3), np.ones(3), np.zeros((0, 4), dtype=np.int64), np.zeros(0), np.zeros(0),
              warn, np.ones(len(warn), dtype=np.bool_), np.zeros(4))


def _compile(scn, helper=None) -> None:
    """Every kernel ``scn`` uses, in one order whether or not a helper (facility.warmup_helper) compiles
    the lab's part meanwhile: the controllers' first, then (the helper joined, its part in the cache)
    the lab's and the rest."""
    from facility.kernels import warm_up, warm_up_lab
    from facility.warmup_helper import join

    laws = (scn.controller.type,) if scn.controller.type in ("jacobian_transpose", "feedback_linearization") else None
    warm_up(facility_plant=False, flexible=scn.arm.joints == "flexible", laws=laws)
    join(helper)
    if scn.plant == "facility":
        warm_up_lab()
    warm_up_check_row()
    if _wrench_feedback(scn):  # the virtual base's wrench term (facility.base_integrator.wrench)
        from facility.base_integrator.wrench import wrench_impulse_into

        z3 = np.zeros(3)
        wrench_impulse_into(np.zeros(6), z3, z3, np.array([1.0, 0.0, 0.0, 0.0]), 0.001, np.zeros(6), np.zeros(6),
                            False, np.zeros(6), np.zeros(3), 1.0)
    if scn.faults:
        from facility.faults.kernels import warm_up as warm_up_faults

        warm_up_faults()
    if scn.arm.friction.model == "stribeck":
        from facility.friction import warm_up as warm_up_friction

        warm_up_friction()
    if _ft_sensor(scn):
        from facility.tool.ft_sensor import warm_up as warm_up_ft

        warm_up_ft()
    for _, call in _contact_kernels(scn):
        call()
    if _virtual_client(scn):
        from facility.client.virtual_kernels import warm_up as warm_up_virtual_client

        warm_up_virtual_client()
    _warm_up_bumper(scn)
    if _compiled_cycle(scn):  # loaded if cached; else compiled in the background (facility.compiled.warmup)
        from facility.compiled.warmup import prepare

        prepare(scn)


def warm_up_for(scn, notify: Callable[[str], None] | None = None) -> bool:
    """Compile (or load) the kernels ``scn`` uses; True if it compiled.

    Args:
        scn: the validated Scenario.
        notify: called with COMPILE_MESSAGE before a cold compile starts (or once the
            warm-up has taken _SLOW_S), at most once; None: silent (sweep workers). Given (a
            command's own warm-up), a cold compile also runs part of the kernels in a second
            process on the other core (facility.warmup_helper); silent warm-ups never do.
    """
    from facility.warmup_helper import parts_for, start as start_helper, stop as stop_helper

    dispatchers = _dispatchers(scn)
    said = threading.Event()

    def say() -> None:
        if notify is not None and not said.is_set():
            said.set()
            notify(COMPILE_MESSAGE)

    cold = _cache_missing(dispatchers)
    if cold:
        say()
    # a command's cold start (notify given; never a sweep worker's silent warm-up): part of the compile on the
    # other core (facility.warmup_helper)
    helper = start_helper(parts_for(scn)) if cold and notify is not None else None
    timer = threading.Timer(_SLOW_S, say) if notify is not None and not cold else None
    if timer is not None:
        timer.daemon = True
        timer.start()
    try:
        _compile(scn, helper)
    finally:
        stop_helper(helper)
        if timer is not None:
            timer.cancel()
    return cold


def _warm_up_bumper(scn) -> None:
    """Issue 13's kernels: the bumper's (facility.client.bumper) when the scenario has one, the
    client port's passivity observer (facility.passivity.observer) when facility.passivity asks for it."""
    client = getattr(scn, "client", None)
    if client is not None and client.bumper is not None:
        from facility.client.bumper import warm_up as warm_up_bumper

        warm_up_bumper()
    pas = getattr(scn.facility, "passivity", None) if scn.plant == "facility" else None
    if client is not None and pas is not None and (pas.observe or pas.delay):
        from facility.passivity.observer import warm_up as warm_up_observer
        from facility.passivity.port import warm_up as warm_up_port

        warm_up_observer()
        warm_up_port()
