"""contact_push_hil and capture_tumbling_hil: facility off / passivity on / on with the in-flight reserve vs orbit.

    python scripts/passivity_contact_table.py [--out runs/passivity_contact] [--only push|capture]

The orbit run gets the facility's arm (flexible joints, Stribeck gear friction: the
comparison measures the emulation, not the arm model; docs/contact.md, "Facility vs orbit").
Prints one markdown row per run: the client's velocity after contact (capture: at the end) (and its distance from the
orbit's, % of the orbit's speed), the servicer base's largest displacement (and % vs orbit), the
impulse, how often the contact flag toggles, the client port's smallest E, the status.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ARM = {"arm.joints": "flexible", "arm.friction.model": "stribeck",
       "arm.friction.coulomb_Nm": [0.55, 0.87, 0.64, 1.28, 0.84, 0.30, 0.56],
       "arm.friction.viscous_Nms_per_rad": [1.0, 1.0, 0.5, 0.5, 0.3, 0.1, 0.1]}
VARIANTS = {"off": {"facility.passivity.observe": True},
            "on (net, the default)": {"facility.passivity.delay": True},
            "on, in_flight none": {"facility.passivity.delay": True, "facility.passivity.in_flight": "none"},
            "on, in_flight reserve": {"facility.passivity.delay": True, "facility.passivity.in_flight": "reserve"}}


def run(path: str, over: dict, out: Path) -> tuple[dict, dict]:
    from facility.run import run_scenario
    from facility.scenario import load_scenario
    from facility.trace import read_trace

    s = run_scenario(load_scenario(path, over), out, handle_sigint=False)
    tr, _ = read_trace(out)
    return s, tr


def row(name: str, s: dict, tr: dict, ref: tuple | None) -> tuple:
    c = s.get("contact", {})
    v = np.array(c.get("client_linvel_after_mps") or [tr[f"client_linvel_{a}"][-1] for a in "xyz"])
    b = np.stack([tr[f"base_pos_{a}"] for a in "xyz"], 1)
    base = float(np.linalg.norm(b - b[0], axis=1).max())
    flag = next((tr[k] for k in ("in_contact", "contact_flag") if k in tr), None)
    toggles = int(np.abs(np.diff(flag)).sum()) if flag is not None else -1
    e_min = float(tr["port_energy_J"].min()) if "port_energy_J" in tr else float("nan")
    if ref is None:
        dv, db = "", ""
    else:
        v0, b0 = ref
        dv = f"{np.linalg.norm(v - v0) / np.linalg.norm(v0) * 100:.2f} %"
        db = f"{(base - b0) / b0 * 100:+.2f} %"
    print(f"| {name} | ({', '.join(f'{x * 1e3:.3f}' for x in v)}) | {dv} | {base * 1e3:.2f} | {db} | "
          f"{c.get('impulse_Ns', float('nan')):.4f} | {toggles} | {e_min * 1e3:.3g} | {s['status']} |")
    if name.startswith("facility") or "total" in s.get("momentum", {}):
        tot = s.get("momentum", {}).get("total", {})
        em = s.get("emulation", {})
        w = [tr[f"client_angvel_{a}"][-1] for a in "xyz"]
        print(f"|   | total momentum drift {tot.get('max_linear_drift_Ns', float('nan')):.2g} N s, "
              f"{tot.get('max_angular_drift_Nms', float('nan')):.2g} N m s; client angvel at the end "
              f"({', '.join(f'{np.degrees(x):.4f}' for x in w)}) deg/s; emulation error max client "
              f"{em.get('max_client_position_error_m', float('nan')) * 1e3:.3f} mm / "
              f"{em.get('max_client_orientation_error_deg', float('nan')):.4f} deg |||||||")
    return v, base


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/passivity_contact")
    p.add_argument("--only", choices=("push", "capture"), default=None)
    args = p.parse_args(argv)
    out = Path(args.out)
    cases = [("push", "scenarios/contact_push_sim.yaml", "scenarios/contact_push_hil.yaml"),
             ("capture", "scenarios/capture_tumbling_sim.yaml", "scenarios/capture_tumbling_hil.yaml")]
    for tag, sim, hil in cases:
        if args.only and tag != args.only:
            continue
        print(f"\n{tag}: | run | client velocity after [mm/s] | vs orbit | base displacement max [mm] | vs orbit | "
              "impulse [N s] | contact toggles | port E min [mJ] | status |")
        print("|---|---|---|---|---|---|---|---|---|")
        s, tr = run(sim, ARM, out / tag / "orbit")
        ref = row("orbit (same arm)", s, tr, None)
        for name, over in VARIANTS.items():
            s, tr = run(hil, over, out / tag / name)
            row(f"facility, {name}", s, tr, ref)
            (out / tag / name / "contact.json").write_text(json.dumps(s.get("contact", {}), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
