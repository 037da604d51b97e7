"""Start-up time of a run: command to first cycle, cold (numba cache removed) and warm.

Each measurement is a fresh interpreter running ``facility run SCENARIO --viewer none
--set duration_s=0.001`` (one 1 ms cycle): its wall time is the command-to-first-cycle
time plus writing a one-row trace (a few ms). The child's CPU time is printed beside it:
compiling is single-threaded and CPU-bound, so on a shared machine the CPU time is the
steadier figure (the wall time an idle machine would show). ``--breakdown`` also times, in a fresh
interpreter each, where the seconds go: imports, scenario load, build, and each kernel
module's compile (or cache load).

Usage::

    python benchmarks/bench_startup.py [--scenario scenarios/paper_hil_jt.yaml] [--repeat 2] [--breakdown]
                                       [--trees DIR,DIR,...] [--compiles]

``--compiles`` runs one cold command in this process on an empty NUMBA_CACHE_DIR with a listener on numba's
compile events and prints every (function, signature) compiled, its thread CPU time (nested compiles
subtracted, and with them), how often it was compiled, and the totals by the kernel called first.

"Cold" removes every numba cache file (*.nbi, *.nbc) under the cache directories the
run uses (the source tree's __pycache__ folders, or NUMBA_CACHE_DIR if set) first.

``--trees`` (e.g. a detached worktree of an older commit and this one) runs each tree in
turn, cold then warm, round after round: each tree's command runs in that tree with its own
PYTHONPATH, and each cold run gets a fresh, empty NUMBA_CACHE_DIR (a temporary folder, kept
for its warm run), so no tree sees another's cache. A cold run of the compiled cycle's era
also starts the detached background compile of the compiled kernels (facility/compiled/
warmup.py): this process makes itself the child subreaper (Linux prctl), so that compile is
reparented here, waited for before the next measurement (it would load the next one) and
its CPU printed as ``background``.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_BREAKDOWN = r"""
import sys, time
t0 = time.perf_counter()
from pathlib import Path
import facility.cli  # noqa: F401
from facility.scenario import load_scenario
t1 = time.perf_counter()
scn = load_scenario(Path(sys.argv[1]), {"duration_s": 0.001})
t2 = time.perf_counter()
from facility.build import build
setup = build(scn)
t3 = time.perf_counter()
times = {}
import controllers.kernels as ck
s = time.perf_counter(); ck.warm_up(); times["controllers.kernels"] = time.perf_counter() - s
import facility.kernels as fk
s = time.perf_counter(); fk.warm_up(); times["facility.kernels (rest)"] = time.perf_counter() - s
import facility.faults.kernels as fa
s = time.perf_counter(); fa.warm_up(); times["facility.faults.kernels"] = time.perf_counter() - s
import numpy as np
from facility.safety.supervisor import check_row
s = time.perf_counter()
check_row(np.zeros(3), np.zeros(3), np.ones(3), np.zeros((0, 4), dtype=np.int64), np.zeros(0), np.zeros(0),
          np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.bool_), np.zeros(2))
times["facility.safety.supervisor"] = time.perf_counter() - s
from facility.compiled.warmup import ensure_warm, takes_compiled_cycle
if takes_compiled_cycle(scn):  # a real run compiles these in the background on a cold cache (its first run is readable)
    kind = "facility" if scn.plant == "facility" else "reference"
    s = time.perf_counter(); ensure_warm(kind); times[f"facility.compiled ({kind})"] = time.perf_counter() - s
print(f"imports {t1 - t0:.2f} s, load {t2 - t1:.2f} s, build (incl. kernels it calls) {t3 - t2:.2f} s")
for k, v in times.items():
    print(f"  warm_up {k:<28} {v:6.2f} s")
"""


_COMPILES = r"""
import sys, time
from collections import Counter, defaultdict
from numba.core import event as ev

