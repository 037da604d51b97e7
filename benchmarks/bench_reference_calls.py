"""Each Python call of one compiled reference cycle, timed in the cycle's own state.

    python benchmarks/bench_reference_calls.py [--scenario scenarios/paper_sim_jt.yaml] [--cycles 5000]
                                               [--warm 500]

Builds the run's compiled cycle (facility.compiled.reference.ReferenceCycle) and steps it
``--warm`` cycles, then ``--cycles`` more, each one as the loop runs it (the loop's own calls
of facility.compiled.runner: clock.wait, the recorder's row, the cycle_us column) but with
perf_counter_ns between the Python calls of the cycle's step (ReferenceCycle.make_step's body
copied call for call, so the trace is the real one's). Prints each call's median and p90 [us]
with the timer's own cost (two perf_counter_ns back to back) subtracted, their sum, and the
untimed cycle's median measured in the same process before and after (``make_step`` as the
loop calls it). Free-motion runs only (no contact stages: their Python glue runs on contact
cycles only, and bench_cycle.py's stage table covers it).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from facility.build import build  # noqa: E402
from facility.compiled.select import compiled_cycle  # noqa: E402
from facility.compiled.warmup import ensure_warm, uses_contact_stages  # noqa: E402
from facility.rt_loop import AsFastAsPossible  # noqa: E402
from facility.safety.supervisor import Supervisor  # noqa: E402
from facility.scenario import load_scenario  # noqa: E402
from facility.trace import TraceRecorder, trace_columns  # noqa: E402


def _setup(path: str, steps: int):
    scn = load_scenario(path).model_copy(update={"duration_s": steps * 1e-3})
    setup = build(scn)
    plant = setup.plant
    ensure_warm("reference", uses_contact_stages(scn))
    cols = trace_columns(plant.joints == "flexible", plant.extra_channels())
    cyc, why = compiled_cycle("compiled", plant, setup.controller, setup.trajectory, Supervisor(scn.safety, plant, cols))
    if cyc is None:
        raise SystemExit(f"no compiled cycle: {why}")
    if cyc.contact is not None:
        raise SystemExit("a free-motion scenario, please (the contact stages' glue is per contact cycle)")
    rec = TraceRecorder(cols, None, capacity_rows=steps + 1)
    return scn, cyc, rec


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper_sim_jt.yaml"))
    ap.add_argument("--cycles", type=int, default=5000)
    ap.add_argument("--warm", type=int, default=500)
    args = ap.parse_args()
    n = args.warm + args.cycles
    scn, cyc, rec = _setup(args.scenario, 3 * n)
    perf = time.perf_counter_ns
    clock = AsFastAsPossible()
    clock.start()
    cyc.sense()
    step = cyc.make_step()
    c = cyc.cycle_us_column
    dt = scn.dt_s
    k = 0

    def plain(count):  # the loop's body as facility.compiled.runner runs it (no profiling)
        nonlocal k
        out = np.empty(count)
        for i in range(count):
            clock.wait(k)
            t0 = perf()
            row = rec.row()
            code = step(k * dt, row)
            t8 = perf()
            row[c] = (t8 - t0) * 1e-3
            if code >= 0:
                raise SystemExit(f"the run broke rule {code} at cycle {k}")
            out[i] = (t8 - t0) * 1e-3
            k += 1
        return out

    plain(args.warm)
    before = plain(args.cycles)
    names, times = timed_cycles(cyc, rec, clock, args.cycles, k, dt, c)
    k += args.cycles
    after = plain(args.cycles)
    tick = np.median([-(perf() - perf()) for _ in range(10000)]) * 1e-3
    print(f"{scn.name}: {args.cycles} cycles each, after {args.warm} warm-up cycles; timer cost {tick * 1e3:.0f} ns "
          "(subtracted from each call)")
    total = 0.0
    for name, col in zip(names, times.T):
        med = max(float(np.median(col)) - tick, 0.0)
        total += med
        print(f"  {name:<44}{med:7.2f} us  (p90 {np.percentile(col, 90) - tick:6.2f})")
    print(f"  {'sum of the calls':<44}{total:7.2f} us")
    print(f"  untimed cycle (t0..t8 of the loop), median: {np.median(before):.2f} us before, {np.median(after):.2f} us "
          "after the timed cycles")
    return 0


def timed_cycles(cyc, rec, clock, count: int, k0: int, dt: float, c: int):
    """``count`` cycles with each Python call of ReferenceCycle.make_step's step timed apart."""
    from facility.compiled import reference_pass as RP

    perf = time.perf_counter_ns
    pm, pd, fid = cyc.fm.model, cyc.fm.data, cyc.fm.ee_frame_id
    q_pin, v_pin, zeros_nv = cyc.q_pin, cyc.v_pin, cyc._zeros_nv
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    by_address = hasattr(cyc, "fx_addr")  # the pass that reads Pinocchio's data in place (no placement/Jacobian)
    names = ["loop: clock.wait", "loop: recorder.row()", "pin.computeAllTerms"]
    if cyc.fl:
        names += ["pin.forwardKinematics (FL)", "pin.getFrameClassicalAcceleration.vector (FL)"]
    if not by_address:
        names += ["pin.updateFramePlacement(...).homogeneous", "pin.getFrameJacobian"]
        names += ["reference_pass.free_pass (10 arguments)"]
    else:
        if cyc.fl:
            names.insert(3, "pin.updateFramePlacement (FL: J' v reads oMf)")
        names += ["reference_pass.free_pass (4 arguments)"]
    names += ["loop: row[cycle_us] + checks"]
    out = np.zeros((count, len(names)))
    ws, ix, fx, M_pin, nle, zeros6 = cyc.w.ws, cyc.w.ix, cyc.fx, cyc.M_pin, cyc.nle, cyc._zeros6
    for i in range(count):
        k = k0 + i
        t = [perf()]
        clock.wait(k)
        t.append(perf())
        row = rec.row()
        t.append(perf())
        pin.computeAllTerms(pm, pd, q_pin, v_pin)
        t.append(perf())
        if by_address:
            drift = zeros6
            if cyc.fl:
                pin.updateFramePlacement(pm, pd, fid)
                t.append(perf())
                pin.forwardKinematics(pm, pd, q_pin, v_pin, zeros_nv)
                t.append(perf())
                drift = pin.getFrameClassicalAcceleration(pm, pd, fid, lwa).vector
                t.append(perf())
            code = RP.free_pass(cyc.fx_addr, drift, row, k * dt)
            t.append(perf())
        else:
            H = pin.updateFramePlacement(pm, pd, fid).homogeneous
            t.append(perf())
            J = pin.getFrameJacobian(pm, pd, fid, lwa)
            t.append(perf())
            drift = zeros6
            if cyc.fl:
                pin.forwardKinematics(pm, pd, q_pin, v_pin, zeros_nv)
                t.append(perf())
                drift = pin.getFrameClassicalAcceleration(pm, pd, fid, lwa).vector
                t.append(perf())
            code = RP.free_pass(ws, ix, fx, M_pin, nle, J, H, drift, row, k * dt)
            t.append(perf())
        row[c] = (t[-1] - t[1]) * 1e-3
        refused = getattr(cyc, "refused", None)
        if code >= 0 or refused is not None:
            raise SystemExit(f"the run broke rule {code} at cycle {k}")
        t.append(perf())
        out[i] = np.diff(t) * 1e-3
    if cyc.fl and not by_address:  # the FL calls were timed after the placement and the Jacobian
        order = [0, 1, 2, 5, 6, 3, 4, 7, 8]
        out = out[:, order]
    return names, out


if __name__ == "__main__":
    sys.exit(main())
