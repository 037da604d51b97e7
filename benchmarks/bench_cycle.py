"""Per-stage cost of the 1 ms cycle, against the floor of the library calls it cannot avoid.

Runs the scenarios (default: the paper pair paper_hil_jt, paper_sim_jt and the contact
pair contact_push_hil, contact_push_sim where they exist) unpaced with stage profiling,
recording on and the viewer in the chosen mode, and prints per stage the median and
p99 [us], the total, the real-time factor, and, measured in the same process, the floor:
mj_step of the plant's scene plus the Pinocchio calls the cycle needs (controller terms,
base integrator's centroidal map, facility gravity term), each timed bare in a tight loop
(5000 calls of one function in a row, after each run), and a second floor of the same calls
made once each per iteration in the cycle's order, as a cycle makes them (``floor_sequence_us``:
each call with the caches the others leave; blocks before and after every run, so the floor
samples the same load as the runs between them). Both ratios are printed.

The runs are interleaved (one run of each scenario, then the next round), so the
contact / free-motion ratio of each plant (contact_push_hil / paper_hil_jt,
contact_push_sim / paper_sim_jt: issue 12 asks <= 1.6 on the facility) compares cycles
measured under the same load; it is printed per round and as the ratio of the medians.

    python benchmarks/bench_cycle.py [--seconds 10] [--viewer save|none] [--repeat 3] [--scenarios a,b,...]
                                     [--cycle both|readable|auto|compiled]

``--cycle both`` (default) runs each scenario on the readable stages and on the cycle
``auto`` picks (facility.compiled: the compiled one where the run has a compiled form),
interleaved run by run in this one process, and prints which path ran.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from facility.rt_loop.loop import STAGES  # noqa: E402
from facility.run import run_scenario  # noqa: E402
from facility.scenario import load_scenario  # noqa: E402


DEFAULT_SCENARIOS = ("paper_hil_jt", "paper_sim_jt", "contact_push_hil", "contact_push_sim")
CONTACT_PAIRS = (("contact_push_hil", "paper_hil_jt"), ("contact_push_sim", "paper_sim_jt"),
                 ("hil_jt_tool_push", "paper_hil_jt"))  # the last: the wrist F/T sensing alone, with --scenarios


def _path(name: str) -> Path:
    return ROOT / "scenarios" / f"{name}.yaml"


def _median_cycle(run: dict) -> float:
    """Median over the run's cycles of the summed stage times [us]."""
    return float(np.median(run["stages"].sum(axis=1)))


def _bare(fn, n: int = 5000) -> np.ndarray:
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter_ns()
        fn()
        out[i] = time.perf_counter_ns() - t0
    return out / 1e3


def floor_us(plant, controller_model) -> dict[str, float]:
    """Median cost [us] of each unavoidable library call, measured bare."""
    m, d = plant.model, plant.data
    d_copy = mujoco.MjData(m)
    d_copy.qpos[:] = d.qpos
    d_copy.qvel[:] = d.qvel
    calls = {"mj_step": lambda: mujoco.mj_step(m, d_copy)}
    pm, pd = controller_model.model, controller_model.data
    q, v = controller_model.q.copy(), controller_model.v.copy()
    fid = controller_model.ee_frame_id
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def controller_terms():
        pin.computeAllTerms(pm, pd, q, v)
        pin.updateFramePlacement(pm, pd, fid)
        pin.getFrameJacobian(pm, pd, fid, lwa)

    calls["pinocchio_controller_terms"] = controller_terms
    if plant.name == "facility":
        im, idata = plant.integrator.model, plant.integrator.data
        calls["pinocchio_centroidal_map"] = lambda: pin.computeCentroidalMap(im, idata, q)
        gm, gd = plant.gravity.model, plant.gravity.data
        qa = q[7:].copy()
        calls["pinocchio_gravity"] = lambda: pin.computeGeneralizedGravity(gm, gd, qa)
    return {name: float(np.median(_bare(fn))) for name, fn in calls.items()}


