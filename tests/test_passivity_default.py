"""The client port's observer on by default (issue 13 item 1): bookkeeping only, inert without a client.

With a client the observer runs unless ``facility.passivity.observe: false``; it acts on
nothing, so every other trace column must be bit-identical to the run without it, contact
(contact_push_hil) and capture (capture_tumbling_hil) included. Without a client
(paper_hil_jt) no port is built, whatever the block says.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import SCENARIO_DIR

from facility.passivity.port import PORT_CHANNELS
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import read_trace

# contact_push_hil's probe touches the mockup from 3.03 s to 3.89 s; capture_tumbling_hil's
# gripper closes once the tool is on the handle (the approach ends at 7 s).
CASES = [("contact_push_hil", 4.2), ("capture_tumbling_hil", 8.0)]


def _run(tmp_path, name, duration_s, **over):
    scn = load_scenario(SCENARIO_DIR / f"{name}.yaml", {"duration_s": duration_s, **over})
    s = run_scenario(scn, tmp_path, handle_sigint=False)
    trace, _ = read_trace(tmp_path)
    return s, trace


@pytest.mark.parametrize("name,duration_s", CASES)
def test_observer_on_by_default_changes_no_other_column(tmp_path, name, duration_s):
    on, tr_on = _run(tmp_path / "on", name, duration_s)
    off, tr_off = _run(tmp_path / "off", name, duration_s, **{"facility.passivity.observe": False})
    assert set(PORT_CHANNELS) <= set(tr_on) and not set(PORT_CHANNELS) & set(tr_off)
    assert set(tr_on) - set(PORT_CHANNELS) == set(tr_off)
    for col in tr_off:  # observe only: no action, every other column bit-identical
        if col != "cycle_us" and not col.startswith("timing"):
            np.testing.assert_array_equal(tr_on[col], tr_off[col], err_msg=col)
    for a in "xyz":  # observe only: the controller's damping stays 0
        assert (tr_on[f"passivity_alpha_{a}"] == 0.0).all()
    E = np.asarray(tr_on["port_energy_J"])
    F = np.column_stack([tr_on[f"contact_f{a}"] for a in "xyz"])
    assert np.isfinite(E).all() and np.ptp(E) > 0.0 and np.abs(F).max() > 0.0  # a contact happened
    e_on, e_off = on["energy"], off["energy"]
    assert e_on["port_energy_min_J"] == pytest.approx(E.min(), abs=0.0)
    assert e_on["emulation_energy_J"] == pytest.approx(-E[-1], abs=0.0)
    assert e_off["port_energy_min_J"] is None and e_off["emulation_energy_J"] is None
    # the block's kinetic energy: the virtual client's, recomputed here from its state columns
    scn = load_scenario(SCENARIO_DIR / f"{name}.yaml")
    v = np.array([tr_on[f"client_linvel_{a}"][-1] for a in "xyz"])
    w = np.array([tr_on[f"client_angvel_{a}"][-1] for a in "xyz"])
    qw, qx, qy, qz = (tr_on[f"client_quat_{a}"][-1] for a in "wxyz")
    R = np.array([[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
                  [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
                  [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]])
    w_b = R.T @ w
    ke = 0.5 * scn.client.mass_kg * v @ v + 0.5 * w_b @ (np.asarray(scn.client.inertia_kgm2) * w_b)
    assert e_on["kinetic_energy_out_J"] == pytest.approx(ke, rel=1e-12, abs=1e-15)


def test_no_client_no_port_whatever_the_block_says(tmp_path):
    hil = SCENARIO_DIR / "paper_hil_jt.yaml"
    runs = {}
    for key, over in (("default", {}), ("on", {"facility.passivity.observe": True}),
                      ("off", {"facility.passivity.observe": False})):
        s = run_scenario(load_scenario(hil, {"duration_s": 0.5, **over}), tmp_path / key, handle_sigint=False)
        runs[key] = (s, read_trace(tmp_path / key)[0])
    for key, (s, tr) in runs.items():
        assert not set(PORT_CHANNELS) & set(tr), key
        assert s["energy"]["port_energy_min_J"] is None and s["energy"]["emulation_energy_J"] is None
        assert "kinetic_energy_out_J" not in s["energy"]
    ref = runs["off"][1]
    for key in ("default", "on"):
        assert set(runs[key][1]) == set(ref)
        for col in ref:
            if col != "cycle_us" and not col.startswith("timing"):
                np.testing.assert_array_equal(runs[key][1][col], ref[col], err_msg=f"{key}: {col}")


@pytest.mark.parametrize("active", [False, True])
def test_compiled_port_step_is_the_numpy_path_bit_for_bit(active):
    """ClientPort.step's one compiled call (facility.passivity.port.port_step) against its numpy path.

    The numpy path runs with ``reserve_in_flight`` and the virtual client's position placed so
    that the pending displacement d = x + h v_c - x_r has the sign of F on every axis (1 um): the
    reserve is then max(-F d, 0) = 0 and E - 0 + 0 = E exactly, so that path is the plain
    observer/controller in numpy. Random forces, velocities and rendered displacements
    (contact-sized: tens of N, mm/s, um a step), the controller both off and on (mass 200 kg,
    1 ms): E, alpha and the force handed to the client must agree bit for bit, every step.
    """
    from facility.passivity.port import ClientPort

    rng = np.random.default_rng(13)
    fused = ClientPort(200.0, 1e-3, active, 4e4, 1e-5, None, reserve_in_flight=False)
    numpy_path = ClientPort(200.0, 1e-3, active, 4e4, 1e-5, None, reserve_in_flight=True)
    pos = np.zeros(3)
    acted = 0
    for _ in range(2000):
        w = np.concatenate([rng.normal(0.0, 20.0, 3), rng.normal(0.0, 1.0, 3)])
        v = rng.normal(0.0, 2e-3, 3)
        pos = pos + rng.normal(0.0, 2e-6, 3)
        w_a, w_b = w.copy(), w.copy()
        x = pos - 1e-3 * (w[:3] * numpy_path.b + v) + np.sign(w[:3]) * 1e-6
        fused.step(w_a, v, pos, x)
        numpy_path.step(w_b, v, pos, x)
        assert (numpy_path._reserve == 0).all()
        np.testing.assert_array_equal(w_a, w_b)
        np.testing.assert_array_equal(fused.pc.energy_J, numpy_path.pc.energy_J)
        np.testing.assert_array_equal(fused.pc.alpha, numpy_path.pc.alpha)
        acted += int((fused.pc.alpha > 0).any())
    assert (acted > 0) == active  # the controller did act when on, so both of its branches ran