stack, rows = [], []
class Listener(ev.Listener):
    def on_start(self, e):
        stack.append([e.data["dispatcher"], str(e.data["args"]), time.thread_time(), 0.0])
    def on_end(self, e):
        d, args, t0, nested = stack.pop()
        cpu = time.thread_time() - t0
        if stack:
            stack[-1][3] += cpu
        rows.append((f"{d.py_func.__module__}.{d.py_func.__qualname__}", args, cpu - nested, cpu,
                     stack[0][0].py_func.__qualname__ if stack else None))
ev.register("numba:compile", Listener())
from facility.cli import main
c0 = time.process_time()
rc = main(["run", sys.argv[1], "--viewer", "none", "--set", "duration_s=0.001", "--out", sys.argv[2]])
n = Counter((r[0], r[1]) for r in rows)
top = defaultdict(float)
for name, _, own, _, first in rows:
    top[first or name.rsplit(".", 1)[-1]] += own
print(f"exit {rc}; {len(rows)} compile events, {len(n)} (function, signature), {sum(r[2] for r in rows):.2f} s CPU "
      f"of the process's {time.process_time() - c0:.2f} s; compiled more than once: "
      f"{[k[0] for k, v in n.items() if v > 1]}")
print("by the kernel called first (its callees included):")
for k, v in sorted(top.items(), key=lambda kv: -kv[1]):
    print(f"  {v:7.2f} s  {k}")
print("each compile (own CPU, with nested, kernel called first, function, signature):")
for name, args, own, cpu, first in sorted(rows, key=lambda r: -r[2]):
    print(f"  {own:6.2f} {cpu:6.2f}  {first or '-':<28} {name} {args[:100]}")
"""


def compiles(scenario: str) -> None:
    """One cold command in a fresh interpreter on an empty NUMBA_CACHE_DIR, numba's compile events listed."""
    with tempfile.TemporaryDirectory(prefix="numba_cache_") as cache:
        env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
        env["NUMBA_CACHE_DIR"] = cache
        out = subprocess.run([sys.executable, "-c", _COMPILES, scenario, str(Path(cache) / "run")], cwd=ROOT,
                             env=env, capture_output=True, text=True)
        print(out.stdout + (out.stderr[-2000:] if out.returncode else ""))
        _reap()  # the background compile it started (its cache folder goes with the temporary one)


def _cache_roots() -> list[Path]:
    custom = os.environ.get("NUMBA_CACHE_DIR")
    return [Path(custom)] if custom else [ROOT / "facility", ROOT / "controllers"]


