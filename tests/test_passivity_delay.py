"""Loop-delay identification (facility.passivity.delay_id) on signals and on the facility."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import SCENARIO_DIR

from facility.passivity.delay_id import expected_loop_delay_s, identify_delay, identify_loop_delay
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import read_trace


def test_fractional_delay_of_a_known_signal():
    t = np.arange(0, 3.0, 1e-3)
    f = lambda s: np.column_stack([np.sin(2.1 * s) + 0.3 * np.sin(5.3 * s), np.cos(1.7 * s), 0 * s])  # noqa: E731
    tau = 0.0073  # 7.3 cycles: between rows
    est = identify_delay(t, f(t), f(t - tau) + 0.01, max_delay_s=0.05)
    assert est.tau_s == pytest.approx(tau, abs=2e-6)  # linear interpolation of a smooth signal
    assert est.rms_m < 1e-5


def _facility(tmp_path, **facility):
    over = {"duration_s": 3.0, **{f"facility.{k}": v for k, v in facility.items()}}
    s = run_scenario(load_scenario(SCENARIO_DIR / "paper_hil_jt.yaml", over), tmp_path, handle_sigint=False)
    trace, _ = read_trace(tmp_path)
    return s, trace


@pytest.mark.parametrize("period,delay", [(1, 0), (4, 1), (12, 3)])
def test_interpolated_command_delay_is_d_plus_one_periods(tmp_path, period, delay):
    """With interpolation the command chain is (D + 1) P cycles and the servo, fed forward,
    adds no lag of the first order: identified within 0.1 ms (measured within 0.05 ms)."""
    s, trace = _facility(tmp_path, kuka_period_cycles=period, kuka_delay_periods=delay)
    tau = s["energy"]["identified_loop_delay_s"]
    assert tau == pytest.approx(expected_loop_delay_s(period, delay, True, 1e-3), abs=1e-4)
    assert identify_loop_delay(trace).tau_s == tau


def test_zero_order_hold_adds_the_servo_lag(tmp_path):
    """Without interpolation: the hold's (P - 1)/2 + 1 cycles plus a servo lag between 0 and
    2 zeta / (2 pi f_bw) (no velocity feed-forward; docs/passivity.md)."""
    s, _ = _facility(tmp_path, kuka_period_cycles=4, kuka_interpolate=False)
    tau = s["energy"]["identified_loop_delay_s"]
    chain = expected_loop_delay_s(4, 0, False, 1e-3)
    assert chain < tau < chain + 2 * 1.0 / (2 * math.pi * 15.0)


def test_reference_plant_has_no_loop():
    assert identify_loop_delay({"t_s": np.arange(10) * 1e-3, "base_pos_x": np.zeros(10)}) is None
