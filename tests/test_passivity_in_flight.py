"""The energy in flight to second order (facility/passivity/in_flight.py) and the energy rule's estimates.

Independent checks: the spring's potential energy difference (closed form), a quadrature of a
nonlinear (Hertzian) spring's work, a linear spring's force samples, the ideal delayed loop
(facility/passivity/loop.py), and the facility's 48 ms stiff bounce under the map's 0.25 J rule."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import SCENARIO_DIR

from facility.errors import ModelError
from facility.passivity.in_flight import StiffnessEstimate, in_flight_work_J
from facility.passivity.loop import bounce_loop
from facility.passivity.observer import ALPHA_MAX_NS_PER_M, V_FLOOR_MPS
from facility.passivity.port import ClientPort
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import read_trace

M, K, V0, H = 200.0, 1e5, 0.05, 1e-3  # bounce_1d_hil's client, the map's stiffest bumper, approach, step
KE0 = 0.5 * M * V0 ** 2  # 0.25 J: the map's rule (bounce_map_hil.yaml)


def _unit(rng):
    n = rng.normal(size=3)
    return n / np.linalg.norm(n)


def test_second_order_is_the_linear_springs_potential_difference():
    """W2 = U(x_r) - U(x_c), U = k max(p, 0)^2 / 2, p the penetration along the force's direction n:
    compressing, unloading part way and opening within d (the three branches), any direction of d."""
    rng = np.random.default_rng(13)
    branches = set()
    for _ in range(300):
        n, k = _unit(rng), 10.0 ** rng.uniform(3, 5)
        p_r = rng.uniform(1e-5, 3e-3)
        F = k * p_r * n  # the spring pushes out, along n
        d = rng.normal(scale=2e-3, size=3)
        p_c = p_r - float(n @ d)  # moving along n unloads
        branches.add("compress" if p_c > p_r else ("unload" if p_c > 0 else "open"))
        exact = 0.5 * k * (p_r ** 2 - max(p_c, 0.0) ** 2)
        assert in_flight_work_J(F, d, k) == pytest.approx(exact, rel=1e-10, abs=1e-15)
    assert branches == {"compress", "unload", "open"}
    F, d = np.array([3.0, -4.0, 0.0]), np.array([1e-3, 2e-3, -5e-4])
    assert in_flight_work_J(F, d, 0.0) == float(F @ d)  # no stiffness known: the first order
    assert in_flight_work_J(np.zeros(3), d, K) == 0.0  # no force, no contact: nothing in flight


def test_first_order_is_a_lower_bound_of_the_created_energy_for_a_nonlinear_spring():
    """For a unilateral spring whose force grows with the penetration (here Hertzian, f = c p^1.5) the
    work over the pending path, by quadrature, is never above F . d: -(E + F . d) never reads more
    created energy than the spring lets the loop hold. The linear second order is between them."""
    rng = np.random.default_rng(7)
    s = np.linspace(0.0, 1.0, 20001)
    for _ in range(100):
        n, c = _unit(rng), 10.0 ** rng.uniform(6, 8)
        p_r = rng.uniform(1e-5, 3e-3)
        F = c * p_r ** 1.5 * n
        d = rng.normal(scale=2e-3, size=3)
        p = np.maximum(p_r - s * float(n @ d), 0.0)
        f = c * p ** 1.5 * float(n @ d)  # the force's component along d along the path (n . d each step)
        W = float(np.sum((f[1:] + f[:-1]) * 0.5) * (s[1] - s[0]))
        assert W <= float(F @ d) + 1e-9 * abs(float(F @ d))
        assert in_flight_work_J(F, d, K) <= float(F @ d)


def test_stiffness_estimate_is_the_springs_for_oblique_motion():
    """k_est = |dF|^2 / (-dF . dx) recovers k of a spring K = k n n^T whatever the direction of the
    rendered motion; it ignores steps out of contact (|F| below the floor) and below the motion floor."""
    rng = np.random.default_rng(3)
    n = _unit(rng)
    wall = np.zeros(3)
    est = StiffnessEstimate(1e-8, 0.1)
    x = wall + 1e-4 * n  # start free (p = -(x - wall) . n < 0: a gap), going in along -n with a tangential part
    direction = -n + 0.7 * _unit(rng)
    ks = []
    for _ in range(40):
        p = -float((x - wall) @ n)
        F = K * max(p, 0.0) * n
        ks.append(est.update(F, x))
        x = x + 2e-5 * direction / np.linalg.norm(direction)
    ks = np.array(ks)
    assert ks[0] == 0.0  # free: no estimate
    in_contact = ks > 0
    assert in_contact.sum() > 20
    np.testing.assert_allclose(ks[in_contact][1:], K, rtol=1e-9)  # the first in-contact step straddles the face
    k_before = est.k_N_per_m
    x_last = x - 2e-5 * direction / np.linalg.norm(direction)  # the last sample's position (and its force)
    x_tiny = x_last - 5e-9 * n  # 5 nm further in: a step below the 10 nm floor, with its spring force
    F_tiny = K * -float((x_tiny - wall) @ n) * n
    assert est.update(F_tiny, x_tiny) == k_before  # below the motion floor: the last estimate stands
    assert est.update(np.full(3, 0.01), x) == 0.0  # below the force floor: out of contact, estimate anew


def _ideal_loop(N, compensate=1):
    n = 3000
    out = np.zeros((8, n))
    s = bounce_loop(M, K, 0.0, V0, H, N, n, compensate, ALPHA_MAX_NS_PER_M, V_FLOOR_MPS, out, 2)
    o = out[:, :s]
    F, E, x = o[0], o[3], o[4]
    i = np.arange(s)
    xb = np.concatenate([[0.0], x[:-1]])  # the body's position before step i
    xpad = np.concatenate([[0.0], x])
    x_r = np.where(i - N >= 0, xpad[np.clip(i - N, 0, None)], V0 * (i - N) * H)  # the rendered position
    vb = np.concatenate([[V0], o[5][:-1]])
    d = xb + H * (vb + F * H / (2.0 * M)) - x_r  # commanded this step minus rendered (loop.py's shift)
    return F, E, x_r, d


@pytest.mark.parametrize("N", [35, 47])
def test_second_order_estimate_on_the_ideal_delayed_loop(N):
    """On the ideal loop (x > 0 penetration, F = -k x_r) the second order with the spring's k is the
    state's own energy, -E + U(x_c) - U(x_r), at every step (the first order below it), and at the
    contact's onset it reads the closed form k (v0 tau)^2 / 2, tau = (N + 1) h the commanded lead: more
    than the approach's m v0^2 / 2 exactly when w tau > 1 (w tau = 0.80 at N = 35, 1.07 at N = 47)."""
    F, E, x_r, d = _ideal_loop(N)
    U = lambda p: 0.5 * K * np.maximum(p, 0.0) ** 2
    e2 = np.array([-(E[j] + in_flight_work_J(np.array([F[j], 0, 0]), np.array([d[j], 0, 0]), K))
                   for j in range(len(F))])
    exact = -E + U(x_r + d) - U(x_r)
    contact = F != 0.0
    np.testing.assert_allclose(e2[contact], exact[contact], rtol=1e-9, atol=1e-12)
    assert np.all(-(E + F * d) <= e2 + 1e-12)
    j = np.flatnonzero(contact)[0]  # the first step the rendering is in contact
    tau = (N + 1) * H
    onset = 0.5 * K * (V0 * tau) ** 2
    assert e2[j] == pytest.approx(onset, rel=0.05)
    w_tau = np.sqrt(K / M) * tau
    assert (e2[j] > KE0) == (w_tau > 1.0)


