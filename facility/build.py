"""From a validated Scenario to the objects the loop runs: plant, controller, trajectory."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.feedback_linearization import FeedbackLinearizationController
from controllers.free_floating import FreeFloatingModel, ServicerState
from controllers.jacobian_transpose import JacobianTransposeController
from controllers.trajectory import MinimumJerkTrajectory, Waypoint
from facility.errors import ModelError
from facility.faults.mismatch import model_mismatch_of, perturbed_servicer
from facility.models import JointParams, MountPose, SatelliteParams, pinocchio_servicer
from facility.plants.reference import ReferencePlant
from facility.scenario import Scenario

__all__ = ["Setup", "build", "servicer_params", "servicer_models", "make_controller", "make_trajectory",
           "controller_config"]


@dataclass
class Setup:
    scenario: Scenario
    plant: object
    controller: object
    trajectory: MinimumJerkTrajectory
    # The servicer's true (nominal) model, for analysis: summary momentum, feasibility.
    # It is the controller's own model unless the scenario has a model_mismatch fault.
    model: FreeFloatingModel
    controller_model: FreeFloatingModel | None = None  # the flight software's model (owned by the controller)

    def __post_init__(self) -> None:
        if self.controller_model is None:
            self.controller_model = self.model


def servicer_params(scn: Scenario) -> tuple[SatelliteParams, MountPose, JointParams]:
    arm = scn.arm
    sat = SatelliteParams(scn.satellite.mass_kg, tuple(scn.satellite.inertia_kgm2))
    mount = MountPose(tuple(scn.mount.pos_m), tuple(scn.mount.quat_wxyz))
    joints = JointParams(
        kind=arm.joints,
        stiffness_Nm_per_rad=arm.stiffness_Nm_per_rad,
        damping_Nms_per_rad=arm.damping_Nms_per_rad,
        rotor_inertia_kgm2=arm.rotor_inertia_kgm2,
        coulomb_Nm=arm.friction.coulomb_Nm,
        viscous_Nms_per_rad=arm.friction.viscous_Nms_per_rad,
        friction_model=arm.friction.model,
        breakaway_ratio=arm.friction.breakaway_ratio,
        stribeck_velocity_radps=arm.friction.stribeck_velocity_radps,
    )
    return sat, mount, joints


def tool_params(scn: Scenario):
    """The scenario's tool (facility.models.ToolParams), or None (no arm.tool: no tool at all)."""
    return None if scn.arm.tool is None else scn.arm.tool.params()


def make_controller(scn: Scenario, model: FreeFloatingModel, plant=None):
    """The flight software of ``scn.controller`` on ``model``.

    A plug-in (``type: plugin``) comes wrapped in ``facility.plugins.GuardedController``
    (its failures become safety stops); an external one (``type: external``) is the
    emulator's end of the UDP link (facility/external), fed by ``plant``; the built-in
    controllers run bare. Raises
    ``facility.plugins.PluginError`` (exit 2) for a plug-in that cannot be built.
    """
    c = scn.controller
    if c.type == "external":  # the law runs in another process (facility/external); the plant feeds its packets
        from facility.external.emulator import ExternalController

        return ExternalController(c, model, plant, scn.dt_s, int(round(scn.duration_s / scn.dt_s)))
    if c.type == "jacobian_transpose":
        return JacobianTransposeController(model, c.kp, c.kd, c.null_damping_Nms_per_rad)
    if c.type == "plugin":
        from facility.plugins import make_plugin_controller

        return make_plugin_controller(c, model)
    return FeedbackLinearizationController(model, c.kp, c.kd, c.mass, c.null_damping_Nms_per_rad)


def controller_config(cfg, controller=None) -> dict:
    """summary.json's ``controller_config``: the controller block as validated ("type",
    the gains or "entry", "path", "params"), updated with ``controller.describe()`` if
    the controller object has one (a plug-in's guard reports its validated params and
    class; an external controller its link statistics). Always JSON-able."""
    out = cfg.model_dump(mode="json")
    describe = getattr(controller, "describe", None)
    if callable(describe):
        try:
            out.update(_jsonable(describe()))
        except Exception as exc:  # noqa: BLE001 - the summary of a run must survive its controller
            out["describe_error"] = f"{type(exc).__name__}: {exc}"
    return out