def floor_sequence_us(plant, controller_model, iterations: int = 400) -> dict[str, float]:
    """The same library calls as ``floor_us``, made once each per iteration in the cycle's order (the
    centroidal map, the gravity term, the controller's terms, mj_step), as a cycle makes them: each call
    then runs with the caches and branch history the other calls leave, not hot from calling itself
    5000 times in a row. mj_step restarts from the same state every iteration (untimed), so the lab does
    not fall with zero torques. Median per call over the iterations [us]."""
    m, d = plant.model, plant.data
    d_copy = mujoco.MjData(m)
    qpos0, qvel0, ctrl0 = d.qpos.copy(), d.qvel.copy(), d.ctrl.copy()
    pm, pd = controller_model.model, controller_model.data
    q, v = controller_model.q.copy(), controller_model.v.copy()
    fid = controller_model.ee_frame_id
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    facility = plant.name == "facility"
    if facility:
        im, idata = plant.integrator.model, plant.integrator.data
        gm, gd = plant.gravity.model, plant.gravity.data
        qa = q[7:].copy()
    names = (["pinocchio_centroidal_map", "pinocchio_gravity"] if facility else []) + \
        ["pinocchio_controller_terms", "mj_step"]
    out = np.empty((iterations, len(names)))
    perf = time.perf_counter_ns
    for i in range(iterations):
        d_copy.qpos[:], d_copy.qvel[:], d_copy.ctrl[:] = qpos0, qvel0, ctrl0
        c = 0
        if facility:
            t0 = perf()
            pin.computeCentroidalMap(im, idata, q)
            t1 = perf()
            pin.computeGeneralizedGravity(gm, gd, qa)
            t2 = perf()
            out[i, 0], out[i, 1] = t1 - t0, t2 - t1
            c = 2
        t0 = perf()
        pin.computeAllTerms(pm, pd, q, v)
        pin.updateFramePlacement(pm, pd, fid)
        pin.getFrameJacobian(pm, pd, fid, lwa)
        t1 = perf()
        mujoco.mj_step(m, d_copy)
        t2 = perf()
        out[i, c], out[i, c + 1] = t1 - t0, t2 - t1
    return {name: float(np.median(out[:, j])) / 1e3 for j, name in enumerate(names)}


def bench(path: Path, seconds: float, viewer: str, cycle: str = "auto", blocks: int = 3) -> dict:
    from facility.build import build

    scn = load_scenario(path).model_copy(update={"duration_s": seconds})
    setup = build(scn)
    setup.controller(setup.plant.base_state(setup.plant.sense(), 0.0), setup.trajectory(0.0))
    seq = [floor_sequence_us(setup.plant, setup.model) for _ in range(blocks)]  # before the run, and after
    with tempfile.TemporaryDirectory() as tmp:
        kwargs = {"viewer_mode": viewer} if viewer != "none" else {}
        summary = run_scenario(scn, Path(tmp), profile=True, handle_sigint=False, cycle=cycle, **kwargs)
        from facility.trace import read_trace

        trace, _ = read_trace(Path(tmp))
        in_contact = trace["in_contact"] > 0.5 if "in_contact" in trace else None
    st = summary["_stage_ns"] / 1e3
    period = scn.facility.kuka_period_cycles if scn.plant == "facility" else None
    floor = floor_us(setup.plant, setup.model)
    seq += [floor_sequence_us(setup.plant, setup.model) for _ in range(blocks)]
    return {"summary": summary, "stages": st, "floor": floor, "floor_seq": seq, "in_contact": in_contact,
            "kuka_period": period}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--viewer", default="save", choices=["save", "none"])
    ap.add_argument("--repeat", type=int, default=3, help="runs per scenario (median of medians)")
    ap.add_argument("--scenarios", default=None,
                    help="comma-separated scenario names of scenarios/ (default: " + ",".join(DEFAULT_SCENARIOS)
                    + ", those that exist)")
    ap.add_argument("--cycle", default="both", choices=["both", "readable", "auto", "compiled"],
                    help="which 1 ms cycle (facility.compiled); both: readable and auto, interleaved")
    args = ap.parse_args()
    names = args.scenarios.split(",") if args.scenarios else [n for n in DEFAULT_SCENARIOS if _path(n).is_file()]
    missing = [n for n in names if not _path(n).is_file()]
    if missing:
        print(f"error: no scenario {', '.join(missing)} in {ROOT / 'scenarios'}", file=sys.stderr)
        return 2
    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, mujoco {mujoco.__version__}, pin {pin.__version__}")
    print(f"each run: {args.seconds:g} s simulated at 1 kHz, recording on, viewer {args.viewer}; "
          f"{args.repeat} runs per scenario and cycle, interleaved\n")
    cycles = ("readable", "auto") if args.cycle == "both" else (args.cycle,)
    runs: dict[tuple[str, str], list[dict]] = {(n, c): [] for n in names for c in cycles}
    for _ in range(args.repeat):  # one run of each (scenario, cycle), then again: all see the same load
        for name in names:
            for c in cycles:
                runs[(name, c)].append(bench(_path(name), args.seconds, args.viewer, c))
    for name in names:
        for c in cycles:
            paths = [r["summary"].get("cycle", {"path": "readable"})["path"] for r in runs[(name, c)]]
            for p in dict.fromkeys(paths):  # a cold cache: auto's first runs readable, the later compiled
                if len(set(paths)) > 1:
                    print(f"  ({name} --cycle {c}: {paths.count(p)} of {len(paths)} runs took the {p} cycle)")
                _report(name, c, [r for r, q in zip(runs[(name, c)], paths) if q == p], args.seconds)
        if len(cycles) == 2:
            a, b = (float(np.median([_median_cycle(r) for r in runs[(name, c)]])) for c in cycles)
            path = runs[(name, "auto")][0]["summary"].get("cycle", {"path": "readable"})["path"]
            note = "" if path == "compiled" else " (auto took the readable stages too: the spread is run-to-run noise)"
            print(f"  {name}: readable / {path} cycle: {a / b:.2f}x (medians, interleaved){note}\n")
    ratio_cycle = cycles[-1]  # the cycle a user's run takes (auto), or the one asked for
    for contact, free in CONTACT_PAIRS:
        if contact in names and free in names:
            c = [_median_cycle(r) for r in runs[(contact, ratio_cycle)]]
            f = [_median_cycle(r) for r in runs[(free, ratio_cycle)]]
            rounds = "  ".join(f"{x / y:.2f}" for x, y in zip(c, f))
            print(f"== {contact} / {free} (--cycle {ratio_cycle}): {np.median(c) / np.median(f):.2f} "
                  f"(medians {np.median(c):.1f} / {np.median(f):.1f} us; per round {rounds})")
    return 0