def test_second_order_rule_needs_a_bumper_port():
    port = ClientPort(200.0, 1e-3, True, 8944.0, 1e-5, 0.25, in_flight="net", rule_in_flight="second_order")
    with pytest.raises(ModelError, match="rule_in_flight"):
        port.bind_pair(None, np.zeros(3), np.eye(3))
    with pytest.raises(ValueError, match="rule_in_flight"):
        ClientPort(200.0, 1e-3, True, 8944.0, 1e-5, 0.25, rule_in_flight="third")


_48MS = {"duration_s": 0.8, "facility.truth": False, "client.bumper.damping_Ns_per_m": 0.0,
         "client.bumper.stiffness_N_per_m": K, "facility.kuka_period_cycles": 12, "facility.kuka_delay_periods": 3,
         "facility.passivity.max_emulation_energy_J": KE0}


def _run(tmp_path, **over):
    s = run_scenario(load_scenario(SCENARIO_DIR / "bounce_1d_hil.yaml", {**_48MS, **over}), tmp_path,
                     handle_sigint=False)
    return s, read_trace(tmp_path)[0]


def test_stable_48ms_stiff_bounce_runs_through_the_default_rule_and_the_unstable_is_stopped(tmp_path):
    """k = 1e5 N/m at 12 ms x 3 periods (48 ms, w tau = 1.07), 15 Hz servo, the map's 0.25 J rule on the
    default (first-order) estimate: compensated it runs through and leaves at the approach speed;
    uncompensated (e ~ 4 at this delay) it is stopped in the contact, its trace kept to the stop; with
    the second-order estimate the unstable loop is stopped sooner (it reads at least as much)."""
    on, tr = _run(tmp_path / "on", **{"facility.passivity.delay": True})
    assert on["status"] == "ok"
    v = tr["client_linvel_x"]
    assert abs(abs(v[-1]) / abs(v[0]) - 1.0) < 3e-3  # the truth's 0.99994
    off, tr_off = _run(tmp_path / "off")
    stop = off["safety_stop"]
    assert off["status"] == "safety_stop" and stop["rule"] == "emulation_energy"
    assert 0.2 < stop["t_s"] < 0.5 and len(tr_off["t_s"]) >= int(stop["t_s"] / 1e-3) - 1
    off2, _ = _run(tmp_path / "off2", **{"facility.passivity.rule_in_flight": "second_order"})
    assert off2["status"] == "safety_stop" and off2["safety_stop"]["rule"] == "emulation_energy"
    assert off2["safety_stop"]["t_s"] < stop["t_s"]


