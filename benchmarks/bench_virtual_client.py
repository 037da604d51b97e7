"""What the facility's virtual client costs per 1 ms cycle, and what its integrators keep.

Timing, in one process, interleaved batch by batch: ``VirtualClient.step`` with each
integrator (a tumbling client under a random wrench), ``wrench_to_com_into``, and the floor
of a compiled call with the step's arguments that does nothing (what any numba call costs
from Python). The best batch of each [us a call] and its ratio to the floor.

Conservation, torque-free: 10 s at 1 ms of capture_tumbling's client (200 kg, [40, 45, 35]
kg m^2, 3 deg/s about its minimum axis z with a 0.1 deg/s wobble), and 10 s near the
intermediate axis at 1 rad/s: the largest drift of |L| and of the kinetic energy, relative.

    python benchmarks/bench_virtual_client.py [--batches 30] [--calls 2000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from facility.client.model import ClientParams
from facility.client.virtual import INTEGRATORS, VirtualClient
from facility.client.virtual_kernels import warm_up, wrench_to_com_into


@njit(cache=True)
def _floor(x, p, w, mode, h):
    """Nothing, with step_into's arguments: the cost of calling a kernel from Python."""
    return None


def _time_steps(c: VirtualClient, wrenches: np.ndarray) -> float:
    t = time.perf_counter()
    for w in wrenches:
        c.step(w)
    return (time.perf_counter() - t) / len(wrenches) * 1e6


def _time_floor(c: VirtualClient, wrenches: np.ndarray) -> float:
    x, p, mode, h = c._x, c._p, c._mode, c.dt_s
    t = time.perf_counter()
    for w in wrenches:
        _floor(x, p, w, mode, h)
    return (time.perf_counter() - t) / len(wrenches) * 1e6


def _time_map(wrenches: np.ndarray) -> float:
    R, r, out = np.eye(3), np.array([0.1, 0.2, 0.3]), np.zeros(6)
    t = time.perf_counter()
    for w in wrenches:
        wrench_to_com_into(w, R, r, out)
    return (time.perf_counter() - t) / len(wrenches) * 1e6


def _conservation(w0_radps: np.ndarray, integrator: str) -> tuple[float, float]:
    c = VirtualClient(ClientParams(), 1e-3, integrator)
    c.reset(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), w0_radps)
    L0, T0 = np.linalg.norm(c.momentum()[3:]), c.kinetic_energy_J()
    dL = dT = 0.0
    z = np.zeros(6)
    for _ in range(10000):
        c.step(z)
        dL = max(dL, abs(np.linalg.norm(c.momentum()[3:]) - L0))
        dT = max(dT, abs(c.kinetic_energy_J() - T0))
    return dL / L0, dT / T0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, default=30)
    ap.add_argument("--calls", type=int, default=2000)
    args = ap.parse_args()
    warm_up()
    rng = np.random.default_rng(0)
    wrenches = rng.normal(0.0, 5.0, (args.calls, 6))
    clients = {}
    for name in INTEGRATORS:
        c = VirtualClient(ClientParams(), 1e-3, name)
        c.reset(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3), np.deg2rad([0.1, 0.05, 3.0]))
        clients[name] = c
    _floor(clients["midpoint"]._x, clients["midpoint"]._p, wrenches[0], 0, 1e-3)
    best = {k: float("inf") for k in ["floor", *INTEGRATORS, "wrench_to_com_into"]}
    for _ in range(args.batches):
        best["floor"] = min(best["floor"], _time_floor(clients["midpoint"], wrenches))
        for name, c in clients.items():
            best[name] = min(best[name], _time_steps(c, wrenches))
        best["wrench_to_com_into"] = min(best["wrench_to_com_into"], _time_map(wrenches))
    print(f"best of {args.batches} batches of {args.calls} calls, interleaved (us a call, ratio to the floor)")
    for name, us in best.items():
        print(f"  {name:20s} {us:6.2f} us  ratio {us / best['floor']:5.2f}")
    print(f"  midpoint fixed-point iterations at 3 deg/s: {clients['midpoint'].last_step.iterations}")
    print("torque-free 10 s at 1 ms: max relative drift of |L| and of the kinetic energy")
    for label, w0 in (("3 deg/s, minimum axis", np.deg2rad([0.1, 0.05, 3.0])),
                      ("1 rad/s, intermediate axis", np.array([1.0, 0.01, 0.01]))):
        for name in INTEGRATORS:
            dl, dt = _conservation(w0, name)
            print(f"  {label:28s} {name:9s} |L| {dl:8.1e}  T {dt:8.1e}")


if __name__ == "__main__":
    main()
