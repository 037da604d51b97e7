"""Sweep throughput (cases per minute) of two source trees on the same sweeps, interleaved.

    python benchmarks/bench_sweep.py --trees BEFORE,AFTER [--rounds 2] [--sweeps grid,facility]
                                     [--truth off,on]

For each round, each sweep and each tree (in that order, so every pair shares the machine's load of
the moment) it runs ``python -m facility.cli sweep SWEEP --workers 1`` in a fresh folder, with the
tree's own ``PYTHONPATH`` and working directory (so the tree's own code and numba cache), and reads the
sweep's own count of cases per minute (its last line) and the wall time of the command. The sweeps:

* ``grid``: scenarios/sweeps/example_grid.yaml (9 reference-plant cases of 4 s);
* ``facility``: benchmarks/sweep_facility_grid.yaml's 6 cases (paper_hil_jt, 3 s, 3 masses x 2 KUKA
  command delays), on the tree's own paper_hil_jt.yaml.

Each sweep file is written to a temporary folder with its ``scenario:`` made the tree's own absolute
path (a tree older than the sweep file runs it too). ``--truth``: the facility sweep with the orbit truth
off (``facility.truth: false``: like with like against a tree that has no truth, which runs none) and/or on
(a tree's default; a tree without facility/truth runs none either way: printed as "no truth").

Before the rounds, each tree runs each sweep once, uncounted, and the bench waits until the tree's
background compile (facility/compiled/warmup.py's lock files) has ended: every counted run has a warm
cache. Prints each round's figure, the median and spread per tree, and the ratio of the medians.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SWEEPS = {"grid": ("scenarios/sweeps/example_grid.yaml", "paper_sim_jt.yaml"),
          "facility": ("benchmarks/sweep_facility_grid.yaml", "paper_hil_jt.yaml")}


def sweep_file(tree: Path, name: str, truth: str | None, folder: Path) -> Path:
    """The sweep ``name`` (this tree's file) on ``tree``'s own scenario, with the truth as asked."""
    src, scenario = SWEEPS[name]
    text = (ROOT / src).read_text()
    text, n = re.subn(r"(?m)^scenario:.*$", f"scenario: {tree / 'scenarios' / scenario}", text)
    if n != 1:
        raise SystemExit(f"{src}: expected one scenario: line")
    if truth == "off" and has_truth(tree):
        text, n = re.subn(r"(?m)^set:\n", "set:\n  facility.truth: false\n", text)
        if n != 1:
            raise SystemExit(f"{src}: expected a set: block")
    out = folder / f"{name}_{truth or 'default'}.yaml"
    out.write_text(text)
    return out


def has_truth(tree: Path) -> bool:
    return (tree / "facility" / "truth").is_dir()


def run_sweep(tree: Path, yaml: Path, out: Path) -> tuple[float, float, str]:
    """(cases/min as the sweep counts them, the command's wall time [s], its last line)."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "facility.cli", "sweep", str(yaml), "--workers", "1", "--out", str(out)],
                       cwd=tree, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    lines = [ln for ln in (p.stdout + p.stderr).splitlines() if ln.strip()]
    if p.returncode != 0:
        raise SystemExit(f"{tree}: facility sweep {yaml.name} exited {p.returncode}:\n" + "\n".join(lines[-15:]))
    m = next((re.search(r"([\d.]+) cases/min", ln) for ln in reversed(lines) if "cases/min" in ln), None)
    if m is None:
        raise SystemExit(f"{tree}: no cases/min in the sweep's output:\n" + "\n".join(lines[-5:]))
    return float(m.group(1)), wall, lines[-1]


def wait_background(tree: Path, timeout_s: float = 900.0) -> None:
    """Until the tree's background compile (its lock files beside numba's cache) has ended."""
    t0 = time.time()
    while list((tree / "facility" / "compiled" / "__pycache__").glob("*.lock")):
        if time.time() - t0 > timeout_s:
            raise SystemExit(f"{tree}: the background compile is still running after {timeout_s:.0f} s")
        time.sleep(2.0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trees", required=True, help="BEFORE,AFTER: two source trees (git worktrees or exports)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--sweeps", default="grid,facility")
    ap.add_argument("--truth", default="off,on", help="the facility sweep's orbit truth: off, on, or both")
    args = ap.parse_args()
    trees = [Path(t).resolve() for t in args.trees.split(",")]
    jobs = []  # (label, sweep name, truth)
    for name in args.sweeps.split(","):
        if name not in SWEEPS:
            print(f"error: --sweeps {name!r} is unknown; choose from {sorted(SWEEPS)}", file=sys.stderr)
            return 2
        for truth in (args.truth.split(",") if name == "facility" else [None]):
            jobs.append((name if truth is None else f"{name}, truth {truth}", name, truth))
    res: dict = {(label, t): [] for label, _, _ in jobs for t in trees}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        files = {}
        for i, (label, name, truth) in enumerate(jobs):
            for j, t in enumerate(trees):
                (tmp / f"{i}_{j}").mkdir()
                files[(label, t)] = sweep_file(t, name, truth, tmp / f"{i}_{j}")
        print(f"load average {os.getloadavg()[0]:.1f}; warming each tree's cache (one uncounted run of each sweep)")
        for (label, t), f in files.items():
            run_sweep(t, f, tmp / "warm" / f"{f.parent.name}")
            wait_background(t)
        for r in range(args.rounds):
            for label, _, truth in jobs:
                for t in trees:
                    cpm, wall, _ = run_sweep(t, files[(label, t)], tmp / f"r{r}" / files[(label, t)].parent.name)
                    res[(label, t)].append((cpm, wall, os.getloadavg()[0]))
                    note = " (no truth in this tree)" if truth == "on" and not has_truth(t) else ""
                    print(f"round {r + 1}  {label:<24} {t.name:<12} {cpm:6.1f} cases/min  wall {wall:6.1f} s  "
                          f"load {os.getloadavg()[0]:.1f}{note}", flush=True)
    print("\nmedian cases/min (spread), per tree; ratio = last tree / first")
    for label, _, _ in jobs:
        meds = []
        for t in trees:
            cpms = [c for c, _, _ in res[(label, t)]]
            meds.append(statistics.median(cpms))
            print(f"  {label:<24} {t.name:<12} {meds[-1]:6.1f}  ({min(cpms):.1f}-{max(cpms):.1f}; "
                  f"walls {', '.join(f'{w:.1f}' for _, w, _ in res[(label, t)])} s)")
        print(f"  {label:<24} ratio {meds[-1] / meds[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
