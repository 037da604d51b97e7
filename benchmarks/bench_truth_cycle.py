"""The 1 ms cycle of an orbit truth's arm (flexible joints, Stribeck friction) on the reference plant:
readable stages against the compiled cycle, interleaved in this one process.

A facility run's truth (facility/truth) runs its scenario on the reference plant with the facility's
LWR; with Stribeck friction (and the hold at capture, with a gripper) the compiled cycle covers it
since facility.compiled.friction_kernels. This runs ``--scenario`` with ``--set``-style updates
(default: paper_sim_jt with paper_hil_jt's arm) on both cycles, alternating, and prints each run's
cycle p50 / p99 [us] (the summary's ``timing``, recording on, no viewer) and the compiled / readable
ratio of the medians (the machine may be shared: compare the ratio, not the absolute figures)::

    python benchmarks/bench_truth_cycle.py [--scenario scenarios/paper_sim_jt.yaml] [--repeat 3] [--seconds 10]
"""

from __future__ import annotations

import argparse
import statistics
import sys

# paper_hil_jt.yaml's arm (its friction comment gives the sources of these values)
HIL_ARM = {"arm.joints": "flexible", "arm.friction.model": "stribeck",
           "arm.friction.coulomb_Nm": [0.55, 0.87, 0.64, 1.28, 0.84, 0.30, 0.56],
           "arm.friction.viscous_Nms_per_rad": [1.0, 1.0, 0.5, 0.5, 0.3, 0.1, 0.1]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="scenarios/paper_sim_jt.yaml")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--rigid", action="store_true", help="rigid joints (the M^-1 rows by mj_solveM)")
    args = p.parse_args()
    from facility.compiled.warmup import ensure_warm
    from facility.run import run_scenario
    from facility.scenario import load_scenario

    upd = {**HIL_ARM, "duration_s": args.seconds}
    if args.rigid:
        upd["arm.joints"] = "rigid"
    scn = load_scenario(args.scenario, upd)
    ensure_warm("reference")
    run_scenario(scn, None, handle_sigint=False, cycle="compiled")  # unmeasured: the kernels load once
    got = {"readable": [], "compiled": []}
    for i in range(args.repeat):
        for cycle in ("readable", "compiled"):
            s = run_scenario(scn, None, handle_sigint=False, cycle=cycle)
            t = s["timing"]
            got[cycle].append(t["cycle_us_p50"])
            print(f"round {i + 1} {cycle:9s} ({s['cycle']['path']}): cycle p50 {t['cycle_us_p50']:.1f} us, "
                  f"p99 {t['cycle_us_p99']:.1f} us", flush=True)
    r, c = statistics.median(got["readable"]), statistics.median(got["compiled"])
    print(f"median p50: readable {r:.1f} us, compiled {c:.1f} us, compiled / readable {c / r:.2f}")


if __name__ == "__main__":
    sys.exit(main())
