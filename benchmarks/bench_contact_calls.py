"""Where the compiled facility cycle's time goes on a contact scenario: each Python call, timed.

Runs one scenario on the compiled facility cycle (facility.compiled.facility, ``--cycle
compiled``: compiled in the foreground if numba's cache lacks it) with every Python-level call
the cycle makes wrapped in a perf_counter_ns timer: the cycle's own stages (the Pinocchio
calls, the compiled passes) and the contact side's (facility.compiled.facility_contact: its
readable stages, the kernels they call, the client KUKA's IK and flange target). Prints, for the
KUKA's send cycles (every ``kuka_period_cycles``-th: both KUKAs' IK) and for the other cycles
separately, the median time of each call per cycle [us] and how many cycles made it.

The timings nest (a contact stage's figure includes the kernels it calls, shown indented under
it), and each wrapper adds its own cost (about 0.2-0.4 us a call on this kind of machine: the
unwrapped cycle's median is printed beside, from a second run of the same scenario in this process).

    python benchmarks/bench_contact_calls.py [--scenario contact_push_hil] [--seconds 3]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from facility.run import run_scenario  # noqa: E402
from facility.scenario import load_scenario  # noqa: E402

_perf = time.perf_counter_ns


class _Timers:
    """Per-cycle accumulated ns of each wrapped call (the cycle index is the FacilityCycle's ``_k``)."""

    def __init__(self, cycle, steps: int) -> None:
        self.cycle, self.steps = cycle, steps
        self.ns: dict[str, np.ndarray] = {}
        self.depth: dict[str, int] = {}
        self.order: list[str] = []

    def wrap(self, obj, attr: str, name: str, depth: int = 0) -> None:
        fn = getattr(obj, attr)
        acc = self.ns.setdefault(name, np.zeros(self.steps + 2, dtype=np.int64))
        self.depth[name] = depth
        self.order.append(name)
        cyc = self.cycle

        def timed(*args, **kwargs):
            t0 = _perf()
            out = fn(*args, **kwargs)
            acc[cyc._k] += _perf() - t0
            return out

        setattr(obj, attr, timed)


def _instrument(cycle, steps: int, patches: list) -> _Timers:
    """Wrap the cycle's Python calls (before make_step takes them); ``patches`` records what to undo."""
    import pinocchio as pin

    from facility.compiled import facility_contact_kernels as CK
    from facility.compiled import facility_kernels as FK

    t = _Timers(cycle, steps)

    def wrap(obj, attr, name, depth=0):
        patches.append((obj, attr, attr in vars(obj), getattr(obj, attr)))
        t.wrap(obj, attr, name, depth)

    side, plant = cycle.side, cycle.plant
    wrap(pin, "computeGeneralizedGravity", "pin.computeGeneralizedGravity")
    wrap(side, "base_state", "side.base_state")
    wrap(pin, "computeCentroidalMap", "pin.computeCentroidalMap", 1)
    wrap(pin, "updateFramePlacement", "pin.updateFramePlacement (the tool lever's, and the controller's)", 1)
    wrap(CK, "base_contact_into", "CK.base_contact_into", 1)
    wrap(FK, "base_into", "FK.base_into (sample 0, events)", 1)
    wrap(pin, "computeAllTerms", "pin.computeAllTerms")
    wrap(pin, "getFrameJacobian", "pin.getFrameJacobian")
    if cycle.ref_sample is not None:
        wrap(cycle, "ref_sample", "trajectory.sample (Python reference)")
    wrap(FK, "law_into", "FK.law_into")
    wrap(FK, "kuka_ik_into", "FK.kuka_ik_into (servicer IK)")
    wrap(side, "command_record", "side.command_record")
    wrap(CK, "contact_command_record_into", "CK.contact_command_record_into (client KUKA, IK)", 1)
    wrap(FK, "lab_finish_into", "FK.lab_finish_into")
    wrap(side, "step_sense", "side.step_sense")
    wrap(CK, "contact_step_sense_into", "CK.contact_step_sense_into (mj_step)", 1)
    return t


def _run(scn, timed: bool):
    from facility.compiled.facility import FacilityCycle

    holder: dict = {}
    original = FacilityCycle.make_step
    patches: list = []
    steps = int(round(scn.duration_s / scn.dt_s))

    def make_step(self, marks=None):
        if timed:
            holder["t"] = _instrument(self, steps, patches)
        holder["cycle"] = self
        return original(self, marks)

    FacilityCycle.make_step = make_step
    try:
        with tempfile.TemporaryDirectory() as tmp:
            summary = run_scenario(scn, Path(tmp), profile=True, handle_sigint=False, cycle="compiled")
    finally:
        FacilityCycle.make_step = original
        for obj, attr, own, old in reversed(patches):  # a module's function or an instance's own attribute back;
            if own:  # a bound method that came from the class: the instance's wrapper removed
                setattr(obj, attr, old)
            else:
                delattr(obj, attr)
    if summary.get("cycle", {}).get("path") != "compiled":
        raise SystemExit(f"error: the run took the {summary.get('cycle')} cycle, not the compiled one")
    return summary, holder


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="contact_push_hil", help="a facility scenario of scenarios/")
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds")
    args = ap.parse_args()
    path = ROOT / "scenarios" / f"{args.scenario}.yaml"
    if not path.is_file():
        print(f"error: no scenario {path}", file=sys.stderr)
        return 2
    scn = load_scenario(path).model_copy(update={"duration_s": args.seconds})
    if scn.plant != "facility":
        print(f"error: {path}: plant: {scn.plant}: this bench times the facility cycle", file=sys.stderr)
        return 2
    period = scn.facility.kuka_period_cycles
    plain, _ = _run(scn, False)
    summary, holder = _run(scn, True)
    plain2, _ = _run(scn, False)
    t: _Timers = holder["t"]
    cyc_plain = np.concatenate([s["_stage_ns"].sum(axis=1) for s in (plain, plain2)]) / 1e3
    cyc_timed = summary["_stage_ns"].sum(axis=1) / 1e3
    n = len(cyc_timed)
    send = np.arange(n) % period == 0
    print(f"{args.scenario}: {n} cycles, compiled facility cycle, KUKA period {period} "
          f"(send cycles: k % {period} == 0)")
    print(f"cycle median [us]: unwrapped {np.median(cyc_plain[np.arange(len(cyc_plain)) % n % period == 0]):.1f} "
          f"send / {np.median(cyc_plain[np.arange(len(cyc_plain)) % n % period != 0]):.1f} other "
          f"(two runs); wrapped {np.median(cyc_timed[send]):.1f} send / {np.median(cyc_timed[~send]):.1f} other")
    print(f"{'call (indented: inside the one above)':<58}{'send us':>9}{'other us':>9}  cycles with it")
    for name in t.order:
        a = t.ns[name][:n] / 1e3
        cells = []
        for sel in (send, ~send):
            x = a[sel]
            x = x[x > 0]
            cells.append(f"{np.median(x):9.2f}" if len(x) else f"{'-':>9}")
        print(f"{'  ' * t.depth[name] + name:<58}{cells[0]}{cells[1]}  {int((a > 0).sum())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
