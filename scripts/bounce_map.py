"""The bounce map (issue 13 item 5, orbit side): restitution vs loop delay, closed form, sampled loop, orbit truth.

    python scripts/bounce_map.py --workers 2 --out runs/bounce_map

1. Runs the sweep scenarios/sweeps/bounce_map.yaml (bounce_1d_sim over bumper stiffness
   1e3 / 1e4 / 1e5 N/m x damping 0 / 100 / 400 N s/m on the reference plant: the orbit
   truth's restitution of each case, at zero delay).
2. For each (k, c): the delayed bounce's exact restitution vs the delay tau
   (facility.passivity.analysis, the line), and the sampled 1 kHz delayed contact loop
   (facility.passivity.loop: the F/T sample held, N cycles of transport delay, so
   tau = (N + 1/2) ms), uncompensated and with the delay's passivity controller
   (facility.passivity.observer): the points, off vs on.
3. Writes bounce_map.json into --out, the figure to --plot (default docs/bounce_map.png)
   and prints one markdown row per (k, c, N).

With ``--facility`` also the sweep scenarios/sweeps/bounce_map_hil.yaml (bounce_1d_hil: the
client mockup on the second KUKA against a bumper fixed in the lab, KUKA period 1 / 4 / 12
ms x passivity off / on): the facility's points, filled, at the client loop's identified
delay less the one step by which the recorded lab pose is stale (docs/passivity.md, section 7).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SWEEP = REPO / "scenarios" / "sweeps" / "bounce_map.yaml"
SWEEP_HIL = REPO / "scenarios" / "sweeps" / "bounce_map_hil.yaml"
SWEEP_HIL_RESERVE = REPO / "scenarios" / "sweeps" / "bounce_map_hil_reserve.yaml"
H_S = 1e-3
V0_MPS = 0.05  # bounce_1d_sim's approach speed
MASS_KG = 200.0  # bounce_1d_sim's client
DELAY_STEPS = (0, 1, 4, 12, 24, 36, 48)
BW_EDGE = {10.0: "tab:orange", 15.0: "k", 25.0: "tab:cyan"}  # facility points' edge colour by servo bandwidth


def collect(rows: list[dict]) -> list[dict]:
    from facility.passivity import analysis as an
    from facility.passivity.loop import simulate_bounce

    cells = []
    for r in rows:
        k, c = r["client.bumper.stiffness_N_per_m"], r["client.bumper.damping_Ns_per_m"]
        e_truth_run = r.get("energy.restitution")
        e0 = an.undelayed_restitution(MASS_KG, k, c)
        tau_c = an.critical_delay(MASS_KG, k, c)[0] if c > 0 else 0.0
        line_tau = np.linspace(0.0, 0.05, 41)
        line_e = [an.delayed_restitution(MASS_KG, k, c, t) for t in line_tau]
        pts = []
        for n in DELAY_STEPS:
            off = simulate_bounce(MASS_KG, k, c, V0_MPS, H_S, n)
            on = simulate_bounce(MASS_KG, k, c, V0_MPS, H_S, n, compensate=True, in_flight="net")
            ke = lambda e: 0.5 * MASS_KG * V0_MPS ** 2 * (e * e - e0 * e0)  # noqa: E731  vs the truth
            pts.append({"delay_steps": n, "tau_s": (n + 0.5) * H_S,
                        "e_closed_form": an.delayed_restitution(MASS_KG, k, c, (n + 0.5) * H_S),
                        "e_off": off.restitution, "e_on": on.restitution,
                        "energy_created_off_J": ke(off.restitution), "energy_created_on_J": ke(on.restitution),
                        "port_energy_min_off_J": off.port_energy_min_J, "port_energy_min_on_J": on.port_energy_min_J,
                        "peak_force_off_N": off.peak_force_N, "peak_force_on_N": on.peak_force_N})
        cells.append({"k_N_per_m": k, "c_Ns_per_m": c, "status": r["status"], "e_orbit_truth": e_truth_run,
                      "e_closed_form_undelayed": e0, "critical_delay_s": tau_c,
                      "line_tau_s": line_tau.tolist(), "line_e": line_e, "points": pts})
    return cells


def collect_facility(rows: list[dict], cells: list[dict]) -> None:
    """The facility's points into each (k, c) cell: period, delay, servo bandwidth, passivity, result."""
    for c in cells:
        c["facility"] = []
    for r in rows:
        k, c_ = r["client.bumper.stiffness_N_per_m"], r.get("client.bumper.damping_Ns_per_m", 0.0)
        cell = next(c for c in cells if c["k_N_per_m"] == k and c["c_Ns_per_m"] == c_)
        tau = r.get("energy.identified_loop_delay_s")
        cell["facility"].append({"period_cycles": r["facility.kuka_period_cycles"],
                                 "delay_periods": r.get("facility.kuka_delay_periods", 0),
                                 "bandwidth_hz": r.get("facility.kuka_servo.bandwidth_hz", 15.0),
                                 "passivity": bool(r["facility.passivity.delay"]), "status": r["status"],
                                 "reserve": bool(r.get("reserve", False)),
                                 "run_status": r.get("run_status"), "tau_id_s": tau,
                                 "stop": (None if r.get("run_status") != "safety_stop" else
                                          "energy" if "emulation energy" in str(r.get("error", "")) else
                                          str(r.get("error", "")).split(":")[1].strip() if ":" in str(r.get("error", "")) else "other"),
                                 "tau_plot_s": None if tau is None else max(tau - H_S, 0.0),
                                 "e": r.get("energy.restitution"),
                                 "kinetic_energy_out_J": r.get("energy.kinetic_energy_out_J"),
                                 "port_energy_min_J": r.get("energy.port_energy_min_J"),
                                 # the observer's estimate (with the case's orbit truth, facility/truth,
                                 # emulation_energy_J is facility minus truth and the observer's has its own key)
                                 "emulation_energy_J": r.get("energy.observer_emulation_energy_J")
                                 if r.get("truth.energy.difference_J") is not None else r.get("energy.emulation_energy_J"),
                                 "peak_force_N": r.get("energy.peak_force_N"),
                                 "bound_J": r.get("energy.port_energy_bound_J")})