def _report(name: str, cycle: str, runs: list, seconds: float) -> None:
    """Print one scenario's stage table on one cycle (the runs of one --cycle choice)."""
    stages = np.concatenate([r["stages"] for r in runs])
    totals = [_median_cycle(r) for r in runs]
    rtfs = [r["summary"]["timing"]["real_time_factor"] for r in runs]
    floor = {k: float(np.median([r["floor"][k] for r in runs])) for k in runs[0]["floor"]}
    floor_total = sum(floor.values())
    total = float(np.median(totals))
    info = runs[0]["summary"].get("cycle", {"path": "readable"})
    why = f"; readable because {info['why_readable']}" if cycle == "auto" and info.get("why_readable") else ""
    print(f"== {name} ({runs[0]['summary']['plant']} plant, {runs[0]['summary']['joints']} joints), "
          f"--cycle {cycle}: {info['path']} cycle ran{why}")
    print(f"  {'stage':<22}{'p50 us':>9}{'p99 us':>9}")
    for i, stage in enumerate(runs[0]["summary"].get("_stage_names", STAGES)):
        col = stages[:, i]
        print(f"  {stage:<22}{np.percentile(col, 50):9.1f}{np.percentile(col, 99):9.1f}")
    print(f"  {'total (median of runs)':<22}{total:9.1f}{np.percentile(stages.sum(axis=1), 99):9.1f}"
          f"   spread of run medians {min(totals):.1f}-{max(totals):.1f} us")
    print(f"  real-time factor        {np.median(rtfs):.1f} (runs {min(rtfs):.1f}-{max(rtfs):.1f}; "
          "includes start-up-free loop only)")
    cyc = stages.sum(axis=1)
    print(f"  cycle mean              {cyc.mean():.1f} us (median {np.median(cyc):.1f})")
    period = runs[0].get("kuka_period")
    if period and period > 1:  # the KUKA's send cycles (its IK) against the others, over every run's cycles
        send = np.concatenate([r["stages"].sum(axis=1)[::period] for r in runs])
        other = np.concatenate([np.delete(r["stages"].sum(axis=1), np.s_[::period]) for r in runs])
        print(f"  KUKA send cycles (1 in {period}, the IK)  median {np.median(send):.1f} us, mean {send.mean():.1f}; "
              f"other cycles median {np.median(other):.1f}, mean {other.mean():.1f}")
    if runs[0]["in_contact"] is not None:
        touch = np.concatenate([r["stages"].sum(axis=1)[r["in_contact"][:len(r["stages"])]] for r in runs])
        if len(touch):
            print(f"  cycles in contact       p50 {np.percentile(touch, 50):.1f} us, p99 {np.percentile(touch, 99):.1f} us "
                  f"({len(touch)} cycles of {len(stages)})")
        else:
            print(f"  cycles in contact       none in {seconds:g} s (in_contact: MuJoCo contacts of the probe only)")
    print("  floor (bare library calls, each 5000 times in a row, after each run; medians):")
    for k, v in floor.items():
        print(f"    {k:<30}{v:7.1f} us")
    print(f"    {'floor total':<30}{floor_total:7.1f} us   (runs {min(sum(r['floor'].values()) for r in runs):.1f}-"
          f"{max(sum(r['floor'].values()) for r in runs):.1f})")
    print(f"  cycle / floor             {total / floor_total:.2f}x")
    blocks = [b for r in runs for b in r["floor_seq"]]
    seq = {k: float(np.median([b[k] for b in blocks])) for k in blocks[0]}
    seq_total = sum(seq.values())
    sums = [sum(b.values()) for b in blocks]
    print(f"  floor once per cycle (the same calls in sequence, {len(blocks)} blocks before and after the runs; "
          "medians):")
    for k, v in seq.items():
        print(f"    {k:<30}{v:7.1f} us")
    print(f"    {'floor total':<30}{seq_total:7.1f} us   (blocks {min(sums):.1f}-{max(sums):.1f})")
    print(f"  cycle / floor once per cycle {total / seq_total:.2f}x\n")


if __name__ == "__main__":
    sys.exit(main())
