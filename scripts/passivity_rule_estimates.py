"""The energy rule's estimates on the facility's stiff long-delay bounce (docs/passivity.md section 6d).

    python scripts/passivity_rule_estimates.py [--duration 1.0] [--cases 12:3:15:1,12:3:15:0,...]

bounce_1d_hil at c = 0, k = 1e5 N/m, KUKA period P x delay D periods x servo bandwidth, the delay
controller on (1) or off (0), with the rule's threshold out of reach (1e9 J) so each run goes to its
end: every cycle the rule's call records the port's E and the energy in flight to first order
(F . d), to second order with k estimated from the force's rate (facility/passivity/in_flight.py)
and with the bumper's true k. One markdown row per case: the largest created-energy estimate of each,
the first time each crosses 0.25 J (the map's rule), the k estimate's range in contact, the final
speed over the approach's.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from facility.passivity import port as port_mod
from facility.passivity.in_flight import StiffnessEstimate, in_flight_work_J
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import read_trace

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
K_TRUE = 1e5  # the bumper's stiffness set below [N/m]
RULE_J = 0.25  # the map's rule (bounce_map_hil.yaml)


def _case(P: int, D: int, bw: float, on: bool, duration: float) -> dict:
    rows = []
    est = {}

    def violation(self):  # the rule's call, once a cycle: record, never stop
        F, d = self._F_prev, self.d_pending
        if self._p_prev is None:
            return None
        if "k" not in est:
            est["k"] = StiffnessEstimate(self.pc.v_floor_mps * self.h, self.f_floor_N)
        k = est["k"].update(F, self._p_prev)
        E = self.energy_J
        k_true = K_TRUE if float(F @ F) >= self.f_floor_N ** 2 else 0.0  # in contact, as the estimate decides
        rows.append((E, float(F @ d), in_flight_work_J(F, d, k), in_flight_work_J(F, d, k_true), k))
        return None

    orig = port_mod.ClientPort.violation
    port_mod.ClientPort.violation = violation
    try:
        over = {"duration_s": duration, "client.bumper.damping_Ns_per_m": 0.0, "client.bumper.stiffness_N_per_m": K_TRUE,
                "facility.kuka_period_cycles": P, "facility.kuka_delay_periods": D,
                "facility.kuka_servo.bandwidth_hz": bw, "facility.passivity.delay": on,
                "facility.passivity.max_emulation_energy_J": 1e9, "facility.truth": False}
        with tempfile.TemporaryDirectory() as tmp:
            s = run_scenario(load_scenario(SCEN / "bounce_1d_hil.yaml", over), Path(tmp), handle_sigint=False)
            tr = read_trace(Path(tmp))[0]
    finally:
        port_mod.ClientPort.violation = orig
    a = np.array(rows)
    E, w1, w2, wk, k = a.T
    c1, c2, ck = -(E + w1), -(E + w2), -(E + wk)

    def cross(c):
        i = np.flatnonzero(c > RULE_J)
        return f"{(i[0] + 1) * 1e-3:.3f}" if i.size else "-"

    v = np.asarray(tr["client_linvel_x"]) if "client_linvel_x" in tr else None
    v_end = float(abs(v[-1]) / abs(v[0])) if v is not None and v[0] != 0 else float("nan")
    kin = k[k > 0]
    return {"P": P, "D": D, "bw": bw, "on": on, "status": s["status"], "max_minus_E": float((-E).max()),
            "max1": float(c1.max()), "max2": float(c2.max()), "maxk": float(ck.max()), "t1": cross(c1),
            "t2": cross(c2), "tk": cross(ck), "k_lo": float(np.percentile(kin, 5)) if kin.size else 0.0,
            "k_hi": float(np.percentile(kin, 95)) if kin.size else 0.0, "v_end": v_end}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds (the contact ends by ~0.5 s)")
    ap.add_argument("--cases", default="12:3:15:1,12:3:10:1,12:2:15:1,12:3:15:0,12:2:15:0,4:1:15:0",
                    help="P:D:bandwidth_hz:on, comma-separated")
    args = ap.parse_args()
    print(f"| P [ms] | D | servo [Hz] | passivity | -E max [J] | first order: max [J] / t > {RULE_J} J [s] | "
          "second order (k est): max / t | second order (k true): max / t | k est 5-95 % [N/m] | v end / v0 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for spec in args.cases.split(","):
        P, D, bw, on = spec.split(":")
        r = _case(int(P), int(D), float(bw), on == "1", args.duration)
        print(f"| {r['P']} | {r['D']} | {r['bw']:g} | {'on' if r['on'] else 'off'} | {r['max_minus_E']:.3f} | "
              f"{r['max1']:.3f} / {r['t1']} | {r['max2']:.3f} / {r['t2']} | {r['maxk']:.3f} / {r['tk']} | "
              f"{r['k_lo']:.3g}-{r['k_hi']:.3g} | {r['v_end']:.4f} |", flush=True)


if __name__ == "__main__":
    main()
