"""What the orbit truth (facility/truth, docs/truth.md) adds to a facility command's wall time.

Runs ``facility run SCENARIO --out DIR`` in this process, with and without ``--no-truth``,
alternating (one unmeasured warm-up pair first: numba's cached kernels load once per
process), and prints per pair the command's wall time, the truth block's ``wall_s`` and its
ratio to the rest of the same command, then the medians::

    python benchmarks/bench_truth.py --scenario scenarios/paper_hil_jt.yaml --pairs 3

``--truth-readable`` adds a third command to each round: the truth on the readable stages
(as a cold cache, or a run whose stages have no compiled form, runs it), so the compiled
truth's gain is a ratio measured under the same load.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path


def _run(scenario: str, out: Path, extra: list[str]) -> tuple[float, dict]:
    from facility.cli import main

    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        rc = main(["run", scenario, "--out", str(out), *extra])
    wall = time.perf_counter() - t0
    if rc not in (0, 3):
        raise SystemExit(f"facility run {scenario} {' '.join(extra)} exited {rc}")
    return wall, json.loads((out / "summary.json").read_text())


@contextlib.contextmanager
def _readable_truth():
    """The truth of the next command on the readable stages (facility.truth.run.run_truth's cycle)."""
    import facility.truth.run as truth_run

    original = truth_run.run_truth
    truth_run.run_truth = lambda *a, **k: original(*a, **{**k, "cycle": "readable"})
    try:
        yield
    finally:
        truth_run.run_truth = original


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="scenarios/paper_hil_jt.yaml")
    p.add_argument("--pairs", type=int, default=3)
    p.add_argument("--viewer", default="save", help="as facility run --viewer (default save: the README's command)")
    p.add_argument("--set", action="append", default=[], help="facility run --set, e.g. duration_s=5")
    p.add_argument("--truth-readable", action="store_true",
                   help="each round also runs the command with its truth on the readable stages")
    args = p.parse_args()
    extra = ["--viewer", args.viewer, *[a for s in args.set for a in ("--set", s)]]
    tmp = Path(tempfile.mkdtemp(prefix="bench_truth-"))
    try:
        _run(args.scenario, tmp / "warm", extra)
        rows, readable = [], []
        for i in range(args.pairs):
            w_on, s_on = _run(args.scenario, tmp / "on", extra)
            w_off, _ = _run(args.scenario, tmp / "off", extra + ["--no-truth"])
            t = s_on["truth"]["wall_s"]
            loop = json.loads((tmp / "on" / "truth" / "summary.json").read_text())["timing"]["wall_s"]
            rows.append((w_on, w_off, t, t / (w_on - t), loop))
            print(f"pair {i + 1}: with truth {w_on:.2f} s, --no-truth {w_off:.2f} s (ratio {w_on / w_off:.2f}); "
                  f"truth {t:.2f} s (its loop {loop:.2f} s, {s_on['truth'].get('cycle')}) = "
                  f"{t / (w_on - t):.2f} of the rest of its command", flush=True)
            if args.truth_readable:
                with _readable_truth():
                    w_r, s_r = _run(args.scenario, tmp / "readable", extra)
                t_r = s_r["truth"]["wall_s"]
                readable.append((w_r, t_r, t_r / (w_r - t_r)))
                print(f"   readable truth: with truth {w_r:.2f} s, truth {t_r:.2f} s ({s_r['truth'].get('cycle')}) = "
                      f"{t_r / (w_r - t_r):.2f} of the rest; compiled / readable truth {t / t_r:.2f}", flush=True)
        med = [statistics.median(c) for c in zip(*rows)]
        print(f"median: with truth {med[0]:.2f} s, --no-truth {med[1]:.2f} s, truth {med[2]:.2f} s "
              f"(loop {med[4]:.2f} s), truth / rest of its command {med[3]:.2f}")
        if readable:
            r = [statistics.median(c) for c in zip(*readable)]
            print(f"median, readable truth: with truth {r[0]:.2f} s, truth {r[1]:.2f} s, truth / rest {r[2]:.2f}; "
                  f"compiled / readable truth {med[2] / r[1]:.2f}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
