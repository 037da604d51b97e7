"""Time-domain passivity on a pure-numpy delayed spring loop (facility.passivity.observer, .loop)."""

import numpy as np
import pytest

from facility.passivity import analysis as an
from facility.passivity.loop import simulate_bounce
from facility.passivity.observer import ConductancePassivity, DelayPassivity, delay_pc_step

H = 1e-3  # the facility's 1 ms cycle
V0 = 0.05  # m/s, a slow docking-class approach (bounce_1d_sim.yaml)
# (m, k, c): the 200 kg client on the map's softest / stiffest bumper, and a damped one.
CASES = [(200.0, 1e3, 0.0), (200.0, 1e5, 0.0), (200.0, 1e4, 200.0)]


def _gen(m, e, e_truth):
    """Energy the loop created against the orbit truth's bounce [J]."""
    return 0.5 * m * V0 ** 2 * (e * e - e_truth * e_truth)


@pytest.mark.parametrize("m,k,c", CASES)
@pytest.mark.parametrize("N", [1, 4, 12])
def test_uncompensated_loop_is_the_delayed_bounce_with_half_a_sample_more(m, k, c, N):
    """The sampled loop (F/T sample held over the step, N steps of transport delay) is the
    delayed bounce of the closed form with tau = (N + 1/2) h, to first order in h: 2e-4 for the
    spring; the damper sees the interval's mean rendered velocity, half a step less late than
    the held position, so with c > 0 the match is 1e-3 (measured 4.5e-4 to 5.5e-4)."""
    r = simulate_bounce(m, k, c, V0, H, N)
    assert r.restitution == pytest.approx(an.delayed_restitution(m, k, c, (N + 0.5) * H),
                                          rel=2e-4 if c == 0 else 1e-3)


@pytest.mark.parametrize("m,k,c", CASES)
@pytest.mark.parametrize("N", [1, 4, 12])
def test_observer_sees_the_energy_the_delay_creates(m, k, c, N):
    """Uncompensated: the body leaves with more energy than the truth's, and the observer's E
    goes negative; its final value is (to the bumper's sampled work, an independent sum of
    the loop's own forces and rendered motion) minus the kinetic energy the body gained."""
    r = simulate_bounce(m, k, c, V0, H, N)
    assert r.restitution > an.undelayed_restitution(m, k, c)
    assert r.port_energy_min_J < -1e-4
    ke_gain = 0.5 * m * (r.v_body_mps[-1] ** 2 - V0 ** 2)
    # E = sum P_r h - sum F v_c h, and the body's integrator turns F v_c h into kinetic energy exactly.
    assert r.work_commanded_J[-1] == pytest.approx(ke_gain, rel=1e-9, abs=1e-12)
    assert r.port_energy_J[-1] < 0


@pytest.mark.parametrize("m,k,c", CASES)
@pytest.mark.parametrize("N", [1, 4, 12, 24])
def test_compensated_restitution_is_the_truths(m, k, c, N):
    """Compensated: restitution within 1 % of the undelayed closed form, energy created at least
    10x smaller than without, the observer's E back >= -1e-9 once the body has left, and at
    no time below minus the energy in flight ((N + 1) h of the peak port power: the energy
    the robot renders late while the body, near rest at the turnaround, has none left to
    give; docs/passivity.md)."""
    e_truth = an.undelayed_restitution(m, k, c)
    off = simulate_bounce(m, k, c, V0, H, N)
    on = simulate_bounce(m, k, c, V0, H, N, compensate=True)
    assert on.restitution == pytest.approx(e_truth, rel=0.01)
    assert abs(_gen(m, on.restitution, e_truth)) * 10 < abs(_gen(m, off.restitution, e_truth))
    assert on.port_energy_J[-1] >= -1e-9
    in_flight = np.abs(off.force_N * off.v_body_mps).max() * (N + 1) * H
    assert on.port_energy_min_J >= -in_flight
    assert on.alpha.max() > 0 and (on.alpha >= 0).all()


