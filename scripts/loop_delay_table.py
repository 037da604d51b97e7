"""The facility's identified loop delay across the KUKA command settings (docs/passivity.md's table).

    python scripts/loop_delay_table.py [--duration 4]

Runs paper_hil_jt (the base moves from the arm's reaction) for KUKA period 1, 4, 12
cycles x delay 0..3 periods with interpolation, then a few zero-order-hold and servo
bandwidth cases, and prints one markdown row per case: the identified delay
(facility.passivity.delay_id) beside the command chain's expected value.
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

from facility.passivity.delay_id import expected_loop_delay_s, identify_loop_delay
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import read_trace

BASE = Path(__file__).resolve().parents[1] / "scenarios" / "paper_hil_jt.yaml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=4.0, help="simulated seconds per case (the move starts at 1 s)")
    args = ap.parse_args()
    cases = [(p, d, True, 15.0) for p in (1, 4, 12) for d in range(4)]
    cases += [(4, 0, False, 15.0), (12, 0, False, 15.0), (4, 0, False, 5.0), (4, 0, True, 5.0), (4, 0, True, 40.0)]
    print("| period [cycles] | delay [periods] | interpolate | servo bandwidth [Hz] | expected chain [ms] | "
          "servo lag bound [ms] | identified [ms] | fit rms [um] |")
    print("|---|---|---|---|---|---|---|---|")
    for p, d, interp, bw in cases:
        over = {"duration_s": args.duration, "facility.kuka_period_cycles": p, "facility.kuka_delay_periods": d,
                "facility.kuka_interpolate": interp, "facility.kuka_servo.bandwidth_hz": bw}
        with tempfile.TemporaryDirectory() as tmp:
            run_scenario(load_scenario(BASE, over), Path(tmp), handle_sigint=False)
            est = identify_loop_delay(read_trace(Path(tmp))[0])
        lag = 0.0 if interp else 2.0 / (2 * math.pi * bw) * 1e3  # kd / kp = 2 zeta / w_bw, zeta = 1
        print(f"| {p} | {d} | {'yes' if interp else 'no'} | {bw:g} | {expected_loop_delay_s(p, d, interp, 1e-3) * 1e3:.1f} | "
              f"0 .. {lag:.1f} | {est.tau_s * 1e3:.2f} | {est.rms_m * 1e6:.2f} |", flush=True)


if __name__ == "__main__":
    main()