def test_second_order_rule_on_a_two_body_contact_is_a_scenario_error():
    from facility.errors import ScenarioError

    with pytest.raises(ScenarioError, match="rule_in_flight: second_order needs a port against a bumper"):
        load_scenario(SCENARIO_DIR / "contact_push_hil.yaml", {"facility.passivity.rule_in_flight": "second_order"})
    load_scenario(SCENARIO_DIR / "bounce_1d_hil.yaml", {"facility.passivity.rule_in_flight": "second_order"})


@pytest.mark.parametrize("k,N", [(1e4, 12), (1e4, 24), (1e5, 8)])
def test_reserve_at_the_dampers_limit_keeps_the_port_energy_above_minus_1mJ(k, N):
    """Issue 13's E >= -1e-3 J at longer delays (docs/passivity.md 2c): on the ideal loop the reserve's
    residual is the cap's, not the delay's: with alpha_max at the damper's own limit m / h (2e5 N s/m)
    the reserve keeps E above -1 mJ where the default cap (8944 N s/m) lets it fall below, and the bounce
    still leaves at the truth's e (1) within 0.5 %."""
    from facility.passivity.loop import simulate_bounce

    capped = simulate_bounce(M, k, 0.0, V0, H, N, compensate=True, in_flight="reserve")
    limit = simulate_bounce(M, k, 0.0, V0, H, N, compensate=True, in_flight="reserve", alpha_max=M / H)
    assert capped.port_energy_min_J < -1e-3 < limit.port_energy_min_J
    assert abs(limit.restitution - 1.0) < 5e-3
