"""The reference plant's contact stages in the compiled cycle: which runs have them, and their set-up.

A reference-plant run with ``arm.tool``, a ``client`` (its body, the probe-plate contact,
``client.bumper``, ``client.gripper``) or ``trajectory.relative_to: client_handle`` takes
the compiled cycle with ``ContactStages`` (facility.compiled.contact_kernels) beside the
free-motion workspace. The readable objects (ClientIO, Bumper, Gripper) stay the
reference implementation: their arrays become views of the compiled workspace, so what
the summary reads from them (the contact impulse, the bumper's state) and what a
controlled stop continues from is what the compiled pass computed; ``Gripper.close`` is
their own, called once, on the cycle the condition holds; so is the hold at capture's latch
(HoldAtCapture.sample on the closing cycle, ReferenceCycle.latch), and the held reference after
it is compiled (contact_kernels.task_held_into).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from facility.compiled import contact_kernels as CK

__all__ = ["ContactStages", "contact_reason", "hold_reason"]

_STAGES = {"ClientIO": ("sample", "record"), "Bumper": ("sample", "apply", "record", "reset"),
           "Gripper": ("update", "close", "distance_speed")}


def contact_reason(plant, trajectory, replaced) -> str | None:
    """Why this reference-plant run's contact stages have no compiled form (None: they have one).

    ``replaced``: facility.compiled.reference._replaced (a patched or overridden stage keeps the run readable)."""
    from controllers.relative_trajectory import TargetRelativeTrajectory
    from controllers.trajectory import MinimumJerkTrajectory

    for obj in (plant.client, plant.bumper, plant.gripper):
        if obj is None:
            continue
        if type(obj).__name__ not in _STAGES:
            return f"{type(obj).__name__} is not one of the readable stages' own classes"
        name = replaced(obj, _STAGES[type(obj).__name__])
        if name is not None:
            return f"{type(obj).__name__}.{name} is not its own (patched or overridden): the readable stages run it"
    if isinstance(trajectory, TargetRelativeTrajectory):
        if type(trajectory) is not TargetRelativeTrajectory or type(trajectory.relative) is not MinimumJerkTrajectory:
            return f"reference {type(trajectory).__name__} has no compiled form yet"
        target = trajectory.target
        if getattr(target, "__self__", None) is not plant or getattr(target, "__func__", None) is not type(plant).handle_pose:
            return "the target-relative reference follows something else than the plant's handle_pose"
        for obj, names in ((trajectory, ("sample",)), (trajectory.relative, ("sample",)), (plant, ("handle_pose",))):
            name = replaced(obj, names)
            if name is not None:
                return f"{type(obj).__name__}.{name} is not its own (patched or overridden): the readable stages run it"
    return None


def hold_reason(plant, hold, replaced) -> str | None:
    """Why this run's hold at capture (controllers.capture_hold.HoldAtCapture) has no compiled form (None: it has
    one): its grasp signal must be the plant's gripper and its frame the servicer's measured satellite frame
    (facility.build.hold_at_capture) or none (inertial); its latch stays the readable object's own call."""
    closed = hold.closed
    if getattr(closed, "__self__", None) is not plant or getattr(closed, "__func__", None) is not type(plant).gripper_closed:
        return "the hold at capture's grasp signal is not the plant's gripper_closed"
    frame = hold.frame
    if frame is not None and (getattr(frame, "__module__", "") != "facility.build"
                              or getattr(frame, "__qualname__", "") != "hold_at_capture.<locals>.satellite_frame"):
        return "the hold at capture is held in a frame other than the servicer's satellite frame (facility.build)"
    return None


