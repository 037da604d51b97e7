"""What the bumper and the client port's passivity observer cost in the 1 ms cycle (issue 13).

In one process, interleaved batch by batch: bounce_1d_sim without its bumper, with it
(reference plant); bounce_1d_hil without the bumper, with it, and with it and
facility.passivity.delay on (facility plant, command stage included). Each batch is
``--cycles`` cycles of sense, base state, controller, actuate, command, step (no
recording), run through the contact (the batches start at 0.2 s); the best batch of each
is printed [us a cycle] with the ratio to its plant's bumper-less case.

    python benchmarks/bench_bounce.py [--batches 10] [--cycles 200]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from cycle_batch import batch_us

from facility.build import build
from facility.scenario import load_scenario
from facility.warmup import warm_up_for

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"



def _batch(setup, k0: int, n: int) -> float:
    return batch_us(setup, k0, n, command=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, default=10)
    ap.add_argument("--cycles", type=int, default=200)
    args = ap.parse_args()
    sim, hil = SCENARIOS / "bounce_1d_sim.yaml", SCENARIOS / "bounce_1d_hil.yaml"
    scns = {"sim_no_bumper": load_scenario(sim, {"client.bumper": None}), "sim_bumper": load_scenario(sim),
            "hil_no_bumper": load_scenario(hil, {"client.bumper": None}), "hil_bumper": load_scenario(hil),
            "hil_bumper_passivity": load_scenario(hil, {"facility.passivity.delay": True})}
    for scn in scns.values():
        warm_up_for(scn)
    setups = {k: build(s) for k, s in scns.items()}
    best = {k: float("inf") for k in setups}
    k = 200  # from 0.2 s: the contact
    for _ in range(args.batches):
        for name, setup in setups.items():
            best[name] = min(best[name], _batch(setup, k, args.cycles))
        k += args.cycles
    for name, us in best.items():
        base = best["sim_no_bumper" if name.startswith("sim") else "hil_no_bumper"]
        print(f"{name:22s} {us:8.1f} us/cycle  ratio {us / base:5.2f}")


if __name__ == "__main__":
    main()
