"""facility.kuka_lead_s: both KUKAs commanded with their virtual body's pose predicted ahead.

The interpolating command interface renders a command one period T late (docs/contact.md,
"What is left of contact_push"): the lab lags the virtual bodies by T = 4 ms at the RSI's
4 ms and kuka_delay_periods 0. The lead predicts each body's pose that far ahead at its
current twist. Checked here: the predicted pose against an independent integration of the
constant-twist motion; the lag without the lead against the interface's period (the
independent prediction), and its removal with the lead; the compiled cycle leaving the lead
to the readable stages; bad input.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import SCENARIO_DIR, WXYZ, assert_one_clear_line, cli, columns

from controllers.free_floating import ServicerState
from facility.plants.facility import led_state
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import read_trace


def _quat_rk4(q, w, h, n):
    """q' = 1/2 [0, w] (x) q (inertial w, wxyz), n classical RK4 steps of h: a second computation."""
    def f(q):
        a, b = np.r_[0.0, w], q
        return 0.5 * np.r_[a[0] * b[0] - a[1:] @ b[1:], a[0] * b[1:] + b[0] * a[1:] + np.cross(a[1:], b[1:])]
    for _ in range(n):
        k1 = f(q)
        k2 = f(q + 0.5 * h * k1)
        k3 = f(q + 0.5 * h * k2)
        k4 = f(q + h * k3)
        q = q + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return q / np.linalg.norm(q)


def test_the_led_state_is_the_constant_twist_motion_lead_s_ahead():
    rng = np.random.default_rng(3)
    q0 = rng.normal(size=4)
    q0 /= np.linalg.norm(q0)
    w, v, p = rng.normal(size=3) * 0.3, rng.normal(size=3) * 0.01, rng.normal(size=3)
    s = ServicerState(p, q0, v, w, np.zeros(7), np.zeros(7))
    led = led_state(s, 0.004)
    q_ref = _quat_rk4(q0, w, 0.004 / 400, 400)
    R_led = pin.Quaternion(*led.base_quat_wxyz).matrix()
    R_ref = pin.Quaternion(*q_ref).matrix()
    assert np.linalg.norm(pin.log3(R_ref.T @ R_led)) < 1e-12
    assert np.allclose(led.base_pos_m, p + 0.004 * v, rtol=0, atol=1e-15)
    assert led.base_lin_vel_mps is s.base_lin_vel_mps and led.q_rad is s.q_rad
    assert led_state(s, 0.0).base_quat_wxyz == pytest.approx(q0, abs=1e-15)


def _client_rotation_lag_s(tr):
    """Least-squares lag of the lab's mockup attitude behind the virtual client's [s] over 0.2-0.6 s:
    lab = exp(e) virtual, e ~ -lag w (inertial), fitted on e . w."""
    from facility.summary import quat_rows_to_matrices

    t = tr["t_s"]
    sel = (t > 0.2) & (t < 0.6)
    Rl = quat_rows_to_matrices(*columns(tr, "lab_client_quat", WXYZ)[sel].T)
    Rv = quat_rows_to_matrices(*columns(tr, "client_quat", WXYZ)[sel].T)
    e = np.array([pin.log3(a @ b.T) for a, b in zip(Rl, Rv)])
    w = columns(tr, "client_angvel", "xyz")[sel]
    return float(-np.sum(e * w) / np.sum(w * w)), float(np.sqrt((e ** 2).sum(axis=1).mean()))


def test_the_lead_removes_the_mockups_lag_behind_the_tumbling_client(tmp_path):
    # capture_tumbling_hil: the client turns at 3 deg/s from t = 0, long before any contact.
    figs = {}
    for lead in (0.0, 0.004):
        out = tmp_path / f"lead_{lead}"
        s = run_scenario(load_scenario(SCENARIO_DIR / "capture_tumbling_hil.yaml",
                                       {"duration_s": 0.6, "facility.kuka_lead_s": lead}), out, handle_sigint=False)
        assert s["status"] == "ok"
        assert s["cycle"] != "compiled" or lead == 0.0
        figs[lead] = _client_rotation_lag_s(read_trace(out)[0])
    lag0, err0 = figs[0.0]
    lag1, err1 = figs[0.004]
    print("lag without / with the lead [ms]", 1e3 * lag0, 1e3 * lag1, "error rms [rad]", err0, err1)
    # the interpolating interface's period, 4 cycles of 1 ms: the independent prediction of the lag
    assert lag0 == pytest.approx(0.004, rel=0.05)
    assert abs(lag1) < 0.1 * lag0 and err1 < 0.1 * err0


def test_the_compiled_cycle_leaves_the_lead_to_the_readable_stages():
    from facility.build import build
    from facility.compiled.facility import facility_cycle
    from facility.safety.supervisor import Supervisor
    from facility.trace import trace_columns

    scn = load_scenario(SCENARIO_DIR / "contact_push_hil.yaml", {"facility.kuka_lead_s": 0.004})
    setup = build(scn)
    sup = Supervisor(scn.safety, setup.plant, trace_columns(True, setup.plant.extra_channels()))
    why = facility_cycle(setup.plant, setup.controller, setup.trajectory, sup)
    assert isinstance(why, str) and "kuka_lead_s" in why


def test_a_negative_lead_is_one_line_naming_the_field():
    proc = cli("validate", SCENARIO_DIR / "contact_push_hil.yaml", "--set", "facility.kuka_lead_s=-0.004")
    assert_one_clear_line(proc, "kuka_lead_s", "greater than or equal")