def test_no_contact_no_action():
    """Free motion: zero force, the controller never acts and E stays exactly 0."""
    pc = DelayPassivity(3, H, mobility=H / 400.0)
    for _ in range(100):
        u = pc.step(np.zeros(3), np.array([0.1, -0.2, 0.0]), np.zeros(3))
        assert not u.any()
    assert not pc.energy_J.any() and not pc.alpha.any()


def test_controller_dissipates_exactly_the_deficit():
    """One step, closed form: with mobility b the damper u = -a vn, vn = v_c / (1 + b a), makes E = 0."""
    E = np.array([-0.01, 0.02])
    alpha, u = np.zeros(2), np.zeros(2)
    F, v_c, p_r = np.array([-50.0, -50.0]), np.array([0.04, 0.04]), np.array([-1.0, -1.0])
    b = H / 400.0
    delay_pc_step(E, alpha, u, F, v_c, p_r, b, H, 1e6, 1e-5, 1)
    vn = v_c[0] + b * u[0]
    assert E[0] == pytest.approx(0.0, abs=1e-15)
    assert u[0] == pytest.approx(-alpha[0] * vn, rel=1e-12) and alpha[0] > 0
    # the second axis had energy to spare: no action, E integrates the power
    assert alpha[1] == 0 and E[1] == pytest.approx(0.02 + (-1.0 - (-50.0 * 0.04)) * H)


def test_cap_and_floor():
    E = np.array([-10.0, -10.0])
    alpha, u = np.zeros(2), np.zeros(2)
    delay_pc_step(E, alpha, u, np.array([-1.0, -1.0]), np.array([0.1, 1e-6]), np.zeros(2), 0.0, H, 500.0, 1e-5, 1)
    assert alpha[0] == 500.0 and u[0] == pytest.approx(-50.0)  # capped
    assert alpha[1] == 0.0 and u[1] == 0.0  # below the velocity floor: waits
    assert E[1] < 0


def test_conductance_element():
    pc = ConductancePassivity(1, H, beta_max=1.0, f_floor_N=0.1)
    beta = pc.step(np.array([-3.0]), np.array([10.0]))
    assert beta[0] == pytest.approx(3.0 * H / (100.0 * H)) and pc.energy_J[0] == pytest.approx(0.0, abs=1e-15)
    beta = pc.step(np.array([2.0]), np.array([10.0]))
    assert beta[0] == 0.0 and pc.energy_J[0] == pytest.approx(2.0 * H)


def test_bad_construction():
    with pytest.raises(ValueError, match="DelayPassivity"):
        DelayPassivity(0, H, 0.0)
    with pytest.raises(ValueError, match="ConductancePassivity"):
        ConductancePassivity(1, H, 0.0, 0.0)


@pytest.mark.parametrize("k", [1e3, 1e4, 1e5])
def test_net_controller_restores_the_undelayed_lossless_bounce(k):
    """The sampled 1-D loop (facility.passivity.loop) with the delay controller in its net mode
    (E driven to -F d, d the commanded, not yet rendered displacement): a lossless bumper (c = 0)
    leaves at the undelayed truth e = 1 within 2e-4 at every delay up to 48 cycles, where the
    loop alone gains up to 4x, and the textbook controller (E to 0) is further from 1 at every
    delay (it pays the energy in flight as if created: docs/passivity.md 2b)."""
    from facility.passivity.loop import simulate_bounce

    for n in (0, 1, 4, 12, 48):
        off = simulate_bounce(200.0, k, 0.0, 0.05, 1e-3, n)
        net = simulate_bounce(200.0, k, 0.0, 0.05, 1e-3, n, compensate=True, in_flight="net")
        plain = simulate_bounce(200.0, k, 0.0, 0.05, 1e-3, n, compensate=True)
        assert off.restitution > 1.0
        assert abs(net.restitution - 1.0) < 2e-4, (n, net.restitution)
        assert abs(plain.restitution - 1.0) > abs(net.restitution - 1.0)
