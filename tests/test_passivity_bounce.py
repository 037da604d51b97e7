"""The bumper and bounce_1d_sim: the orbit truth's bounce against the closed forms."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from helpers import SCENARIO_DIR, assert_one_clear_line, cli

from facility.client.bumper import BUMPER_CHANNELS, Bumper
from facility.client.bumper_config import BumperCfg
from facility.client.model import ClientParams, add_client
from facility.passivity import analysis as an
from facility.passivity.energy import port_work_J, restitution
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import read_trace

BOUNCE = SCENARIO_DIR / "bounce_1d_sim.yaml"
HIL = SCENARIO_DIR / "bounce_1d_hil.yaml"


def _run(tmp_path, overrides):
    scn = load_scenario(BOUNCE, {"duration_s": 1.0, **overrides})
    s = run_scenario(scn, tmp_path, handle_sigint=False)
    trace, _ = read_trace(tmp_path)
    return s, trace


@pytest.mark.parametrize("c", [0.0, 400.0])
def test_orbit_truth_restitution_is_the_undelayed_closed_form(tmp_path, c):
    """k = 1e4 N/m, 200 kg: e = 1 (c = 0) or the clipped spring-damper's closed form; the
    bumper's force of the predicted mid-step leaves a second-order error (measured 2e-6)."""
    s, trace = _run(tmp_path, {"client.bumper.damping_Ns_per_m": c})
    assert s["status"] == "ok"
    e = s["energy"]["restitution"]
    assert e == pytest.approx(an.undelayed_restitution(200.0, 1e4, c), abs=2e-5)
    # Energy: the held force's work is the client's kinetic energy change (RK4 integrates a
    # constant wrench on a free body exactly), and the passive bumper never gives back more
    # than it took: its absorbed energy stays >= 0 and ends as what its damper dissipated.
    en = s["energy"]
    assert abs(en["energy_balance_error_J"]) < 1e-9
    assert en["port_energy_min_J"] >= -1e-12
    dissipated = en["kinetic_energy_in_J"] - en["kinetic_energy_out_J"]
    assert en["bumper_energy_final_J"] == pytest.approx(dissipated, abs=1e-9)
    assert en["peak_force_N"] == pytest.approx(0.05 * math.sqrt(1e4 * 200.0), rel=0.02 if c == 0 else 0.3)
    assert en["emulation_energy_J"] is None and en["identified_loop_delay_s"] is None
    # the columns are those documented, and the force is along the normal only
    assert all(n in trace for n in BUMPER_CHANNELS)
    assert np.all(trace["bumper_fy"] == 0.0) and np.all(trace["bumper_fz"] == 0.0) and trace["bumper_fx"].max() > 0


def _tiny_bounce(h: float, predict: bool, k: float = 1e5, m: float = 200.0, v0: float = 0.05) -> float:
    """A free client alone in a scene, bouncing off the bumper; MuJoCo RK4 at h."""
    spec = mujoco.MjSpec()
    spec.option.timestep = h
    spec.option.gravity = [0, 0, 0]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    add_client(spec, ClientParams(mass_kg=m), [0.0, 0.0, 0.0], [1, 0, 0, 0])
    model = spec.compile()
    d = mujoco.MjData(model)
    d.qvel[0] = -v0
    cfg = BumperCfg(stiffness_N_per_m=k, face_point_m=(-0.56, 0, 0), normal=(1, 0, 0))
    b = Bumper(model, cfg, h)
    if not predict:
        b.lead_s = 0.0  # the force of the step's start: a zero-order hold
    rows = {"bumper_fx": [], "bumper_fy": [], "bumper_fz": [], "client_linvel_x": [], "client_linvel_y": [],
            "client_linvel_z": [], "t_s": [], "px": []}
    for i in range(int(1.0 / h)):
        mujoco.mj_forward(model, d)
        b.sample(model, d)
        for j, a in enumerate("xyz"):
            rows[f"bumper_f{a}"].append(b.wrench[j])
            rows[f"client_linvel_{a}"].append(d.qvel[j])
        rows["t_s"].append(d.time)
        rows["px"].append(b.point.copy())
        b.apply(d)
        mujoco.mj_step(model, d)
    tr = {k_: np.asarray(v) for k_, v in rows.items()}
    F = np.column_stack([tr["bumper_fx"], tr["bumper_fy"], tr["bumper_fz"]])
    W = port_work_J(F, np.asarray(tr["px"]))
    ke = 0.5 * m * np.asarray(tr["client_linvel_x"]) ** 2
    assert abs((ke[-1] - ke[0]) - W[-1]) < 1e-9  # the held force's work, exactly
    return restitution(tr, (1.0, 0.0, 0.0))


