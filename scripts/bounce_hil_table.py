"""bounce_1d_hil on the facility against the orbit truth and the delayed closed form (docs/passivity.md's table).

    python scripts/bounce_hil_table.py [--duration 1.5]

For KUKA period 1, 4, 12 cycles (delay 0) and 4 cycles x 2 periods, c = 0 (bounce_1d_sim's
bumper): the orbit truth (bounce_1d_sim), then the facility uncompensated and with the
delay's passivity controller (facility.passivity.delay); one markdown row each: the client
loop's identified delay, the restitution, the closed form at the identified delay (and one
step less: the recorded lab pose is one step old), the energy the facility created
(kinetic energy out minus the truth's), the port observer's minimum E, the peak force.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from facility.passivity import analysis as an
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import read_trace

SCEN = Path(__file__).resolve().parents[1] / "scenarios"


def _run(name: str, over: dict) -> tuple[dict, dict]:
    with tempfile.TemporaryDirectory() as tmp:
        s = run_scenario(load_scenario(SCEN / name, over), Path(tmp), handle_sigint=False)
        return s, read_trace(Path(tmp))[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=1.5, help="simulated seconds per run (the contact ends by ~0.7 s)")
    args = ap.parse_args()
    truth, _ = _run("bounce_1d_sim.yaml", {"duration_s": args.duration})
    te = truth["energy"]
    print(f"orbit truth: e = {te['restitution']:.6f}, kinetic energy out {te['kinetic_energy_out_J']:.6f} J")
    print("| period [cycles] | delay [periods] | passivity | identified tau [ms] | e | closed form at tau / tau - h | "
          "energy created [mJ] | observer E min [mJ] | peak force [N] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for p, d in ((1, 0), (4, 0), (12, 0), (4, 2)):
        for on in (False, True):
            s, tr = _run("bounce_1d_hil.yaml", {"duration_s": args.duration, "facility.kuka_period_cycles": p,
                                                "facility.kuka_delay_periods": d, "facility.passivity.delay": on})
            en = s["energy"]
            tau = en["identified_loop_delay_s"]
            pred = an.delayed_restitution(200.0, 1e4, 0.0, tau)
            pred1 = an.delayed_restitution(200.0, 1e4, 0.0, max(tau - 1e-3, 0.0))
            created = (en["kinetic_energy_out_J"] - te["kinetic_energy_out_J"]) * 1e3
            emin = f"{tr['port_energy_J'].min() * 1e3:.3g}" if "port_energy_J" in tr else "-"
            print(f"| {p} | {d} | {'on' if on else 'off'} | {tau * 1e3:.2f} | {en['restitution']:.4f} | "
                  f"{pred:.4f} / {pred1:.4f} | {created:.3g} | {emin} | {en['peak_force_N']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