class ContactStages:
    """``cws``/``cix`` of one run (contact_kernels' layout) and the Python glue around its kernels.

    Args:
        plant: the ReferencePlant (with a client, or a tool, or both).
        col0: the row's first extra column (55, or 69 with flexible joints).
        relative: the reference is target-relative (the handle's twist is sensed).
    """

    def __init__(self, plant, col0: int, relative: bool) -> None:
        from facility.compiled.mjc import mj_contact_force_fn, mj_forward_fn, mj_object_velocity_fn, time_view

        self.plant = plant
        m, d = plant.model, plant.data
        self.cws = cws = np.zeros(CK.CW_SIZE)
        self.cix = cix = np.zeros(CK.CX_SIZE, dtype=np.int64)
        self.n_extra = len(plant.extra_channels())
        cix[CK.CX_NEXTRA], cix[CK.CX_COL0] = self.n_extra, col0
        cix[CK.CX_HANDLE] = plant._handle_site if relative else -1
        cix[CK.CX_PROBE] = -1
        client = plant.client
        self.client, self.gripper, self.bumper = client, plant.gripper, plant.bumper
        if client is None:  # arm.tool alone: its contact_* / in_contact columns (zero without faults)
            cix[CK.CX_TOOLCOLS] = 1
            cws[CK.CW_TOOL:CK.CW_TOOL + 7] = plant._contact
            plant._contact = cws[CK.CW_TOOL:CK.CW_TOOL + 7]
        else:
            cix[CK.CX_CLIENT] = 1
            cix[CK.CX_QA], cix[CK.CX_VA] = client.qadr, client.vadr
            cix[CK.CX_PROBE], cix[CK.CX_PLATE], cix[CK.CX_TOOLSITE] = client.probe_geom, client.plate_geom, client.tool_site
            cws[CK.CW_DT] = client.dt_s
            # The readable object's arrays become views of the workspace (values kept)
            for name, o, n in (("wrench", CK.CW_COLS + 13, 6), ("force_on_client", CK.CW_FORCE, 3),
                               ("contact_impulse_Ns", CK.CW_IMP, 3)):
                cws[o:o + n] = getattr(client, name)
                setattr(client, name, cws[o:o + n])
            cws[CK.CW_COLS + 19] = client.in_contact
        b = self.bumper
        if b is not None:
            cix[CK.CX_BUMPER], cix[CK.CX_BODY] = 1, b.body
            cws[CK.CW_PFACE:CK.CW_PFACE + 3], cws[CK.CW_NORMAL:CK.CW_NORMAL + 3] = b.p_face, b.normal
            cws[CK.CW_RC:CK.CW_RC + 3] = b.r_c
            cws[CK.CW_BPAR:CK.CW_BPAR + 4] = (b.k, b.c, b.lead_s, b.h)
            for name, o, n in (("wrench", CK.CW_BWRENCH, 6), ("point", CK.CW_BPOINT, 3), ("state", CK.CW_BSTATE, 4)):
                cws[o:o + n] = getattr(b, name)
                setattr(b, name, cws[o:o + n])
        g = self.gripper
        if g is not None:
            cix[CK.CX_GRIPPER], cix[CK.CX_S1], cix[CK.CX_S2] = 1, g.s1, g.s2
            cix[CK.CX_CLOSED] = int(g.closed)
            cix[CK.CX_BYTIME], cix[CK.CX_BYDIST] = int(g.close_at_t_s is not None), int(g.max_distance_m is not None)
            nan = math.nan
            cws[CK.CW_GPAR:CK.CW_GPAR + 4] = (nan if g.close_at_t_s is None else g.close_at_t_s,
                                               nan if g.max_distance_m is None else g.max_distance_m,
                                               nan if g.max_speed_mps is None else g.max_speed_mps, g.after_t_s)
            cws[CK.CW_COLS + 20] = 1.0 if g.closed else 0.0
        self.probe = int(cix[CK.CX_PROBE]) >= 0
        self.pending, self.due = False, False  # defer / after
        self.hold = None  # set_hold: the hold at capture (latch_due: it latches this cycle; held: latched)
        self.latch_due, self.held = False, False
        self.m, self.d = m, d
        self.m_addr, self.d_addr = m._address, d._address
        from facility.compiled.cfunc import address_of
        from facility.compiled.mjc import mju_quat2mat_fn

        # C functions by address (facility.compiled.cfunc: a ctypes function object as a kernel argument costs
        # numba's slow dispatch path, ~90 us a call)
        self.fwd, self.objvel = address_of(mj_forward_fn()), address_of(mj_object_velocity_fn())
        self.contact_force, self.quat2mat = address_of(mj_contact_force_fn()), address_of(mju_quat2mat_fn())
        self.cfn = np.array([self.fwd, self.objvel, self.quat2mat], dtype=np.int64)
        self.time_v = time_view(d)
        self.xfrc, self.xpos, self.xmat, self.xipos = d.xfrc_applied, d.xpos, d.xmat, d.xipos
        self.site_xpos, self.site_xmat = d.site_xpos, d.site_xmat

    def sense(self) -> None:
        """The first cycle's contact sensing (later ones end contact_step_into): mj_forward and client_sense_into."""
        if self.client is None:
            return
        mujoco.mj_forward(self.m, self.d)  # once, before the clock: the bindings' call
        d = self.d
        due = CK.client_sense_into(self.cws, self.cix, d.qpos, d.qvel, self.xpos, self.xmat, self.xipos,
                                   self.site_xpos, self.site_xmat, self.time_v, self.m_addr, self.d_addr,
                                   self.objvel, self.quat2mat)
        self.defer(-1 - due)

    def defer(self, code: int) -> None:
        """After a sensing that ended with ``code`` (contact_step_into's -1, or -2: the gripper's condition
        holds): whether the next cycle starts with ``after`` (MuJoCo has contacts, or the gripper closes).
        Deferred to the start of the cycle the sensing is for, so that the sensing after a run's last step
        (the compiled pass senses at the end of every step) adds nothing: no contact impulse, no capture."""
        self.due = code < -1
        self.pending = self.due or (self.probe and self.d.ncon > 0)

    def after(self) -> None:
        """At the start of a cycle whose sensing ``defer`` marked (nothing has touched MjData since):
        the contacts, when MuJoCo has some; the gripper's closing (ReferencePlant.sense's order)."""
        self.pending = False
        if self.probe and self.d.ncon:
            con = self.d.contact
            CK.contacts_into(self.cws, self.cix, con.geom1, con.geom2, con.pos, con.frame, self.site_xpos,
                             self.site_xmat, self.m_addr, self.d_addr, self.contact_force)
        if self.due:
            self.gripper.close(self.m, self.d, self.d.time)
            self.cix[CK.CX_CLOSED] = 1
            self.cws[CK.CW_COLS + 20] = 1.0
            self.latch_due = self.hold is not None and not self.held  # the hold latches at this cycle's reference

    def set_hold(self, hold) -> None:
        """The run's hold at capture (controllers.capture_hold.HoldAtCapture, hold_reason passed)."""
        self.hold = hold
        self.cix[CK.CX_HOLD] = CK.HOLD_INERTIAL if hold.frame is None else CK.HOLD_SATELLITE
        if hold.latched_t_s is not None:  # latched already (a gripper closed before the run)
            self.latched(hold)

    def latched(self, hold) -> None:
        """After the readable latch (HoldAtCapture._latch): its held pose into the workspace, held from now on."""
        self.cws[CK.CW_HPOS:CK.CW_HPOS + 3] = hold.held_pos_m
        self.cws[CK.CW_HROT:CK.CW_HROT + 9] = hold.held_rot.ravel()
        self.cix[CK.CX_LATCHED] = 1
        self.latch_due, self.held = False, True

    def sync(self) -> None:
        """The readable objects' scalars (their arrays are the workspace's views)."""
        if self.client is not None:
            self.client.in_contact = float(self.cws[CK.CW_COLS + 19])
