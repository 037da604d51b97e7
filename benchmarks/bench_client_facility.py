"""The facility cycle with a client (second KUKA, flange F/T, virtual client) against free motion.

Runs paper_hil_jt (free motion) and contact_push_hil (or capture_tumbling_hil) unpaced with
stage profiling, interleaved ``--repeat`` times in one process (this VM's speed drifts by
factors between minutes: a ratio measured side by side is what holds), and prints each
one's median cycle [us], its stages, and the ratio contact / free motion.

    python benchmarks/bench_client_facility.py [--seconds 3.5] [--repeat 3] [--scenario contact_push_hil]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from facility.rt_loop.loop import STAGES  # noqa: E402
from facility.run import run_scenario  # noqa: E402
from facility.scenario import load_scenario  # noqa: E402


def _once(name: str, seconds: float) -> np.ndarray:
    scn = load_scenario(ROOT / "scenarios" / f"{name}.yaml", {"duration_s": seconds})
    s = run_scenario(scn, None, profile=True, handle_sigint=False)
    assert s["status"] == "ok", s["status"]
    return np.asarray(s["_stage_ns"], float) / 1e3  # (cycles, stages) [us]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.5, help="simulated seconds per run (contact_push's first contact is at 3.03 s)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scenario", default="contact_push_hil")
    a = ap.parse_args()
    runs = {"paper_hil_jt": [], a.scenario: []}
    for _ in range(a.repeat):
        for name in runs:
            runs[name].append(_once(name, a.seconds))
    med = {}
    for name, rs in runs.items():
        per_run = [np.median(r.sum(axis=1)) for r in rs]
        med[name] = float(np.median(per_run))
        stages = np.median(np.vstack(rs), axis=0)
        print(f"{name:22s} median cycle {med[name]:7.1f} us (runs: {', '.join(f'{x:.1f}' for x in per_run)})")
        print("    " + "  ".join(f"{s} {v:.1f}" for s, v in zip(STAGES, stages)))
    ratios = [np.median(c.sum(axis=1)) / np.median(f.sum(axis=1)) for c, f in zip(runs[a.scenario], runs["paper_hil_jt"])]
    print(f"ratio {a.scenario} / paper_hil_jt: {med[a.scenario] / med['paper_hil_jt']:.2f} "
          f"(per interleaved pair: {', '.join(f'{r:.2f}' for r in ratios)})")


if __name__ == "__main__":
    main()
