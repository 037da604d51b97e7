"""What the client satellite costs in the reference plant's cycle (issue 12).

In one process, interleaved batch by batch (no client, push, capture, no client, ...):
contact_push_sim without its client block (the 2 kg probe tool only), contact_push_sim
(client, contact pair, the extra mj_forward, the client columns' reads) and
capture_tumbling_sim (client, gripper check, target-relative reference). Each batch is
``--cycles`` cycles of sense, base state, controller, actuate, step (no recording); the
best batch of each is printed [us a cycle] with the ratios to the no-client plant.

    python benchmarks/bench_client.py [--batches 15] [--cycles 200]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from cycle_batch import batch_us

from facility.build import build
from facility.kernels import warm_up
from facility.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"



def _batch(setup, k0: int, n: int) -> float:
    return batch_us(setup, k0, n, command=False)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, default=15)
    ap.add_argument("--cycles", type=int, default=200)
    args = ap.parse_args()
    warm_up()
    push = SCENARIOS / "contact_push_sim.yaml"
    setups = {"no_client": build(load_scenario(push, {"client": None})),
              "contact_push": build(load_scenario(push)),
              "capture_tumbling": build(load_scenario(SCENARIOS / "capture_tumbling_sim.yaml"))}
    best = {k: float("inf") for k in setups}
    for r in range(args.batches):
        for name, setup in setups.items():
            best[name] = min(best[name], _batch(setup, r * args.cycles, args.cycles))
    base = best["no_client"]
    for name, us in best.items():
        print(f"{name:18s} {us:8.1f} us/cycle  ratio {us / base:5.2f}")


if __name__ == "__main__":
    main()