def test_midpoint_force_removes_the_sample_and_hold_energy():
    """A force held from the step's start is half a step of delay: e - 1 ~ pi w h / 4
    (analysis: the delayed bounce with tau = h / 2); the predicted mid-step force leaves a
    second-order error."""
    h, k, m = 1e-3, 1e5, 200.0
    w = math.sqrt(k / m)
    e_hold = _tiny_bounce(h, predict=False)
    assert e_hold == pytest.approx(an.delayed_restitution(m, k, 0.0, h / 2), rel=2e-4)
    assert e_hold - 1 == pytest.approx(math.pi * w * h / 4, rel=0.05)
    e_mid = _tiny_bounce(h, predict=True)
    assert abs(e_mid - 1) < 5e-4 * (e_hold - 1) * 10  # >= 20x smaller
    assert abs(_tiny_bounce(h / 2, predict=True) - 1) < 0.3 * abs(e_mid - 1) + 1e-9  # second order


def test_no_bumper_no_columns(tmp_path):
    scn = load_scenario(SCENARIO_DIR / "contact_push_sim.yaml", {"duration_s": 0.01})
    s = run_scenario(scn, tmp_path, handle_sigint=False)
    trace, _ = read_trace(tmp_path)
    assert not any(n in trace for n in BUMPER_CHANNELS) and "energy" not in s


@pytest.mark.parametrize("bad,field", [("normal: [1.0, 0.0, 0.0]", "normal: [1.0, 1.0, 0.0]"),
                                       ("stiffness_N_per_m: 1.0e4", "stiffness_N_per_m: -5")])
def test_bad_bumper_is_one_line_exit_2(tmp_path, bad, field):
    text = BOUNCE.read_text().replace(bad, field)
    p = tmp_path / "b.yaml"
    p.write_text(text.replace("extends: paper_sim_jt.yaml", f"extends: {SCENARIO_DIR / 'paper_sim_jt.yaml'}"))
    r = cli("validate", str(p))
    assert_one_clear_line(r, "b.yaml:", "client.bumper." + field.split(":")[0])


@pytest.mark.parametrize("name,kernel", [("bounce_1d_sim", "facility.client.bumper.bumper_wrench_into"),
                                         ("bounce_1d_hil_passive", "facility.passivity.observer.delay_pc_step")])
def test_bounce_run_compiles_nothing_after_the_warm_up(tmp_path, name, kernel):
    """Issue 13's kernels compile before the clock (facility/warmup.py), as test_warmup checks the paper runs."""
    import json
    import subprocess
    import sys

    from helpers import REPO
    from test_warmup import _PROBE

    path = BOUNCE
    if name == "bounce_1d_hil_passive":
        path = tmp_path / "b.yaml"
        path.write_text(f"extends: {HIL}\nfacility: {{passivity: {{delay: true}}}}\n")
    proc = subprocess.run([sys.executable, "-c", _PROBE, str(path)], cwd=REPO, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    sigs = json.loads(proc.stdout.strip().splitlines()[-1])
    before, after = sigs["before"], sigs["after"]
    grown = {k: v[len(before.get(k, [])):] for k, v in after.items() if len(v) > len(before.get(k, []))}
    assert not grown, grown
    assert after[kernel]



@pytest.mark.parametrize("period,delay", [(1, 0), (4, 0), (12, 0)])
def test_facility_bounce_is_the_delayed_bounce_at_the_identified_delay(tmp_path, period, delay):
    """Uncompensated, c = 0, three latencies: the virtual client's restitution is the closed
    form's at the client loop's identified delay less the one step by which the recorded lab
    pose is stale (measured within 0.1 %), and within 10 % (the issue's bound; measured 1.2 %)
    of the closed form at the identified delay itself; energy is created (e > 1, E < 0)."""
    scn = load_scenario(HIL, {"duration_s": 1.0, "facility.kuka_period_cycles": period,
                              "facility.kuka_delay_periods": delay})
    s = run_scenario(scn, tmp_path, handle_sigint=False)
    assert s["status"] == "ok"
    en = s["energy"]
    tau = en["identified_loop_delay_s"]
    assert tau == pytest.approx((delay + 1) * period * 1e-3, abs=3e-4)
    e = en["restitution"]
    assert e == pytest.approx(an.delayed_restitution(200.0, 1e4, 0.0, max(tau - 1e-3, 0.0)), rel=2e-3)
    assert e == pytest.approx(an.delayed_restitution(200.0, 1e4, 0.0, tau), rel=0.10)
    if period > 1:
        assert e > 1.0 and en["port_energy_min_J"] < 0 and en["emulation_energy_J"] > 0
