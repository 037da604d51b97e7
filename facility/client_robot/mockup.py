"""The client's KUKA and the client mockup in the lab scene (built only when a scenario has a client).

``add_client_robot`` edits the lab spec (facility.models.lab_spec) in place:

* a second KUKA of ``mjcf/kuka.xml`` (prefix ``client_kuka/``) on the floor at
  ``facility.client_robot.base_pos_m``, turned ``base_yaw_deg`` about the lab's z axis;
* on its flange (``client_kuka/attachment_site``), the client mockup: body ``client``
  (the name the gripper's weld and facility.client.capture know), its frame the client
  frame at ``mount_pos_m``/``mount_quat_wxyz`` in the flange frame, with the mockup's own
  mass, COM and inertia (``MockupCfg``) and the client's plate and handle from
  ``ClientParams`` (facility.client.model.add_client_geometry: the orbit's client and the
  mockup share one geometry);
* the flange F/T sensor: site ``client_ft`` at the flange (the mounting interface, axes
  the flange's) on the mockup body, a MuJoCo force + torque sensor pair on it (the wrist
  sensor's model: the interaction wrench between the mockup and the flange link);
* the probe-plate contact pair and the gripper weld of facility.client.model with the
  client's ContactParams, and the gripper's grasp site on the LWR's tool body;
* the old bolted target mockup (``target/mockup``, ``target/fixture``) removed: the client
  mockup on its robot replaces it.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from facility.client.model import CLIENT_BODY, ClientParams, add_client_geometry, add_contact_and_grasp
from facility.errors import ModelError
from facility.models import LWR_PREFIX, MJCF_DIR, PROBE_GEOM, TOOL_BODY, ToolParams

__all__ = ["CLIENT_KUKA_PREFIX", "CLIENT_FT_SITE", "CLIENT_FT_FORCE", "CLIENT_FT_TORQUE", "GRASP_SITE",
           "add_client_robot", "edge_frame_inertia", "mockup_inertia"]

CLIENT_KUKA_PREFIX = "client_kuka/"
CLIENT_FT_SITE = "client_ft"
CLIENT_FT_FORCE = "client_ft_force"
CLIENT_FT_TORQUE = "client_ft_torque"
GRASP_SITE = LWR_PREFIX + "gripper_grasp"  # the reference plant's name for the same site


def edge_frame_inertia(mass_kg: float, size_m) -> np.ndarray:
    """Principal inertia [kg m^2] of a frame of 12 thin uniform rods on the edges of a box
    of full sizes ``size_m`` (a, b, c) [m], total mass ``mass_kg``, about its centre.

    Per axis x: the 4 rods along x (length a at y = +-b/2, z = +-c/2) give m_a (b^2 + c^2) / 4
    each, the 4 along y m_b (b^2 / 12 + c^2 / 4), the 4 along z m_c (c^2 / 12 + b^2 / 4);
    the rods' masses are in proportion to their lengths.
    """
    a, b, c = (float(x) for x in size_m)
    lam = mass_kg / (4.0 * (a + b + c))
    ma, mb, mc = lam * a, lam * b, lam * c

    def axis(la, lb, lc, ma_, mb_, mc_):  # about the axis along which the "a" rods lie
        return 4.0 * (ma_ * (lb * lb + lc * lc) / 4.0 + mb_ * (lb * lb / 12.0 + lc * lc / 4.0)
                      + mc_ * (lc * lc / 12.0 + lb * lb / 4.0))

    return np.array([axis(a, b, c, ma, mb, mc), axis(b, a, c, mb, ma, mc), axis(c, a, b, mc, ma, mb)])


def mockup_inertia(robot_cfg, client: ClientParams) -> np.ndarray:
    """The mockup's principal inertia (client axes): the scenario's, else the edge frame's."""
    mk = robot_cfg.mockup
    if mk.inertia_kgm2 is not None:
        return np.asarray(mk.inertia_kgm2, float)
    from facility.client.model import uniform_box_size_m

    return edge_frame_inertia(mk.mass_kg, uniform_box_size_m(client.mass_kg, client.inertia_kgm2))


def add_client_robot(spec: mujoco.MjSpec, robot_cfg, client: ClientParams, tool: ToolParams | None,
                     grasp_point_m=None) -> None:
    """The client's KUKA, the mockup with its F/T sensor, the contact pair and the weld (in place).

    ``grasp_point_m``: the gripper's grasp point in the tool frame [m] (None: no gripper).
    """
    for name in ("target/mockup", "target/fixture"):
        body = spec.body(name)
        if body is not None:
            spec.delete(body)
    kuka = mujoco.MjSpec.from_file(str(MJCF_DIR / "kuka.xml"))
    yaw = math.radians(robot_cfg.base_yaw_deg)
    frame = spec.worldbody.add_frame(pos=list(robot_cfg.base_pos_m),
                                     quat=[math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    spec.attach(kuka, frame=frame, prefix=CLIENT_KUKA_PREFIX)
    flange = spec.site(CLIENT_KUKA_PREFIX + "attachment_site")
    if flange is None:
        raise ModelError("kuka.xml: the client KUKA has no site 'attachment_site' on its flange")
    # The mockup body's frame is the client frame: flange site pose composed with the mount.
    pos, quat = np.zeros(3), np.zeros(4)
    mujoco.mju_mulPose(pos, quat, np.asarray(flange.pos, float), np.asarray(flange.quat, float),
                       np.asarray(robot_cfg.mount_pos_m, float), np.asarray(robot_cfg.mount_quat_wxyz, float))
    body = flange.parent.add_body(name=CLIENT_BODY, pos=list(pos), quat=list(quat))
    mk = robot_cfg.mockup
    body.mass = float(mk.mass_kg)
    body.ipos = list(mk.com_m)
    body.inertia = list(mockup_inertia(robot_cfg, client))
    body.explicitinertial = True
    add_client_geometry(body, client, rgba=(0.75, 0.75, 0.8, 0.35))
    # The sensor at the mounting interface: the flange frame, seen from the client frame.
    ipos, iquat = np.zeros(3), np.zeros(4)
    mujoco.mju_negPose(ipos, iquat, np.asarray(robot_cfg.mount_pos_m, float),
                       np.asarray(robot_cfg.mount_quat_wxyz, float))
    body.add_site(name=CLIENT_FT_SITE, pos=list(ipos), quat=list(iquat))
    spec.add_sensor(name=CLIENT_FT_FORCE, type=mujoco.mjtSensor.mjSENS_FORCE, objtype=mujoco.mjtObj.mjOBJ_SITE,
                    objname=CLIENT_FT_SITE)
    spec.add_sensor(name=CLIENT_FT_TORQUE, type=mujoco.mjtSensor.mjSENS_TORQUE, objtype=mujoco.mjtObj.mjOBJ_SITE,
                    objname=CLIENT_FT_SITE)
    probe = LWR_PREFIX + PROBE_GEOM if tool is not None and tool.probe_radius_m > 0.0 else None
    grasp = None
    if grasp_point_m is not None:
        if tool is None:
            raise ModelError("a gripper on the facility needs arm.tool (the wrist F/T sensor and the tool body)")
        grasp = LWR_PREFIX + TOOL_BODY  # its frame is the tool (flange) frame
        spec.body(grasp).add_site(name=GRASP_SITE, pos=[float(x) for x in grasp_point_m])
    add_contact_and_grasp(spec, client, probe, grasp)

