"""Paced mode: run paper_hil_jt against the wall clock at 1 kHz and report period errors.

    python benchmarks/bench_paced.py [--seconds 60] [--scenario FILE] [--pacing spin,sleep-spin]
                                     [--cycle readable|auto|compiled] [--meter] [--cpu N] [--nice N]
                                     [--mlock] [--fifo PRIO] [--gc-freeze]

Prints the lateness of each cycle's start against its absolute deadline (p50, p99,
p99.9, max), the slack left before each deadline, the overrun count, and which of the
real-time settings were requested and granted, for each pacing strategy (spin,
sleep-spin; see facility/rt_loop/clock.py). Run it on an idle
machine: other load shows up directly in the figures.

Late cycles and stall events: the clock schedules on absolute deadlines, so after one stall
of S ms the loop runs back to back to catch up and about S cycles start more than 500 us late.
A stall event is a run of consecutive late cycles; each is printed with the cycle that
stalled (its compute, or its start's lateness), what the kernel counted for this thread over
that cycle (involuntary context switches: another task had the CPU; voluntary ones and major
faults: we blocked; minor faults: page faults of ours) and, with ``--meter``, whether a
hiccup meter saw a gap at the same wall time. The meter is a separate process spinning in
compiled code on clock_gettime(CLOCK_MONOTONIC), perf_counter_ns's clock, recording gaps over
200 us: a gap it sees too is the machine's (the VM or the OS took both); a stall with no
context switch and no fault that the meter did not see is invisible to this guest (the
hypervisor descheduled our vCPU alone: the steal time of /proc/stat, printed per run). The
loop itself runs with the collector disabled (facility.compiled.runner, rt_loop.loop): the
collections counted over the run are printed too.

``--cpu``, ``--nice``, ``--mlock``, ``--fifo`` and ``--gc-freeze`` set the loop process's CPU affinity, nice
value, memory lock, scheduling class and collector freeze before the loop (each reported as granted or
refused, none required), to measure what each does against preemption on a shared machine.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from facility.build import build  # noqa: E402
from facility.kernels import warm_up  # noqa: E402
from facility.rt_loop import PacedClock, run_loop  # noqa: E402
from facility.scenario import load_scenario  # noqa: E402
from facility.trace import TraceRecorder, trace_columns  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "paper_hil_jt.yaml"))
    ap.add_argument("--pacing", default="spin,sleep-spin", help="strategies to run, comma-separated")
    ap.add_argument("--cycle", default="readable", choices=["readable", "auto", "compiled"],
                    help="the 1 ms cycle (facility.compiled); the compiled one runs the supervisor's check "
                         "too (about 1 us), the readable one here does not")
    ap.add_argument("--meter", action="store_true", help="run the hiccup meter beside the loop and attribute stalls")
    ap.add_argument("--cpu", type=int, default=None,
                    help="pin this process (the loop) to this CPU (os.sched_setaffinity); the meter gets the others")
    ap.add_argument("--nice", type=int, default=0, help="add this to the loop process's nice value (< 0 needs "
                    "CAP_SYS_NICE: reported, never required)")
    ap.add_argument("--mlock", action="store_true", help="mlockall(MCL_CURRENT | MCL_FUTURE) before the loop")
    ap.add_argument("--fifo", type=int, default=0, help="SCHED_FIFO at this priority for the loop (spin included: "
                    "the kernel's real-time throttling applies; reported, never required)")
    ap.add_argument("--gc-freeze", action="store_true", help="gc.freeze() before the loop (it runs with the "
                    "collector disabled anyway: facility.compiled.runner)")
    args = ap.parse_args()
    for strategy in args.pacing.split(","):
        run_one(args, strategy)
    return 0


def run_one(args, strategy: str) -> None:
    scn = load_scenario(args.scenario).model_copy(update={"duration_s": args.seconds})
    setup = build(scn)
    warm_up()
    plant = setup.plant
    steps = int(round(scn.duration_s / scn.dt_s))
    # sized up front as facility.run sizes it: a recorder grown by doubling copies the whole trace
    # in one cycle (100 rows x 2^k: 66 ms at 51 200 rows), which this bench counted as stalls
    rec = TraceRecorder(trace_columns(plant.joints == "flexible", plant.extra_channels()), None,
                        capacity_rows=steps)
    rec.prefault()  # as facility.run does for a paced run (TraceRecorder.prefault)
    compiled = None
    if args.cycle != "readable":
        from facility.compiled import run_compiled_loop
        from facility.compiled.select import compiled_cycle
        from facility.compiled.warmup import ensure_warm, uses_contact_stages
        from facility.safety.supervisor import Supervisor

        ensure_warm("facility" if plant.name == "facility" else "reference", uses_contact_stages(scn))  # the run's kernels only
        sup = Supervisor(scn.safety, plant, trace_columns(plant.joints == "flexible", plant.extra_channels()))
        compiled, why = compiled_cycle(args.cycle, plant, setup.controller, setup.trajectory, sup)
        if compiled is None and args.cycle == "compiled":
            raise SystemExit(f"no compiled cycle: {why}")
    clock = CountingClock(scn.dt_s, steps, strategy=strategy)
    meter = Meter(args.seconds + 5.0, args.cpu) if args.meter else None
    settings = apply_settings(args)
    print(f"  loop process settings: {settings}")
    steal0, gc0 = _steal_ticks(), sum(st["collections"] for st in gc.get_stats())
    if compiled is not None:
        res = run_compiled_loop(compiled, steps, scn.dt_s, rec, clock)
    else:
        res = run_loop(plant, setup.controller, setup.trajectory, steps, scn.dt_s, rec, clock)
    steal1, gc1 = _steal_ticks(), sum(st["collections"] for st in gc.get_stats())
    undo_settings(settings)
    gaps = meter.result() if meter is not None else None
    print(f"  cycle: {res.path}")
    late = np.asarray(clock.lateness_ns, float) / 1e3
    slack = np.asarray(clock.slack_ns[1:], float) / 1e3
    cyc = rec.array()[:, -1]
    print(f"{scn.name}: {res.steps_done} cycles paced at {scn.dt_s * 1e3:g} ms ({strategy}), status {res.status}")
    print(f"  OS granted: {clock.granted}")
    print("  cycle-start lateness vs absolute deadline [us]: "
          f"p50 {np.percentile(late, 50):.1f}  p99 {np.percentile(late, 99):.1f}  "
          f"p99.9 {np.percentile(late, 99.9):.1f}  max {late.max():.1f}")
    print(f"  slack before the next deadline [us]: p50 {np.percentile(slack, 50):.1f}  "
          f"p1 {np.percentile(slack, 1):.1f}  min {slack.min():.1f}")
    print(f"  cycle compute [us]: p50 {np.percentile(cyc, 50):.1f}  p99 {np.percentile(cyc, 99):.1f}  max {cyc.max():.1f}")
    print(f"  first cycle: start {late[0]:.1f} us late, compute {cyc[0]:.1f} us; second: start {late[1]:.1f} us "
          f"late, compute {cyc[1]:.1f} us")
    print(f"  overruns (> {clock.overrun_tol_ns / 1e3:g} us late or past the deadline): {clock.overruns}; "
          f"cycles later than 500 us: {(late > 500).sum()}")
    tick = os.sysconf("SC_CLK_TCK")
    print(f"  over the run: steal time {', '.join(f'cpu{i} {(b - a) / tick * 1e3:.0f} ms' for i, (a, b) in enumerate(zip(steal0, steal1)))}; "
          f"garbage collections {gc1 - gc0}")
    report_stalls(clock, cyc, late, gaps)
    print()


def apply_settings(args) -> dict:
    """The loop process's CPU, nice, memory lock and scheduling class as asked; what was granted (never required)."""
    import ctypes

    got: dict = {}
    if args.cpu is not None:
        try:
            os.sched_setaffinity(0, {args.cpu})
            got["cpu"] = sorted(os.sched_getaffinity(0))
        except OSError as exc:
            got["cpu"] = f"refused: {exc}"
    if args.nice:
        try:
            got["nice"] = os.nice(args.nice)
        except OSError as exc:
            got["nice"] = f"refused: {exc}"
    if args.mlock:
        libc = ctypes.CDLL(None, use_errno=True)
        MCL_CURRENT, MCL_FUTURE = 1, 2
        ok = libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0
        got["mlockall"] = True if ok else f"refused: {os.strerror(ctypes.get_errno())}"
    if args.fifo:
        try:
            got["_policy"] = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.fifo))
            rt = Path("/proc/sys/kernel/sched_rt_runtime_us")
            got["sched_fifo"] = f"granted (sched_rt_runtime_us {rt.read_text().strip() if rt.exists() else '?'})"
        except OSError as exc:
            got["sched_fifo"] = f"refused: {exc}"
    if args.gc_freeze:
        gc.collect()
        gc.freeze()
        got["gc_freeze"] = gc.get_freeze_count()
    return got


