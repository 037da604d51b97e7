"""Where the facility's compiled free-motion cycle goes: each call of one cycle, timed in isolation.

Runs a free-motion facility scenario (default paper_hil_jt) on the compiled cycle for ``--warm-s``
simulated seconds (into the move), then times, in the state the cycle has reached, each piece of
``FacilityCycle.make_step``'s step: the Pinocchio calls with the cycle's own arguments, the compiled
kernels (the workspace, the integer table and MjData restored after each block, so every block starts
from the same state), the whole step, and the runner's own per-cycle work (run_compiled_loop around a
step that does nothing). Blocks of ``--block`` calls, the pieces interleaved block by block (a load
spike hits all of them alike), each call timed on its own, median over the calls [us] (robust to the
preemptions of a shared machine; the runner's line is a block's mean, so it is not).

    python benchmarks/bench_facility_pieces.py [--scenario paper_hil_jt] [--blocks 40] [--block 200]

"glue" is the whole step minus the sum of its pieces: the closure's own Python and the cooler caches of
a cycle that runs every piece once instead of one piece many times.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _setup(name: str, warm_s: float):
    from facility.build import build
    from facility.compiled import run_compiled_loop
    from facility.compiled.select import compiled_cycle
    from facility.rt_loop.clock import AsFastAsPossible
    from facility.safety.supervisor import Supervisor
    from facility.scenario import load_scenario
    from facility.trace import TraceRecorder, trace_columns

    scn = load_scenario(ROOT / "scenarios" / f"{name}.yaml", {"duration_s": warm_s + 1.0})
    setup = build(scn)
    plant = setup.plant
    cols = trace_columns(plant.joints == "flexible", plant.extra_channels())
    sv = Supervisor(scn.safety, plant, cols)
    cyc, why = compiled_cycle("compiled", plant, setup.controller, setup.trajectory, sv)
    if cyc is None:
        raise SystemExit(f"error: {name} has no compiled facility cycle: {why}")
    steps = int(round(warm_s / scn.dt_s))
    rec = TraceRecorder(cols, None, capacity_rows=steps + 10)
    res = run_compiled_loop(cyc, steps, scn.dt_s, rec, AsFastAsPossible())
    if res.status != "ok":
        raise SystemExit(f"error: the warm-up run ended {res.status}")
    return scn, cyc, cols, steps


class _Snapshot:
    """The cycle's workspace, integer table and MjData state, to restore after each block."""

    def __init__(self, cyc) -> None:
        self.cyc, d = cyc, cyc.plant.data
        self.arrays = [cyc.w.ws, cyc.fx, cyc.w.ix, d.qpos, d.qvel, d.act, d.ctrl, d.qacc_warmstart,
                       d.qfrc_applied]
        if cyc.friction is not None:
            self.arrays += [v for v in cyc.friction._f.values() if isinstance(v, np.ndarray)]
        self.saved = [a.copy() for a in self.arrays]
        self.time, self.k = d.time, cyc._k

    def restore(self) -> None:
        import mujoco

        for a, s in zip(self.arrays, self.saved):
            a[...] = s
        d = self.cyc.plant.data
        d.time = self.time
        self.cyc._k = self.k
        mujoco.mj_forward(self.cyc.plant.model, d)


def pieces(cyc, t_s: float, row: np.ndarray) -> dict:
    """Each call of one free-motion cycle with the arguments the step passes (facility.compiled.facility),
    and the Pinocchio calls the cycle made before law_into read Pinocchio's Data ("(replaced)")."""
    from facility.compiled import facility_kernels as FK
    from facility.compiled import kernels as K

    plant, w, fx = cyc.plant, cyc.w, cyc.fx
    ws, ix, blk = w.ws, w.ix, w.block
    fm = cyc.fm
    pm, pd, fid = fm.model, fm.data, fm.ee_frame_id
    im, idata, iq = plant.integrator.model, plant.integrator.data, blk(FK.F_IQPIN)
    com0 = idata.com[0]
    q = blk(K.B_Q)
    q_pin, v_pin = cyc.q_pin, cyc.v_pin
    sv = cyc.supervisor
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    gm, gd, gmot, gbase = plant.gravity.model, plant.gravity.data, plant.gravity._gravity, blk(FK.F_GBASE)
    A = pin.computeCentroidalMap(im, idata, iq)
    pin.computeAllTerms(pm, pd, q_pin, v_pin)
    zeros = np.zeros(pm.nv)
    k = cyc._k
    return {
        "pin computeCentroidalMap": lambda: pin.computeCentroidalMap(im, idata, iq),
        "pin computeGeneralizedGravity": lambda: pin.computeGeneralizedGravity(gm, gd, q),
        "pin computeAllTerms": lambda: pin.computeAllTerms(pm, pd, q_pin, v_pin),
        "base_into": lambda: FK.base_into(ws, ix, fx, A, com0, True),
        "law_into": lambda: FK.law_into(ws, ix, fx, cyc.traj, t_s, cyc.fl, False),
        "kuka_ik_into (1 cycle in period)": lambda: FK.kuka_ik_into(ws, ix, fx),
        "lab_finish_into": lambda: FK.lab_finish_into(ws, ix, fx, row, sv.warn, sv.warn_mask, t_s, k),
        # no longer in the cycle (law_into reads Pinocchio's Data; lab_sense_into writes the gravity Motion)
        "(replaced) pin gravity Motion setter": lambda: setattr(gmot, "linear", gbase),
        "(replaced) pin updateFramePlacement.homogeneous": lambda: pin.updateFramePlacement(pm, pd, fid).homogeneous,
        "(replaced) pin getFrameJacobian": lambda: pin.getFrameJacobian(pm, pd, fid, lwa),
        "(replaced) pin forwardKinematics (FL)": lambda: pin.forwardKinematics(pm, pd, q_pin, v_pin, zeros),
        "(replaced) pin getFrameClassicalAcceleration (FL)":
            lambda: pin.getFrameClassicalAcceleration(pm, pd, fid, lwa).vector,
    }


