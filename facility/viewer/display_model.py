"""The scenes the viewer draws: the plant's own MuJoCo model, and on the facility the virtual
servicer (and client) in the inertial frame, built for display from the Pinocchio model."""

from __future__ import annotations

import mujoco
import numpy as np

from facility.models import JointParams, MountPose, SatelliteParams, compile_spec, servicer_spec
from facility.viewer.core import SceneSpec

__all__ = ["scene_specs", "servicer_display_model"]


def servicer_display_model(servicer_model, tool=None, client=None) -> mujoco.MjModel:
    """A MuJoCo model of the virtual servicer (rigid arm), for display only.

    Built from the facility's Pinocchio servicer model (``facility.models.pinocchio_servicer``):
    the satellite mass and inertia of its free-flyer joint and the ``lwr_mount`` frame;
    with ``tool`` (facility.models.ToolParams) the tool and its probe on the flange, with
    ``client`` (a scenario's ``ClientCfg``) the client satellite as a free body, posed
    from the trace's ``client_pos_*`` / ``client_quat_*`` (on the facility: its virtual state).
    """
    import pinocchio as pin

    inertia = servicer_model.inertias[servicer_model.getJointId("satellite_free")]
    placement = servicer_model.frames[servicer_model.getFrameId("lwr_mount")].placement
    x, y, z, w = pin.Quaternion(placement.rotation).coeffs()  # Pinocchio coeffs are xyzw
    mount = MountPose(tuple(map(float, placement.translation)), (float(w), float(x), float(y), float(z)))
    sat = SatelliteParams(float(inertia.mass), tuple(float(v) for v in np.diag(inertia.inertia)))
    spec = servicer_spec(sat, mount, JointParams("rigid"), tool)
    if client is not None:
        from facility.client.model import add_client

        add_client(spec, client.params(), client.pos_m, client.quat_wxyz)
    return compile_spec(spec)


def scene_specs(plant, scenario=None) -> list[SceneSpec]:
    """The 3D views of ``plant``; ``scenario`` (optional) adds its tool and client where
    the plant's own model lacks them (the facility's virtual servicer) and the force arrows."""
    d = plant.data
    start = (d.qpos.copy(), d.mocap_pos.copy(), d.mocap_quat.copy())
    tool = scenario.arm.tool.params() if scenario is not None and scenario.arm.tool is not None else None
    client = getattr(scenario, "client", None)
    arrows = "trace" if tool is not None else None
    if getattr(plant, "servicer_model", None) is not None:  # the facility: lab + virtual servicer
        servicer = servicer_display_model(plant.servicer_model, tool, client)
        rest = mujoco.MjData(servicer)
        lab = "Lab: KUKA + LWR + " + ("client robot + mockup" if client is not None else "target mockup")
        return [SceneSpec("lab", lab, plant.model, *start, arrows="site" if tool is not None else None),
                SceneSpec("inertial", "Virtual servicer" + (" and client" if client is not None else "")
                          + ", inertial frame", servicer,
                          rest.qpos.copy(), rest.mocap_pos.copy(), rest.mocap_quat.copy(), arrows=arrows)]
    title = "Servicer" + (" and client" if client is not None else "") + ", inertial frame (orbit)"
    return [SceneSpec("inertial", title, plant.model, *start, arrows=arrows)]