def _jsonable(value):
    """``value`` with numpy scalars and arrays as numbers and lists, anything else unknown as text."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


def initial_state(scn: Scenario) -> ServicerState:
    """The servicer at rest: satellite COM at the inertial origin, axes aligned."""
    return ServicerState(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), np.zeros(3),
                         np.deg2rad(np.asarray(scn.arm.q0_deg)), np.zeros(7))


def make_trajectory(scn: Scenario, model: FreeFloatingModel, plant=None):
    """Waypoints are offsets from the tool pose at the initial state.

    With ``trajectory.relative_to`` (client_handle) the start pose and the offsets are
    relative to the handle (its initial pose from the client block) and the reference is
    carried along by the handle's measured pose, ``plant.handle_pose`` (controllers/
    relative_trajectory.py)."""
    reference = _waypoint_reference(scn, model, plant)
    if not scn.hold_at_capture or plant is None:  # no plant: a model warm-up (facility.external.serve)
        return reference
    return hold_at_capture(reference, model, plant)


def hold_at_capture(reference, model: FreeFloatingModel, plant):
    """``reference`` latched at the gripper's closing, held in the servicer's satellite frame
    (controllers/capture_hold.py): the plant
    passes the grasp signal (``plant.gripper_closed``) and the state being controlled
    (``plant.servicer_state``), from which the flight software's model (``model``'s
    Pinocchio model, its own data) computes the tool's measured pose once, at the latch."""
    from controllers.capture_hold import HoldAtCapture

    if plant is None or not hasattr(plant, "gripper_closed"):
        raise ModelError("trajectory.hold_at_capture needs a plant with a gripper")
    from controllers.free_floating import quat_wxyz_to_matrix

    fk = FreeFloatingModel(model.model)

    def tool_pose():
        fk.update(plant.servicer_state())
        return fk.ee_pos_m, fk.ee_rot

    def satellite_frame():  # the servicer's measured base: the stack is held rigid in it
        s = plant.servicer_state()
        return s.base_pos_m, quat_wxyz_to_matrix(s.base_quat_wxyz), s.base_lin_vel_mps, s.base_ang_vel_radps

    return HoldAtCapture(reference, plant.gripper_closed, tool_pose, satellite_frame)


def _waypoint_reference(scn: Scenario, model: FreeFloatingModel, plant):
    """The waypoints' reference, inertial or carried by the handle (make_trajectory)."""
    model.update(initial_state(scn))
    wps = [Waypoint(w.t_s, tuple(w.pos_offset_m), tuple(w.euler321_deg)) for w in scn.trajectory.waypoints]
    if scn.trajectory.relative_to is None:
        return MinimumJerkTrajectory(model.ee_pos_m.copy(), model.ee_rot.copy(), wps)
    from controllers.relative_trajectory import TargetRelativeTrajectory
    from facility.client.model import handle_pose0

    p_h, R_h = handle_pose0(scn.client.params(), scn.client.pos_m, scn.client.quat_wxyz)
    relative = MinimumJerkTrajectory(R_h.T @ (model.ee_pos_m - p_h), R_h.T @ model.ee_rot, wps)
    if plant is None or not hasattr(plant, "handle_pose"):
        raise ModelError(f"trajectory.relative_to: {scn.trajectory.relative_to} needs a plant that measures the client")
    return TargetRelativeTrajectory(relative, plant.handle_pose)


def servicer_models(scn: Scenario) -> tuple[FreeFloatingModel, FreeFloatingModel]:
    """The servicer's true model and the flight software's (the same object unless a
    model_mismatch fault perturbs the flight software's parameters)."""
    sat, mount, _ = servicer_params(scn)
    tool = tool_params(scn)
    model = FreeFloatingModel(pinocchio_servicer(sat, mount, tool))
    mismatch = model_mismatch_of(scn.faults)
    # model_mismatch: the flight software computes with perturbed parameters; the plant,
    # and `model` (the truth the summary analyses with), stay nominal.
    ctrl_model = model if mismatch is None else FreeFloatingModel(perturbed_servicer(sat, mount, mismatch, tool))
    return model, ctrl_model


def build(scn: Scenario) -> Setup:
    sat, mount, joints = servicer_params(scn)
    tool = tool_params(scn)
    model, ctrl_model = servicer_models(scn)
    q0 = np.deg2rad(np.asarray(scn.arm.q0_deg))
    tl = scn.arm.torque_loop
    if scn.plant == "reference":
        plant = ReferencePlant(sat, mount, joints, q0, (tl.kt, tl.dt_s), dt_s=scn.dt_s,
                               faults=scn.faults, seed=scn.seed, tool=tool, client=scn.client,
                               initial_momentum=np.asarray(scn.servicer_initial_momentum, float))
    else:
        from facility.plants.facility import FacilityPlant

        plant = FacilityPlant.from_scenario(scn, sat, mount, joints, q0)
    trajectory = make_trajectory(scn, ctrl_model, plant)
    controller = make_controller(scn, ctrl_model, plant)
    return Setup(scn, plant, controller, trajectory, model, ctrl_model)