def undo_settings(got: dict) -> None:
    """Back to the normal scheduling class and unlocked memory (the process goes on to report)."""
    import ctypes

    if "_policy" in got:
        policy, param = got.pop("_policy")
        try:
            os.sched_setscheduler(0, policy, param)
        except OSError:
            pass
    if got.get("mlockall") is True:
        ctypes.CDLL(None).munlockall()
    if "gc_freeze" in got:
        gc.unfreeze()


class CountingClock(PacedClock):
    """PacedClock that also notes, at each cycle's start (after the wait, so the cost is slack, not compute),
    the wall time and this thread's context switches and page faults so far."""

    def __init__(self, period_s: float, steps: int, **kw) -> None:
        super().__init__(period_s, **kw)
        self.start_ns = np.zeros(steps + 1, dtype=np.int64)
        self.counts = np.zeros((steps + 1, 4), dtype=np.int64)  # involuntary, voluntary ctx switches, minor, major faults

    def wait(self, k: int) -> None:
        super().wait(k)
        self.start_ns[k] = time.perf_counter_ns()
        r = resource.getrusage(resource.RUSAGE_THREAD)
        self.counts[k] = (r.ru_nivcsw, r.ru_nvcsw, r.ru_minflt, r.ru_majflt)


def report_stalls(clock: CountingClock, cyc: np.ndarray, late: np.ndarray, gaps) -> None:
    """Group the cycles later than 500 us into stall events and attribute each one."""
    n = len(late)
    is_late = late > 500
    events, k = [], 0
    while k < n:
        if not is_late[k]:
            k += 1
            continue
        j = k
        while j + 1 < n and is_late[j + 1]:
            j += 1
        events.append((k, j))
        k = j + 1
    print(f"  stall events: {len(events)} ({int(is_late.sum())} late cycles; a stall of S ms makes about S of them "
          "while the loop catches up)")
    lines, causes = [], {"preempted (involuntary ctx switch)": 0, "blocked (voluntary switch or major fault: ours)": 0,
                         "minor faults only (ours)": 0, "invisible to this guest": 0, "seen by the meter too": 0}
    for a, b in events:
        c = max(a - 1, 0)  # the stalled cycle: the one before the first late start (its compute or the wait)
        d = clock.counts[a] - clock.counts[c]
        seen = None
        if gaps is not None:
            lo, hi = clock.start_ns[c] - 1_000_000, clock.start_ns[a] + 1_000_000
            hit = [g for s0, g in gaps if s0 < hi and s0 + g > lo]
            seen = max(hit) if hit else 0
            causes["seen by the meter too"] += bool(hit)
        if d[0]:  # another task had our CPU: the machine's load (a fault besides costs microseconds)
            causes["preempted (involuntary ctx switch)"] += 1
        elif d[1] or d[3]:
            causes["blocked (voluntary switch or major fault: ours)"] += 1
        elif d[2]:
            causes["minor faults only (ours)"] += 1
        else:
            causes["invisible to this guest"] += 1
        meter = "" if seen is None else (f"; meter gap {seen / 1e3:.0f} us" if seen else "; meter: no gap")
        lines.append((late[a], f"    t {(clock.start_ns[c] - clock.start_ns[0]) / 1e9:7.3f} s: cycle {c} compute "
                      f"{cyc[c] if c < len(cyc) else float('nan'):.0f} us, next start {late[a]:.0f} us late, "
                      f"{b - a + 1} late cycles; this thread: involuntary ctx {d[0]}, voluntary {d[1]}, minor faults "
                      f"{d[2]}, major {d[3]}{meter}"))
    print("  their causes (this thread's counters over the stalled cycle): "
          + ", ".join(f"{k} {v}" for k, v in causes.items() if gaps is not None or k != "seen by the meter too"))
    for _, line in (lines if len(lines) <= 12 else lines[:5] + sorted(lines, reverse=True)[:7]):
        print(line)
    if len(lines) > 12:
        print(f"    (the first 5 and the 7 latest starts of {len(lines)} events)")
    if gaps is not None:
        print(f"  meter: {len(gaps)} gaps > 200 us over the run (max {max((g for _, g in gaps), default=0) / 1e3:.0f} us)")


