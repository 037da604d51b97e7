"""Paced mode: run paper_hil_jt against the wall clock at 1 kHz and report period errors.

    python benchmarks/bench_paced.py [--seconds 60] [--scenario FILE] [--pacing spin,sleep-spin]
                                     [--cycle readable|auto|compiled]

Prints the lateness of each cycle's start against its absolute deadline (p50, p99,
p99.9, max), the slack left before each deadline, the overrun count, and which of the
real-time settings were requested and granted, for each pacing strategy (spin,
sleep-spin; see facility/rt_loop/clock.py). Run it on an idle
machine: other load shows up directly in the figures.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from facility.build import build  # noqa: E402
from facility.kernels import warm_up  # noqa: E402
from facility.rt_loop import PacedClock, run_loop  # noqa: E402
from facility.scenario import load_scenario  # noqa: E402
from facility.trace import TraceRecorder, trace_columns  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper_hil_jt.yaml"))
    ap.add_argument("--pacing", default="spin,sleep-spin", help="strategies to run, comma-separated")
    ap.add_argument("--cycle", default="readable", choices=["readable", "auto", "compiled"],
                    help="the 1 ms cycle (facility.compiled); the compiled one runs the supervisor's check "
                         "too (about 1 us), the readable one here does not")
    args = ap.parse_args()
    for strategy in args.pacing.split(","):
        run_one(args, strategy)
    return 0


def run_one(args, strategy: str) -> None:
    scn = load_scenario(args.scenario).model_copy(update={"duration_s": args.seconds})
    setup = build(scn)
    warm_up()
    plant = setup.plant
    rec = TraceRecorder(trace_columns(plant.joints == "flexible", plant.extra_channels()), None)
    clock = PacedClock(scn.dt_s, strategy=strategy)
    steps = int(round(scn.duration_s / scn.dt_s))
    compiled = None
    if args.cycle != "readable":
        from facility.compiled import run_compiled_loop
        from facility.compiled.select import compiled_cycle
        from facility.compiled.warmup import ensure_warm, uses_contact_stages
        from facility.safety.supervisor import Supervisor

        ensure_warm("facility" if plant.name == "facility" else "reference", uses_contact_stages(scn))  # the run's kernels only
        sup = Supervisor(scn.safety, plant, trace_columns(plant.joints == "flexible", plant.extra_channels()))
        compiled, why = compiled_cycle(args.cycle, plant, setup.controller, setup.trajectory, sup)
        if compiled is None and args.cycle == "compiled":
            raise SystemExit(f"no compiled cycle: {why}")
    if compiled is not None:
        res = run_compiled_loop(compiled, steps, scn.dt_s, rec, clock)
    else:
        res = run_loop(plant, setup.controller, setup.trajectory, steps, scn.dt_s, rec, clock)
    print(f"  cycle: {res.path}")
    late = np.asarray(clock.lateness_ns, float) / 1e3
    slack = np.asarray(clock.slack_ns[1:], float) / 1e3
    cyc = rec.array()[:, -1]
    print(f"{scn.name}: {res.steps_done} cycles paced at {scn.dt_s * 1e3:g} ms ({strategy}), status {res.status}")
    print(f"  OS granted: {clock.granted}")
    print("  cycle-start lateness vs absolute deadline [us]: "
          f"p50 {np.percentile(late, 50):.1f}  p99 {np.percentile(late, 99):.1f}  "
          f"p99.9 {np.percentile(late, 99.9):.1f}  max {late.max():.1f}")
    print(f"  slack before the next deadline [us]: p50 {np.percentile(slack, 50):.1f}  "
          f"p1 {np.percentile(slack, 1):.1f}  min {slack.min():.1f}")
    print(f"  cycle compute [us]: p50 {np.percentile(cyc, 50):.1f}  p99 {np.percentile(cyc, 99):.1f}  max {cyc.max():.1f}")
    print(f"  overruns (> {clock.overrun_tol_ns / 1e3:g} us late or past the deadline): {clock.overruns}; "
          f"cycles later than 500 us: {(late > 500).sum()}\n")


if __name__ == "__main__":
    sys.exit(main())