def clear_cache() -> int:
    n = 0
    for root in _cache_roots():
        if not root.exists():
            continue
        for pattern in ("*.nbi", "*.nbc"):
            for f in root.rglob(pattern):
                f.unlink()
                n += 1
    return n


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def one_run(scenario: str, tree: Path = ROOT, env: dict | None = None) -> tuple[float, float, str]:
    """(wall s, CPU s of the child, its stderr) of one 1-cycle run in a fresh interpreter, in ``tree``."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "facility.cli", "run", scenario, "--viewer", "none",
               "--set", "duration_s=0.001", "--out", str(Path(tmp) / "run")]
        before = _children_cpu()
        t0 = time.perf_counter()
        out = subprocess.run(cmd, capture_output=True, text=True, cwd=tree, env=env)
        wall = time.perf_counter() - t0
        cpu = _children_cpu() - before
    if out.returncode != 0:
        raise SystemExit(f"run failed ({out.returncode}): {out.stderr}")
    return wall, cpu, out.stderr


def _become_subreaper() -> bool:
    """Orphaned descendants (the detached background compile) are reparented to this process (Linux)."""
    import ctypes

    try:
        return ctypes.CDLL(None, use_errno=True).prctl(36, 1, 0, 0, 0) == 0  # PR_SET_CHILD_SUBREAPER
    except (OSError, AttributeError):
        return False


def _reap() -> tuple[float, float]:
    """Wait for every remaining descendant (the background compile): (wall s waited, their CPU s)."""
    before, t0 = _children_cpu(), time.perf_counter()
    while True:
        try:
            os.wait()
        except ChildProcessError:
            break
    return time.perf_counter() - t0, _children_cpu() - before


def compare_trees(trees: list[Path], scenario: str, repeat: int) -> None:
    """Cold then warm in each tree, round after round, each cold run on a fresh NUMBA_CACHE_DIR."""
    reaper = _become_subreaper()
    print(f"scenario {scenario}; background compiles {'reaped and timed' if reaper else 'NOT seen (no subreaper)'}")
    rows: dict[str, list] = {str(t): [] for t in trees}
    for r in range(repeat):
        for tree in trees:
            with tempfile.TemporaryDirectory(prefix="numba_cache_") as cache:
                env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
                env["PYTHONPATH"], env["NUMBA_CACHE_DIR"] = str(tree), cache
                wall, cpu, err = one_run(scenario, tree, env)
                bg_wall, bg_cpu = _reap()
                wwall, wcpu, _ = one_run(scenario, tree, env)
                _reap()
            rows[str(tree)].append((wall, cpu, bg_cpu, wwall, wcpu))
            print(f"round {r + 1} {tree}: cold wall {wall:6.2f} s cpu {cpu:6.2f} s (said it compiles: "
                  f"{'compiling' in err}); background cpu {bg_cpu:6.2f} s (finished {bg_wall:5.1f} s after the "
                  f"command); warm wall {wwall:5.2f} s cpu {wcpu:5.2f} s", flush=True)
    for tree, xs in rows.items():
        med = [sorted(x[i] for x in xs)[len(xs) // 2] for i in range(5)]
        print(f"median {tree}: cold wall {med[0]:.2f} s cpu {med[1]:.2f} s, background cpu {med[2]:.2f} s; "
              f"warm wall {med[3]:.2f} s cpu {med[4]:.2f} s")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="scenarios/paper_hil_jt.yaml", help="scenario file (default: %(default)s)")
    p.add_argument("--repeat", type=int, default=2, help="cold/warm pairs, interleaved (default: %(default)s)")
    p.add_argument("--breakdown", action="store_true", help="also time imports, load, build and each kernel module")
    p.add_argument("--trees", default=None, help="comma-separated source trees to compare, interleaved, each on "
                   "fresh NUMBA_CACHE_DIRs (the scenario path is relative to each tree)")
    p.add_argument("--compiles", action="store_true", help="one cold run with numba's compile events listed")
    args = p.parse_args()
    if args.compiles:
        _become_subreaper()
        compiles(args.scenario)
        return
    if args.trees:
        compare_trees([Path(t).resolve() for t in args.trees.split(",")], args.scenario, args.repeat)
        return
    cold, warm = [], []
    for _ in range(args.repeat):
        removed = clear_cache()
        wall, cpu, err = one_run(args.scenario)
        cold.append((wall, cpu))
        said = "compiling" in err
        print(f"cold ({removed} cache files removed): wall {wall:6.2f} s  cpu {cpu:6.2f} s   "
              f"terminal said it compiles: {said}")
        wall, cpu, _ = one_run(args.scenario)
        warm.append((wall, cpu))
        print(f"warm:                            wall {wall:6.2f} s  cpu {cpu:6.2f} s")

    def med(xs, i):
        return sorted(x[i] for x in xs)[len(xs) // 2]

    print(f"cold median wall {med(cold, 0):.2f} s cpu {med(cold, 1):.2f} s; "
          f"warm median wall {med(warm, 0):.2f} s cpu {med(warm, 1):.2f} s")
    if args.breakdown:
        for label, clear in (("cold", True), ("warm", False)):
            if clear:
                clear_cache()
            out = subprocess.run([sys.executable, "-c", _BREAKDOWN, args.scenario], capture_output=True, text=True,
                                 cwd=ROOT)
            print(f"breakdown, {label}:\n{out.stdout}{out.stderr[-2000:] if out.returncode else ''}")


if __name__ == "__main__":
    main()
