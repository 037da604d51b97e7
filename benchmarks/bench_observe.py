"""What the client port's observer (on by default with a client, issue 13 item 1) costs in the 1 ms cycle.

In one process, interleaved batch by batch: contact_push_hil with ``facility.passivity.observe``
on (the default) and off. Each batch is ``--cycles`` cycles of sense, base state, controller,
actuate, command, step (no recording), the two setups advancing side by side from t = 0
through the contact (3.03-3.89 s: run at least 4000 cycles in all). Printed per case [us a
cycle]: the best batch and the median batch, and on/off ratios; then the port's own calls
(``ClientPort.step`` and ``ClientPort.record``) timed alone, so the difference can be read
without the plant's noise.

    python benchmarks/bench_observe.py [--batches 25] [--cycles 200]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from cycle_batch import batch_us

from facility.build import build
from facility.scenario import load_scenario
from facility.warmup import warm_up_for

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"



def _batch(setup, k0: int, n: int) -> float:
    return batch_us(setup, k0, n, command=True)


def _port_alone_us(port, n: int = 20000) -> tuple[float, float]:
    """ClientPort.step and .record, alone, on a contact-like force [us a call]."""
    w = np.array([3.0, -1.0, 2.0, 0.1, 0.0, 0.2])
    v = np.array([1e-3, 0.0, -2e-4])
    p = np.zeros(3)
    buf = np.zeros(4)
    t = time.perf_counter()
    for i in range(n):
        p[0] = i * 1e-6
        port.step(w.copy(), v, p, p)
    t_step = (time.perf_counter() - t) / n * 1e6
    t = time.perf_counter()
    for _ in range(n):
        port.record(buf)
    return t_step, (time.perf_counter() - t) / n * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, default=25)
    ap.add_argument("--cycles", type=int, default=200)
    args = ap.parse_args()
    path = SCENARIOS / "contact_push_hil.yaml"
    scns = {"observe_on": load_scenario(path), "observe_off": load_scenario(path, {"facility.passivity.observe": False})}
    for scn in scns.values():
        warm_up_for(scn)
    setups = {k: build(s) for k, s in scns.items()}
    assert setups["observe_on"].plant.client.passivity is not None
    assert setups["observe_off"].plant.client.passivity is None
    times = {k: [] for k in setups}
    k = 0
    for _ in range(args.batches):
        for name, setup in setups.items():
            times[name].append(_batch(setup, k, args.cycles))
        k += args.cycles
    for name, ts in times.items():
        print(f"{name:12s} best {min(ts):7.1f} us/cycle  median {statistics.median(ts):7.1f} us/cycle")
    on, off = times["observe_on"], times["observe_off"]
    print(f"on/off       best {min(on) / min(off):5.3f}  median {statistics.median(on) / statistics.median(off):5.3f}"
          f"  (median of per-batch ratios {statistics.median(a / b for a, b in zip(on, off)):5.3f}; "
          f"{k} cycles, to t = {k * 1e-3:.1f} s)")
    t_step, t_rec = _port_alone_us(setups["observe_on"].plant.client.passivity)
    print(f"ClientPort.step alone {t_step:5.2f} us/call, ClientPort.record alone {t_rec:5.2f} us/call")


if __name__ == "__main__":
    main()
