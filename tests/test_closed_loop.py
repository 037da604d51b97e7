"""FL in closed loop on the rigid reference plant follows eq. 16 (cross-cutting test).

The reference is held at a pose a few mm and one degree away from the start pose, so the
error starts at dx(0) = -offset with dx'(0) = 0 and, if eq. 13-15 linearize the
free-floating dynamics exactly, obeys dx'' + 13 dx' + 40 dx = 0 (K_d = 13, K_p = 40,
M = I; roots -5 and -8):  dx(t) = dx(0) (8 e^{-5t} - 5 e^{-8t}) / 3  on every axis.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import SCENARIO_DIR, XYZ, columns

from controllers.trajectory import Reference
from facility.scenario import load_scenario

DURATION_S = 1.5
OFFSET_POS_M = np.array([0.004, -0.003, 0.005])
OFFSET_AXIS = np.array([1.0, 2.0, -1.0]) / np.sqrt(6.0)
OFFSET_ANGLE_RAD = np.deg2rad(1.0)


@pytest.fixture(scope="module")
def fl_run(traced_run):
    scn = load_scenario(SCENARIO_DIR / "paper_sim_fl.yaml")
    scn = scn.model_copy(update={"duration_s": DURATION_S})
    assert scn.arm.joints == "rigid" and scn.plant == "reference"
    assert scn.controller.kp == (40.0,) * 6 and scn.controller.kd == (13.0,) * 6
    assert scn.controller.mass == (1.0,) * 6

    from facility.build import build

    start = build(scn).trajectory(0.0)  # the tool pose at q0
    target = Reference(
        pos_m=start.pos_m + OFFSET_POS_M,
        rot=pin.exp3(OFFSET_ANGLE_RAD * OFFSET_AXIS) @ start.rot,
        twist=np.zeros(6),
        accel=np.zeros(6),
    )
    run = traced_run(scn, trajectory=lambda t_s: target)
    assert run.result.status == "ok"
    return run


def _analytic(t, dx0):
    shape = (8.0 * np.exp(-5.0 * t) - 5.0 * np.exp(-8.0 * t)) / 3.0
    return np.outer(shape, dx0)


def test_initial_error_is_the_offset(fl_run):
    tr = fl_run.trace
    np.testing.assert_allclose(columns(tr, "err_pos", XYZ)[0], -OFFSET_POS_M, atol=1e-12)
    # R_c R_t^T = exp(-angle axis): Delta phi = -sin(angle) axis
    np.testing.assert_allclose(columns(tr, "err_ori", XYZ)[0], -np.sin(OFFSET_ANGLE_RAD) * OFFSET_AXIS, atol=1e-12)


def test_error_follows_the_eq16_solution(fl_run):
    """Within 1 % of the offset over the run.

    Why 1 %: the controller holds its torque for the 1 ms period (zero-order hold), so the
    loop is the exact discretization of eq. 16 only at the samples: the sampled solution
    drifts from the continuous one by O(dt |lambda_max|) = 1 ms * 8 rad/s = 0.8 %
    (measured: 0.08-0.09 %). The orientation error's nonlinearity (Delta phi = sin(angle)
    axis, d/dt Delta phi = cos(angle) w) adds 1 - cos(1 deg) = 1.5e-4. For scale: an
    effective K_p or K_d off by 5 % (e.g. a Lambda or mass error) deviates by 2 %.
    """
    tr = fl_run.trace
    t = tr["t_s"]
    for prefix in ("err_pos", "err_ori"):
        err = columns(tr, prefix, XYZ)
        dx0 = err[0]
        dev = np.abs(err - _analytic(t, dx0)).max() / np.linalg.norm(dx0)
        assert dev < 0.01, f"{prefix}: deviates {dev:.2%} of |dx(0)| from eq. 16"
    # the run is long enough for the response to have decayed (analytic: 0.15 % at 1.5 s)
    assert np.linalg.norm(columns(tr, "err_pos", XYZ)[-1]) < 0.01 * np.linalg.norm(OFFSET_POS_M)


def test_error_follows_the_sampled_eq16(fl_run):
    """Against the exact zero-order-hold recursion of x'' = u, u = -40 x - 13 x' (per axis).

    This removes the 1 ms discretization from the comparison, so the bounds can be tight.
    Orientation: 2e-4 of the offset covers the nonlinearity 1 - cos(1 deg) = 1.5e-4
    (measured 4e-5). Position has no such term; what remains is the change of the tool
    acceleration within a step under a held torque (measured 2e-6); 2e-5 keeps 10x
    margin and still fails on one cycle of extra loop delay (5e-4).
    """
    tr = fl_run.trace
    dt = fl_run.setup.scenario.dt_s
    for prefix, bound in (("err_pos", 2e-5), ("err_ori", 2e-4)):
        err = columns(tr, prefix, XYZ)
        x, v = err[0].copy(), np.zeros(3)
        pred = np.empty_like(err)
        for k in range(len(err)):
            pred[k] = x
            u = -40.0 * x - 13.0 * v
            x, v = x + dt * v + 0.5 * dt * dt * u, v + dt * u
        dev = np.abs(err - pred).max() / np.linalg.norm(err[0])
        assert dev < bound, f"{prefix}: deviates {dev:.2e} of |dx(0)| from the sampled eq. 16"


def test_ee_moves_in_a_straight_line_to_the_target(fl_run):
    # eq. 16 is decoupled per axis with equal gains: the error keeps its direction.
    err = columns(fl_run.trace, "err_pos", XYZ)
    direction = err[0] / np.linalg.norm(err[0])
    lateral = err - np.outer(err @ direction, direction)
    assert np.abs(lateral).max() < 1e-4 * np.linalg.norm(err[0])
