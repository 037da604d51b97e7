"""A facility run with the lab changed in a way no real facility can be: for finding causes.

    python scripts/capture_variants.py SCENARIO OUT [--zero-g] [--rk4] [--set FIELD=VALUE ...]

Runs ``facility run SCENARIO --out OUT --viewer none --no-truth`` (the readable or compiled
stages as the run picks them) with, before the run starts:

* ``--zero-g``: the lab's gravity set to zero (``opt.gravity``) and the LWR's ground gravity
  compensation off (``facility.gravity_compensation=false``): the arm no longer carries its own
  weight, as in orbit. The F/T sensors' compensation reads MuJoCo's accelerations (gravity
  included), so it stays right;
* ``--rk4``: the lab's MuJoCo integrator RK4 (the orbit truth's) instead of implicitfast.

Compare with the orbit truth of a normal run of the same scenario:
``python scripts/capture_compare.py RUN/truth OUT`` (capture) or
``python scripts/truth_spread.py --scenario NAME --facility OUT`` (contact_push).
Figures: docs/contact.md, "What capture_tumbling's 2 % is made of".
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import mujoco

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import facility.plants.facility as facility_plant  # noqa: E402
from facility.cli import main as cli_main  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--zero-g", action="store_true", help="lab gravity 0, gravity compensation off")
    ap.add_argument("--rk4", action="store_true", help="the lab on RK4 instead of implicitfast")
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="a scenario override")
    a = ap.parse_args(argv)
    build = facility_plant.FacilityPlant.from_scenario.__func__

    def from_scenario(cls, *args, **kw):
        plant = build(cls, *args, **kw)
        if a.zero_g:
            plant.model.opt.gravity[:] = 0.0
        if a.rk4:
            plant.model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        return plant

    facility_plant.FacilityPlant.from_scenario = classmethod(from_scenario)
    sets = list(a.set) + (["facility.gravity_compensation=false"] if a.zero_g else [])
    args = ["run", str(a.scenario), "--out", str(a.out), "--viewer", "none", "--no-truth"]
    for s in sets:
        args += ["--set", s]
    print(f"lab: gravity {'0' if a.zero_g else 'on'}, integrator {'RK4' if a.rk4 else 'as built'}", flush=True)
    return cli_main(args)


if __name__ == "__main__":
    raise SystemExit(main())