def acceptance(cells: list[dict]) -> dict:
    """Issue 13's acceptance over the facility's map, printed: for each compensated case whose
    uncompensated twin (same k, P, D, servo) finished, the restitution within 3 % of the truth, the
    energy created 10x smaller where the loop created any (> 1 mJ: 0.4 % of the approach's 0.25 J,
    the threshold below which the off run's figure is the lab's own loss or gain, not the delay's)
    and not above the off run's where it created none; for every compensated case that finished,
    E min >= -port_energy_bound_J (docs/passivity.md section 2b); and the unstable off cases."""
    res = {"e_3pct": [0, 0], "10x": [0, 0], "no_more": [0, 0], "bound": [0, 0], "unstable_off_stable_on": [0, 0]}
    fails = []
    for c in cells:
        ke_t = 0.5 * MASS_KG * V0_MPS ** 2 * (c["e_orbit_truth"] or 0.0) ** 2
        fac = c.get("facility", [])
        key = lambda q: (q["period_cycles"], q["delay_periods"], q["bandwidth_hz"])  # noqa: E731
        offs = {key(q): q for q in fac if not q["passivity"]}
        for q in fac:
            if not q["passivity"]:
                continue
            tag = f"k={c['k_N_per_m']:g} P={q['period_cycles']} D={q['delay_periods']} bw={q['bandwidth_hz']:g}{' reserve' if q['reserve'] else ''}"
            ok_on = q["e"] is not None and q["kinetic_energy_out_J"] is not None
            if ok_on and q["port_energy_min_J"] is not None and q["bound_J"] is not None:
                res["bound"][1] += 1
                if q["port_energy_min_J"] >= -q["bound_J"]:
                    res["bound"][0] += 1
                else:
                    fails.append(f"bound: {tag}: E min {q['port_energy_min_J']:.4g} < -{q['bound_J']:.4g} J")
            off = offs.get(key(q))
            if off is None or q["reserve"]:
                continue
            if off["e"] is None:
                if off.get("stop") == "energy":
                    res["unstable_off_stable_on"][1] += 1
                    res["unstable_off_stable_on"][0] += int(ok_on)
                    if not ok_on:
                        fails.append(f"unstable off and on: {tag}: {q.get('stop')}")
                continue
            res["e_3pct"][1] += 1
            if ok_on and abs(q["e"] - c["e_orbit_truth"]) <= 0.03 * c["e_orbit_truth"]:
                res["e_3pct"][0] += 1
            else:
                fails.append(f"e 3 %: {tag}: {q['e']} vs {c['e_orbit_truth']}")
            made_off = off["kinetic_energy_out_J"] - ke_t
            made_on = (q["kinetic_energy_out_J"] - ke_t) if ok_on else float("inf")
            if made_off > 1e-3:
                res["10x"][1] += 1
                if abs(made_on) * 10 < made_off:
                    res["10x"][0] += 1
                else:
                    fails.append(f"10x: {tag}: created off {made_off * 1e3:.4g} mJ, on {made_on * 1e3:.4g} mJ")
            else:
                res["no_more"][1] += 1
                if made_on <= max(made_off, 0.0) + 1e-5:
                    res["no_more"][0] += 1
                else:
                    fails.append(f"no more: {tag}: created off {made_off * 1e3:.4g} mJ, on {made_on * 1e3:.4g} mJ")
    for name, (a, b) in res.items():
        print(f"acceptance {name}: {a} of {b}")
    for f in fails:
        print("  not met:", f)
    return res


