"""mj_step from a numba loop through libmujoco's C function (facility.compiled.mjc) vs mujoco.mj_step.

For each scene (the orbit's, paper_sim_jt; the lab's, paper_hil_jt) the same N steps are
run both ways on two copies of the state, interleaved block by block in this process,
and the final states compared bit for bit.

    python benchmarks/bench_compiled_step.py [--steps 2000] [--blocks 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from numba import njit  # noqa: E402

from facility.build import build  # noqa: E402
from facility.compiled.mjc import mj_step_fn  # noqa: E402
from facility.scenario import load_scenario  # noqa: E402


@njit(cache=True)
def _steps(fn, m_addr, d_addr, n):
    for _ in range(n):
        fn(m_addr, d_addr)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--blocks", type=int, default=5)
    args = ap.parse_args()
    fn = mj_step_fn()
    for name in ("paper_sim_jt", "paper_hil_jt"):
        plant = build(load_scenario(ROOT / "scenarios" / f"{name}.yaml")).plant
        m = plant.model
        a, b = mujoco.MjData(m), mujoco.MjData(m)
        for d in (a, b):
            d.qpos[:] = plant.data.qpos
            d.ctrl[:] = 0.1
        _steps(fn, m._address, a._address, 1)
        mujoco.mj_step(m, b)
        comp, py = [], []
        for _ in range(args.blocks):
            t0 = time.perf_counter()
            _steps(fn, m._address, a._address, args.steps)
            t1 = time.perf_counter()
            for _ in range(args.steps):
                mujoco.mj_step(m, b)
            t2 = time.perf_counter()
            comp.append((t1 - t0) / args.steps * 1e6)
            py.append((t2 - t1) / args.steps * 1e6)
        same = all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("qpos", "qvel", "qacc", "sensordata"))
        ratio = np.median(np.array(py) / np.array(comp))
        print(f"{name} ({m.nv} dof): compiled loop {np.median(comp):.2f} us/step, mujoco.mj_step {np.median(py):.2f} "
              f"us/step, ratio {ratio:.2f} (block medians); final states bit-identical: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