def _time_block(fn, n: int) -> np.ndarray:
    """Each of ``n`` calls timed on its own [us] (a median over calls is robust to the preemptions a
    block's mean takes in on a shared machine)."""
    perf = time.perf_counter_ns
    out = np.empty(n)
    for i in range(n):
        t0 = perf()
        fn()
        out[i] = perf() - t0
    return out / 1e3


def runner_overhead_us(cols, n: int) -> np.ndarray:
    """run_compiled_loop's own per-cycle work (clock, row, the checks, the flush counter) around a no-op step."""
    from facility.compiled import run_compiled_loop
    from facility.rt_loop.clock import AsFastAsPossible
    from facility.trace import TraceRecorder

    fake = SimpleNamespace(plant=SimpleNamespace(joints="flexible"), controller=None, supervisor=None,
                           stages=("a", "b", "c"), n_extra=len(cols) - 55 - 14 - 1, refused=None,
                           sense=lambda: None, sync=lambda code=None: None, make_step=lambda marks: lambda t, r: -1,
                           last_tau=np.zeros(7), trajectory=None, path="compiled")
    rec = TraceRecorder(cols, None, capacity_rows=n)
    res = run_compiled_loop(fake, n, 1e-3, rec, AsFastAsPossible())
    return np.full(1, res.wall_s / n * 1e6)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="paper_hil_jt")
    ap.add_argument("--warm-s", type=float, default=1.5, help="simulated seconds run before timing (into the move)")
    ap.add_argument("--blocks", type=int, default=40)
    ap.add_argument("--block", type=int, default=200, help="calls per block")
    args = ap.parse_args()
    scn, cyc, cols, steps = _setup(args.scenario, args.warm_s)
    row = np.zeros(len(cols))
    t_s = steps * scn.dt_s
    snap = _Snapshot(cyc)
    calls = pieces(cyc, t_s, row)
    if not cyc.fl:
        calls = {k: v for k, v in calls.items() if "(FL)" not in k}
    step = cyc.make_step()

    def whole():
        step(t_s, row)

    calls["whole step()"] = whole
    calls["(the timer and a lambda: included above)"] = lambda: None
    times = {k: [] for k in calls}
    times["runner per cycle (no-op step; block mean)"] = []
    for _ in range(args.blocks):
        for name, fn in calls.items():
            times[name].append(_time_block(fn, args.block))
            snap.restore()
        times["runner per cycle (no-op step; block mean)"].append(runner_overhead_us(cols, args.block))
    times = {k: np.concatenate(v) for k, v in times.items()}
    med = {k: float(np.median(v)) for k, v in times.items()}
    period = cyc.plant.kuka.cmd.period
    print(f"{args.scenario}: compiled facility cycle at t = {t_s:g} s, {args.blocks} blocks x {args.block} calls, "
          "interleaved; median over the calls [us]")
    for k, v in med.items():
        lo, hi = np.percentile(times[k], [10, 90])
        print(f"  {k:<50}{v:8.2f}   (p10-p90 {lo:.2f}-{hi:.2f})")
    per_cycle = [k for k in calls if k != "whole step()" and not k.startswith("(")]
    total = sum(med[k] / (period if k.startswith("kuka_ik_into") else 1) for k in per_cycle)
    print(f"  {'sum of the cycle pieces (IK / period)':<50}{total:8.2f}")
    print(f"  {'glue (whole step - sum)':<50}{med['whole step()'] - total:8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