def loop_delay_s(q: dict) -> float:
    """The loop delay of a facility case as derived (docs/passivity.md section 5): (D + 1) P, for
    cases without a fitted one (a run stopped before its bounce ended)."""
    return (q["delay_periods"] + 1) * q["period_cycles"] * H_S


def plot(cells: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ks = sorted({c["k_N_per_m"] for c in cells})
    cs = sorted({c["c_Ns_per_m"] for c in cells})
    colors = dict(zip(cs, ("tab:red", "tab:blue", "tab:green", "tab:purple")))
    fig, axes = plt.subplots(1, len(ks), figsize=(6.0 * len(ks), 6.4), sharey=False)
    for ax, k in zip(np.atleast_1d(axes), ks):
        ytop = min(3.0, max(max(c["line_e"]) for c in cells if c["k_N_per_m"] == k) * 1.05)
        seen, stopped = set(), set()
        for cell in (c for c in cells if c["k_N_per_m"] == k):
            col = colors[cell["c_Ns_per_m"]]
            lab = f"c = {cell['c_Ns_per_m']:g} N s/m"
            ax.plot(np.array(cell["line_tau_s"]) * 1e3, cell["line_e"], color=col, lw=1.4, label=lab + ": closed form")
            tau = [p["tau_s"] * 1e3 for p in cell["points"]]
            ax.plot(tau, [p["e_off"] for p in cell["points"]], "o", color=col, mfc="none", ms=6,
                    label="sampled loop, off" if cell["c_Ns_per_m"] == cs[0] else None)
            ax.plot(tau, [p["e_on"] for p in cell["points"]], "x", color=col, ms=7,
                    label="sampled loop, passivity on (in_flight net)" if cell["c_Ns_per_m"] == cs[0] else None)
            for q in cell.get("facility", []):
                bw = q.get("bandwidth_hz", 15.0)
                if q["e"] is None or q["tau_plot_s"] is None:  # stopped by a safety rule: drawn at the top
                    energy = q.get("stop") == "energy"
                    lab = (f"facility {'on + reserve' if q['reserve'] else 'on' if q['passivity'] else 'off'}: stop, "
                           + ("energy rule" if energy else "other rule (table)"))
                    ax.plot([(loop_delay_s(q) - H_S) * 1e3], [ytop * (0.97 if not q["passivity"] else 0.92)],
                            "v" if not q["passivity"] else "^", color="k" if energy else "0.6", mfc="none", ms=7,
                            label=lab if lab not in stopped else None)
                    stopped.add(lab)
                    continue
                key = (q["passivity"], q["reserve"], bw)
                name = "on + reserve" if q["reserve"] else "on" if q["passivity"] else "off"
                ax.plot([q["tau_plot_s"] * 1e3], [q["e"]], "D" if q["reserve"] else "^" if q["passivity"] else "s",
                        color=col, ms=5 if q["reserve"] else 6, mec=BW_EDGE.get(bw, "k"), mew=0.9, alpha=0.8,
                        label=(f"facility {name}, servo {bw:g} Hz" if key not in seen else None))
                seen.add(key)
            if cell["e_orbit_truth"] is not None:
                ax.plot([0.0], [cell["e_orbit_truth"]], "*", color="k", ms=11,
                        label="orbit truth (bounce_1d_sim)" if cell["c_Ns_per_m"] == cs[0] else None)
        ax.axhline(1.0, color="0.6", lw=0.8, ls=":")
        ax.set_title(f"k = {k:.0e} N/m, m = {MASS_KG:g} kg")
        ax.set_xlabel("loop delay tau [ms]")
        ax.set_ylabel("restitution e (exit / entry speed)")
        ax.set_ylim(0.0, ytop)
        ax.grid(alpha=0.3)

    handles, labels = {}, []
    for ax in np.atleast_1d(axes):  # one legend for the three panels, below them
        for h_, l_ in zip(*ax.get_legend_handles_labels()):
            if l_ not in handles:
                handles[l_] = h_
                labels.append(l_)
    fig.suptitle("Delayed bounce: closed form (lines), sampled 1 kHz loop off (o) / on (x), facility off (square) / on, net "
                 "(triangle) / on, reserve (diamond) at tau_id - h, orbit truth (*); open: stopped",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.2, 1, 1))
    fig.legend([handles[l_] for l_ in labels], labels, loc="lower center", ncol=5, fontsize=7, frameon=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/bounce_map", help="sweep folder (default runs/bounce_map)")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    p.add_argument("--plot", default=str(REPO / "docs" / "bounce_map.png"), help="figure path (PNG)")
    p.add_argument("--facility", action="store_true", help="also run bounce_map_hil (the facility's points, 216 cases)")
    args = p.parse_args(argv)

    from facility.sweep.runner import run_sweep
    from facility.sweep.spec import load_sweep

    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    result = run_sweep(load_sweep(SWEEP), out, workers=args.workers)
    sweep_s = time.perf_counter() - t0
    cells = collect(result.rows)
    hil = None
    if args.facility:
        t1 = time.perf_counter()
        hil = run_sweep(load_sweep(SWEEP_HIL), out / "hil", workers=args.workers)
        res = run_sweep(load_sweep(SWEEP_HIL_RESERVE), out / "hil_reserve", workers=args.workers)
        hil_s = time.perf_counter() - t1
        for r in res.rows:  # the in-flight reserve's cases: compensated, marked as such
            r["facility.passivity.delay"] = True
            r["reserve"] = True
        collect_facility(hil.rows + res.rows, cells)
    (out / "bounce_map.json").write_text(json.dumps({"h_s": H_S, "v0_mps": V0_MPS, "mass_kg": MASS_KG,
                                                     "cells": cells}, indent=2) + "\n")
    plot(cells, Path(args.plot))
    print("| k [N/m] | c [N s/m] | e orbit truth | e closed form (tau = 0) | N [cycles] | tau [ms] | "
          "e closed form | e loop off | e loop on | energy created off / on [mJ] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for c in cells:
        for q in c["points"]:
            et = "-" if c["e_orbit_truth"] is None else f"{c['e_orbit_truth']:.6f}"
            print(f"| {c['k_N_per_m']:.0e} | {c['c_Ns_per_m']:g} | {et} | {c['e_closed_form_undelayed']:.6f} | "
                  f"{q['delay_steps']} | {q['tau_s'] * 1e3:.1f} | {q['e_closed_form']:.4f} | {q['e_off']:.4f} | "
                  f"{q['e_on']:.4f} | {q['energy_created_off_J'] * 1e3:.3g} / {q['energy_created_on_J'] * 1e3:.3g} |")
    n = len(result.rows)
    print(f"sweep: {n} cases, {result.ran} run, {result.reused} reused, {sweep_s:.1f} s "
          f"({60.0 * result.ran / sweep_s if result.ran else float('nan'):.1f} cases/min)")
    if hil is not None:
        print("| k [N/m] | c [N s/m] | e orbit truth | period [ms] | delay [periods] | servo [Hz] | passivity | "
              "status | tau_id [ms] | e facility | e closed form at tau_id - h | energy created [mJ] | "
              "port E min [mJ] | peak force [N] |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        from facility.passivity import analysis as an

        for c in cells:
            ke_t = 0.5 * MASS_KG * V0_MPS ** 2 * (c["e_orbit_truth"] or 0.0) ** 2
            for q in sorted(c["facility"], key=lambda q: (q["period_cycles"], q["delay_periods"],
                                                          q["bandwidth_hz"], q["passivity"], q["reserve"])):
                pred = "-" if q["tau_plot_s"] is None else f"{an.delayed_restitution(MASS_KG, c['k_N_per_m'], c['c_Ns_per_m'], q['tau_plot_s']):.4f}"
                e = "-" if q["e"] is None else f"{q['e']:.4f}"
                tau = "-" if q["tau_id_s"] is None else f"{q['tau_id_s'] * 1e3:.2f}"
                if q["kinetic_energy_out_J"] is not None and q["e"] is not None:
                    gen = f"{(q['kinetic_energy_out_J'] - ke_t) * 1e3:.3g}"
                elif q["emulation_energy_J"] is not None:
                    gen = f">{q['emulation_energy_J'] * 1e3:.3g} (observer, at the stop)"
                else:
                    gen = "-"
                pk = "-" if q["peak_force_N"] is None else f"{q['peak_force_N']:.1f}"
                pe = "-" if q["port_energy_min_J"] is None else f"{q['port_energy_min_J'] * 1e3:.3g}"
                if q["passivity"] and q["bound_J"] is not None:
                    pe += f" (bound -{q['bound_J'] * 1e3:.3g})"
                print(f"| {c['k_N_per_m']:.0e} | {c['c_Ns_per_m']:g} | {c['e_orbit_truth']:.6f} | {q['period_cycles']} | "
                      f"{q['delay_periods']} | {q['bandwidth_hz']:g} | {'on+reserve' if q['reserve'] else 'on' if q['passivity'] else 'off'} | "
                      f"{q['run_status'] if q.get('stop') in (None, 'energy') else q['stop']} | {tau} | {e} | {pred} | {gen} | {pe} | {pk} |")
        n_ran = hil.ran + res.ran
        print(f"facility sweeps: {len(hil.rows) + len(res.rows)} cases, {n_ran} run, {hil.reused + res.reused} reused, "
              f"{hil_s:.1f} s ({60.0 * n_ran / hil_s if n_ran else float('nan'):.1f} cases/min)")
    if hil is not None:
        acceptance(cells)
    print(f"wrote {out / 'bounce_map.json'} and {args.plot}")
    # The facility's sweep stops its unstable cases on purpose (the energy rule): only the orbit's
    # sweep, and a facility case that failed other than by a safety stop, fail the script.
    bad = [r for r in (hil.rows + res.rows if hil is not None else []) if r["status"] != "ok" and r.get("run_status") != "safety_stop"]
    return 0 if all(r["status"] == "ok" for r in result.rows) and not bad else 1


if __name__ == "__main__":
    sys.exit(main())
