"""The client satellite as one rigid body in a MuJoCo scene, with a contact plate and a grasp handle.

One model, two users: the reference plant adds it to the orbit's scene as a free body
(``add_client``); the facility's virtual client (a later slice of issue 12) is meant to
build the same body from the same ``ClientParams``.

Frames: ``client`` is the client's body frame, origin at its centre of mass, axes its
principal axes. The plate and the handle are given in it. The scene's world is the
inertial frame; the servicer starts at its origin with its axes aligned (facility.build
initial_state), so "relative to the servicer" at t = 0 is "in the inertial frame".

Default values and where they come from:

* 200 kg, principal inertia [40, 45, 35] kg m^2 (issue 12's plausible client): the
  inertia of a uniform box of 200 kg and 1.10 x 0.95 x 1.22 m (``box_size_m``), a
  small-satellite bus of the ESPA-plus class; the three values satisfy the triangle
  inequality with margin (a real, not a degenerate, rigid body).
* Plate: a 0.30 x 0.30 x 0.01 m aluminium plate on the client's -x face (the face the
  servicer's probe meets in contact_push); massless here (its ~2.4 kg are part of the
  client's 200 kg).
* Handle: a 0.20 m bar, 0.015 m radius, 0.08 m off the -x face, 0.3 m to the side of
  the plate (a grapple fixture's size class); site ``client_handle`` at its centre,
  client axes.
* Contact (``ContactParams``): see docs/contact.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from facility.errors import ModelError

__all__ = ["ClientParams", "ContactParams", "add_client", "add_client_geometry", "add_contact_and_grasp", "CLIENT_BODY", "CLIENT_FREE", "HANDLE_SITE",
           "PLATE_GEOM", "PLATE_SITE", "handle_pose0", "CONTACT_PAIR", "GRASP_WELD", "GRASP_TARGETS", "uniform_box_size_m"]

CLIENT_BODY = "client"
CLIENT_FREE = "client_free"
HANDLE_SITE = "client_handle"
HANDLE_GEOM = "client_handle_bar"
PLATE_GEOM = "client_plate"
PLATE_SITE = "client_plate_centre"
CONTACT_PAIR = "probe_on_plate"
GRASP_WELD = "gripper_weld"
# What a gripper may close on: the sites on the client a capture condition can name.
GRASP_TARGETS = (HANDLE_SITE,)


@dataclass(frozen=True)
class ContactParams:
    """MuJoCo contact between the servicer's probe and the client's plate (one explicit pair).

    Attributes:
        timeconst_s: solref[0], the contact's time constant [s] (MuJoCo's mass-normalised
            spring-damper; docs/contact.md explains the value).
        dampratio: solref[1], its damping ratio [-].
        solimp: MuJoCo's impedance (dmin, dmax, width [m], midpoint, power).
        friction: tangential Coulomb coefficient [-] (condim 3).
    """

    timeconst_s: float = 0.002
    dampratio: float = 1.0
    solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    friction: float = 0.6


@dataclass(frozen=True)
class ClientParams:
    """The client satellite: a free rigid body with a contact plate and a grasp handle.

    Attributes:
        mass_kg: client mass [kg].
        inertia_kgm2: principal inertia about the client COM, client axes [kg m^2].
        plate_pos_m: centre of the plate in the client frame [m] (its normal is the client x axis).
        plate_half_m: half sizes of the plate box [m] (x: half thickness).
        handle_pos_m: centre of the handle bar (site ``client_handle``), client frame [m].
        contact: the probe-on-plate contact model.
    """

    mass_kg: float = 200.0
    inertia_kgm2: tuple[float, float, float] = (40.0, 45.0, 35.0)
    plate_pos_m: tuple[float, float, float] = (-0.553, 0.0, 0.0)
    plate_half_m: tuple[float, float, float] = (0.005, 0.15, 0.15)
    handle_pos_m: tuple[float, float, float] = (-0.628, 0.3, 0.0)
    contact: ContactParams = field(default_factory=ContactParams)

    def __post_init__(self) -> None:
        a, b, c = self.inertia_kgm2
        if self.mass_kg <= 0.0 or min(self.inertia_kgm2) <= 0.0 or a + b < c or a + c < b or b + c < a:
            raise ModelError(f"client: mass {self.mass_kg} kg and inertia {self.inertia_kgm2} kg m^2 "
                             "are not those of a rigid body")


def uniform_box_size_m(mass_kg: float, inertia_kgm2) -> np.ndarray:
    """Side lengths of the uniform box with this mass and principal inertia [m] (display only)."""
    ix, iy, iz = inertia_kgm2
    sq = 6.0 / mass_kg * np.array([iy + iz - ix, ix + iz - iy, ix + iy - iz])
    return np.sqrt(np.maximum(sq, 1e-4))


def handle_pose0(client: ClientParams, pos_m, quat_wxyz) -> tuple[np.ndarray, np.ndarray]:
    """Pose of the handle site (client axes) for a client COM at ``pos_m``, ``quat_wxyz``: (p [m], R)."""
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(quat_wxyz, float))
    R = R.reshape(3, 3)
    return np.asarray(pos_m, float) + R @ np.asarray(client.handle_pos_m, float), R


def add_client(spec: mujoco.MjSpec, client: ClientParams, pos_m, quat_wxyz, probe_geom: str | None = None,
               grasp_body: str | None = None) -> None:
    """Add the client as a free body of ``spec``'s world at ``pos_m``, ``quat_wxyz`` (in place).

    Args:
        spec: the scene (its world is the inertial frame).
        client: the client model.
        pos_m, quat_wxyz: initial pose of the client COM frame in the world.
        probe_geom: name of the servicer's probe geom; with it an explicit contact pair
            probe-plate with ``client.contact``'s parameters (the plate collides with
            nothing else: its contype and conaffinity are 0).
        grasp_body: name of the servicer body the gripper holds the handle with; with it an
            inactive weld equality ``gripper_weld`` (grasp_body, client), switched on at
            capture (facility.client.capture sets its relative pose then).
    """
    body = spec.worldbody.add_body(name=CLIENT_BODY, pos=list(pos_m), quat=list(quat_wxyz))
    body.add_freejoint(name=CLIENT_FREE)
    body.mass = float(client.mass_kg)
    body.inertia = list(client.inertia_kgm2)
    body.ipos = [0.0, 0.0, 0.0]
    body.explicitinertial = True
    add_client_geometry(body, client)
    add_contact_and_grasp(spec, client, probe_geom, grasp_body)


def add_client_geometry(body, client: ClientParams, rgba=(0.4, 0.6, 0.8, 0.5)) -> None:
    """The client's shape, plate and handle on ``body``, whose frame is the client frame (in place).

    The same geometry serves the orbit's free client (``add_client``) and the facility's
    client mockup on the second KUKA (facility.client_robot), so both have one plate and one handle.
    """
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=list(0.5 * uniform_box_size_m(client.mass_kg, client.inertia_kgm2)),
                  rgba=list(rgba), contype=0, conaffinity=0, group=2, density=0.0)
    body.add_geom(name=PLATE_GEOM, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(client.plate_half_m),
                  pos=list(client.plate_pos_m), rgba=[0.8, 0.8, 0.85, 1], contype=0, conaffinity=0,
                  group=2, density=0.0)
    body.add_site(name=PLATE_SITE, pos=list(client.plate_pos_m))
    body.add_geom(name=HANDLE_GEOM, type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.015, 0.1, 0.0],
                  pos=list(client.handle_pos_m), rgba=[0.9, 0.8, 0.1, 1], contype=0, conaffinity=0,
                  group=2, density=0.0)
    body.add_site(name=HANDLE_SITE, pos=list(client.handle_pos_m))


def add_contact_and_grasp(spec: mujoco.MjSpec, client: ClientParams, probe_geom: str | None,
                          grasp_body: str | None) -> None:
    """The probe-plate contact pair and the inactive gripper weld (grasp body, ``client``), if asked."""
    c = client.contact
    if probe_geom is not None:
        if spec.geom(probe_geom) is None:
            raise ModelError(f"the servicer has no probe geom {probe_geom!r} for the client's contact")
        spec.add_pair(name=CONTACT_PAIR, geomname1=probe_geom, geomname2=PLATE_GEOM, condim=3,
                      friction=[c.friction, c.friction, 0.005, 0.0001, 0.0001],
                      solref=[c.timeconst_s, c.dampratio], solimp=list(c.solimp))
    if grasp_body is not None:
        if spec.body(grasp_body) is None:
            raise ModelError(f"the servicer has no body {grasp_body!r} for the gripper")
        spec.add_equality(name=GRASP_WELD, type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                          name1=grasp_body, name2=CLIENT_BODY, active=False,
                          solref=[c.timeconst_s, 1.0])