def _steal_ticks() -> list[int]:
    """Each CPU's steal time so far (/proc/stat, clock ticks); [] where there is none."""
    try:
        lines = Path("/proc/stat").read_text().splitlines()
    except OSError:
        return []
    return [int(ln.split()[8]) for ln in lines if ln.startswith("cpu") and ln[3].isdigit()]


_METER = r"""
import ctypes, json, sys
import numpy as np
from numba import njit
from facility.compiled.cfunc import call_void

addr = ctypes.cast(ctypes.CDLL(None).clock_gettime, ctypes.c_void_p).value

@njit(cache=False)
def spin(addr, seconds, thresh_ns, ts, starts, gaps):
    call_void(addr, np.int32(1), ts.ctypes.data)  # clock_gettime(CLOCK_MONOTONIC, &ts): perf_counter_ns's clock
    prev = ts[0] * 1000000000 + ts[1]
    end = prev + np.int64(seconds * 1e9)
    n = 0
    while prev < end:
        call_void(addr, np.int32(1), ts.ctypes.data)
        now = ts[0] * 1000000000 + ts[1]
        if now - prev > thresh_ns and n < starts.shape[0]:
            starts[n] = prev
            gaps[n] = now - prev
            n += 1
        prev = now
    return n

ts, starts, gaps = np.zeros(2, dtype=np.int64), np.zeros(100000, dtype=np.int64), np.zeros(100000, dtype=np.int64)
spin(addr, 0.01, 200000, ts, starts, gaps)  # compiled before it says ready
print("ready", flush=True)
n = spin(addr, float(sys.argv[1]), 200000, ts, starts, gaps)
print(json.dumps([[int(a), int(b)] for a, b in zip(starts[:n], gaps[:n])]), flush=True)
"""


class Meter:
    """The hiccup meter: a separate process spinning for ``seconds`` (started before the loop, it returns after it)."""

    def __init__(self, seconds: float, loop_cpu: int | None = None) -> None:
        self.proc = subprocess.Popen([sys.executable, "-c", _METER, str(seconds)], stdout=subprocess.PIPE, text=True,
                                     cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
        others = (os.sched_getaffinity(0) - {loop_cpu}) if loop_cpu is not None else set()
        if others:  # the meter off the loop's CPU
            os.sched_setaffinity(self.proc.pid, others)
        if self.proc.stdout.readline().strip() != "ready":
            raise SystemExit("the hiccup meter did not start")

    def result(self) -> list:
        out, _ = self.proc.communicate()
        return json.loads(out.strip().splitlines()[-1])


if __name__ == "__main__":
    sys.exit(main())
