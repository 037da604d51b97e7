"""The probe-plate contact is the same physical contact in the lab and in orbit.

MuJoCo's soft contact is mass-normalised: solref (time constant, damping ratio) sets a
reference acceleration, and the force it takes is that acceleration times the effective
mass at the contact, 1 / (n^T J M^-1 J^T n). The same solref is therefore the same N/m and
N s/m only if the effective masses agree. Checked here from MuJoCo's own mass matrix at
the first contact of contact_push in both plants (mj_jac at the contact point on each
geom's body, mj_solveM), and the stiffness K imp / (A + R) from its efc_ arrays: the
probe's side (the tool and the LWR's distal links, 1.8 kg) dominates in both, the client's
side (the free 200 kg client, the mockup on its KUKA, 270 kg) adds 0.3-0.4 % of the
inverse mass. So the lab's chatter is not a stiffer contact (docs/contact.md, The lab's
contact chatter).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from helpers import SCENARIO_DIR

from facility.build import build
from facility.client.model import PLATE_GEOM
from facility.scenario import load_scenario

HIL_ARM = {"arm.joints": "flexible", "arm.friction.model": "stribeck",
           "arm.friction.coulomb_Nm": [0.55, 0.87, 0.64, 1.28, 0.84, 0.30, 0.56],
           "arm.friction.viscous_Nms_per_rad": [1.0, 1.0, 0.5, 0.5, 0.3, 0.1, 0.1]}


def _inverse_mass_along(m, d, body, point, n) -> tuple[np.ndarray, float]:
    """(n^T J_p, n^T J_p M^-1 J_p^T n): the body's point velocity along n, and its inverse mass."""
    jp = np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, jp, None, point, body)
    jn = n @ jp
    x = np.zeros((1, m.nv))
    mujoco.mj_solveM(m, d, x, jn.reshape(1, -1))
    return jn, float(jn @ x[0])


def _first_contact(name: str, over: dict | None):
    """The plant's MuJoCo state at the first cycle with the probe inside the plate."""
    scn = load_scenario(SCENARIO_DIR / f"{name}.yaml", over or {})
    s = build(scn)
    plant, ctrl = s.plant, s.controller
    ref_at = getattr(s.trajectory, "sample", s.trajectory)
    m, d = plant.model, plant.data
    plate = m.geom(PLATE_GEOM).id
    for k in range(int(3.5 / scn.dt_s)):
        t = k * scn.dt_s
        meas = plant.sense()
        out = ctrl(plant.base_state(meas, t), ref_at(t))
        plant.actuate(out.tau_Nm)
        plant.command(k)
        mujoco.mj_forward(m, d)
        for i in range(d.ncon):
            c = d.contact[i]
            if plate in (c.geom1, c.geom2) and c.dist < 0:
                return m, d, i
        plant.step()
    raise AssertionError(f"{name}: no contact by 3.5 s")


def _contact_masses(m, d, i) -> dict:
    c = d.contact[i]
    n, p = c.frame[:3].copy(), c.pos.copy()
    j1, a1 = _inverse_mass_along(m, d, m.geom_bodyid[c.geom1], p, n)
    j2, a2 = _inverse_mass_along(m, d, m.geom_bodyid[c.geom2], p, n)
    jn = j2 - j1
    x = np.zeros((1, m.nv))
    mujoco.mj_solveM(m, d, x, jn.reshape(1, -1))
    A = float(jn @ x[0])
    adr = c.efc_address
    K, imp = d.efc_KBIP[adr, 0], d.efc_KBIP[adr, 2]
    return {"A": A, "m_probe_kg": 1.0 / a1, "m_client_kg": 1.0 / a2,
            "k_Npm": K * imp / (A + d.efc_R[adr])}  # f = (a_ref - a0) / (A + R), a_ref = -K imp r - B v


@pytest.fixture(scope="module")
def masses():
    orbit = _contact_masses(*_first_contact("contact_push_sim", HIL_ARM))
    lab = _contact_masses(*_first_contact("contact_push_hil", None))
    print("orbit", orbit, "lab", lab)
    return orbit, lab


def test_the_effective_mass_at_the_contact_is_the_probes_in_both_plants(masses):
    orbit, lab = masses
    # The free client: its inverse mass at the plate along the normal is 1/200 kg plus the
    # rotational term of the contact point's offset from the COM (normal through it: ~0).
    assert orbit["m_client_kg"] == pytest.approx(200.0, rel=0.01)
    # The probe's side is the same arm with the same tool in both.
    assert lab["m_probe_kg"] == pytest.approx(orbit["m_probe_kg"], rel=0.01)
    assert orbit["m_probe_kg"] < 0.05 * orbit["m_client_kg"] and lab["m_probe_kg"] < 0.05 * lab["m_client_kg"]
    # Hence the same effective mass and the same physical stiffness from the same solref.
    assert 1.0 / lab["A"] == pytest.approx(1.0 / orbit["A"], rel=0.01)
    assert lab["k_Npm"] == pytest.approx(orbit["k_Npm"], rel=0.01)
