"""The orbit truth's own spread: issue 13's contact figures under changes that should not matter.

    python scripts/truth_spread.py [--scenario contact_push_hil] [--out DIR] [--facility RUN] [VARIANT ...]
    python scripts/truth_spread.py --list

Derives the orbit truth of a facility scenario (facility/truth/derive.py: the reference plant
with the facility's arm, controller, reference and client) and runs it once as derived and
once per variant, each changing one thing no physical argument says should move the result:

* ``implicitfast``: MuJoCo's implicitfast integrator instead of RK4 (same 1 ms step);
* ``client_0.1mm_x`` / ``client_0.1mm_y`` / ``client_0.1mm_z``: the client's start 0.1 mm off
  along inertial x (the plate's normal), y or z;
* ``solver_tight`` / ``solver_loose``: MuJoCo's constraint solver to tolerance 1e-12 in up to
  1000 iterations, or 1e-6 in up to 20 (default 1e-8, 100);
* ``sensors``: the LWR's sensors of scenarios/hil_jt_sensor_faults.yaml (20-bit encoders on
  both sides, 0.05 N m white noise on the torque sensors read in 0.01 N m steps; seed 1)
  instead of ideal ones;
* ``grasp_5.1mm``, ``grasp_speed_5.1mmps`` (with a gripper): the gripper's closing distance or
  speed 2 % wider (5.1 mm, 5.1 mm/s instead of 5 and 5): how much the settled stack depends on
  the instant the approach crosses the closing condition;
* ``capture_at_facility`` (with a gripper and ``--facility RUN``): the truth's gripper closes at
  the facility run's capture instant (``close_at_t_s``) instead of on its own distance and
  speed: the truth the facility would be compared with if both plants grasped at once.

For each it prints issue 13's two figures: the client's velocity after the contact (contact
scenarios: the summary's ``contact.client_linvel_after_mps``; with a gripper: the mean of
the trace's client velocity over the last 2 s, the settled stack, as scripts/
capture_compare.py reads it) and the servicer base's largest displacement
(``base.max_displacement_m``); their differences to the nominal truth, relative [%], and the
largest over the variants: the truth's own reproducibility, to hold a 1 % criterion against.
``--facility RUN`` adds the facility run's difference to the nominal truth beside it and, for
a contact without a gripper, the emulation's error in the one quantity the contact is most
sensitive to: where the lab's plate is relative to the lab's LWR base, against where the
virtual plate is relative to the virtual base, along the plate's normal (the trace's
``lab_base_*``, ``lab_client_*`` against ``base_*``, ``client_*``; satellite axes), over the
rows in contact and in the 0.5 s before the first.
Figures: docs/contact.md, "The orbit truth's own spread".
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # capture_compare

import facility.plants.reference as reference_plant  # noqa: E402
from facility.run import run_scenario  # noqa: E402
from facility.scenario import load_scenario  # noqa: E402
from facility.trace import read_trace  # noqa: E402
from facility.truth.derive import derive_truth, truth_data  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SENSOR_FAULTS = [{"type": "encoder_quantization", "counts_per_rev": 1048576, "encoders": "both"},
                 {"type": "torque_sensor_noise", "std_Nm": 0.05},
                 {"type": "torque_sensor_quantization", "resolution_Nm": 0.01}]
SETTLED_WINDOW_S = 2.0


def _opt(**fields):
    def hack(spec):
        for k, v in fields.items():
            setattr(spec.option, k, v)
    return hack


def _client_off(axis: int):
    def over(data):
        data["client"]["pos_m"][axis] += 1e-4
    return over


def _sensors(data):
    data["faults"] = list(data["faults"]) + SENSOR_FAULTS
    data["seed"] = 1


def _gripper(**fields):
    def over(data):
        data["client"]["gripper"].update(fields)
    return over


# name: (edit of the truth's scenario data or None, edit of the MjSpec before compiling or None)
VARIANTS = {
    "nominal": (None, None),
    "implicitfast": (None, _opt(integrator=mujoco.mjtIntegrator.mjINT_IMPLICITFAST)),
    "client_0.1mm_x": (_client_off(0), None),
    "client_0.1mm_y": (_client_off(1), None),
    "client_0.1mm_z": (_client_off(2), None),
    "solver_tight": (None, _opt(tolerance=1e-12, iterations=1000)),
    "solver_loose": (None, _opt(tolerance=1e-6, iterations=20)),
    "sensors": (_sensors, None),
    "grasp_5.1mm": (_gripper(max_distance_m=0.0051), None),
    "grasp_speed_5.1mmps": (_gripper(max_speed_mps=0.0051), None),
    "capture_at_facility": (None, None),  # its edit needs --facility: set in main()
}
GRIPPER_ONLY = ("grasp_5.1mm", "grasp_speed_5.1mmps", "capture_at_facility")


def truth_scenario(facility_path: Path, edit=None):
    """The orbit truth of the facility scenario at ``facility_path``, its data edited by ``edit``."""
    scn = load_scenario(facility_path)
    if edit is None:
        return derive_truth(scn)[0]
    from facility.truth.derive import truth_from_yaml, truth_yaml

    derived = truth_data(scn)
    edit(derived.data)
    return truth_from_yaml(truth_yaml(derived, scn.name), "<truth variant>")


def figures(run: Path) -> dict:
    """Issue 13's figures of one run folder: client velocity after [m/s] (3,), base displacement [m]."""
    s = json.loads((run / "summary.json").read_text())
    c = s.get("contact", {})
    if c.get("capture_t_s") is not None:  # the settled stack: the last SETTLED_WINDOW_S of the run
        from capture_compare import settled

        v = 1e-3 * settled(run, SETTLED_WINDOW_S)["client_linvel_mmps"]
    else:
        v = np.asarray(c["client_linvel_after_mps"], float)
    return {"status": s["status"], "v_mps": v, "base_m": float(s["base"]["max_displacement_m"])}


def plate_offset_um(run: Path) -> tuple[float, float, float, float]:
    """Lab minus virtual plate centre along the plate's normal [um], in the satellite frame:
    (mean, min, max) over the rows in contact, mean over the 0.5 s before the first (``--facility``)."""
    from facility.summary import quat_rows_to_matrices

    tr, _ = read_trace(run)
    plate = np.asarray(load_scenario(run / "scenario.resolved.yaml").client.params().plate_pos_m, float)
    rel, nrm = [], []
    for pre in ("lab_", ""):
        Rb = quat_rows_to_matrices(*(tr[f"{pre}base_quat_{a}"] for a in "wxyz"))
        Rc = quat_rows_to_matrices(*(tr[f"{pre}client_quat_{a}"] for a in "wxyz"))
        p_c = np.stack([tr[f"{pre}client_pos_{a}"] for a in "xyz"], axis=1) + np.einsum("nij,j->ni", Rc, plate)
        p_b = np.stack([tr[f"{pre}base_pos_{a}"] for a in "xyz"], axis=1)
        rel.append(np.einsum("nji,nj->ni", Rb, p_c - p_b))
        nrm.append(np.einsum("nji,nj->ni", Rb, Rc[:, :, 0]))
    e = 1e6 * np.einsum("ni,ni->n", rel[0] - rel[1], nrm[1])
    inc = tr["in_contact"] > 0.5
    t0 = tr["t_s"][np.argmax(inc)]
    before = (tr["t_s"] >= t0 - 0.5) & (tr["t_s"] < t0)
    return float(e[inc].mean()), float(e[inc].min()), float(e[inc].max()), float(e[before].mean())


def run_variant(facility_path: Path, name: str, out: Path) -> dict:
    edit, hack = VARIANTS[name]
    scn = truth_scenario(facility_path, edit)
    compile_spec = reference_plant.compile_spec
    if hack is not None:
        reference_plant.compile_spec = lambda spec: (hack(spec), compile_spec(spec))[1]
    try:
        run_scenario(scn, out / name, handle_sigint=False)
    finally:
        reference_plant.compile_spec = compile_spec
    return figures(out / name)


def _line(name: str, f: dict, ref: dict) -> str:
    dv = np.linalg.norm(f["v_mps"] - ref["v_mps"])
    rv = 100 * dv / np.linalg.norm(ref["v_mps"])
    rb = 100 * (f["base_m"] / ref["base_m"] - 1.0)
    v = " ".join(f"{1e3 * x:+.4f}" for x in f["v_mps"])
    return (f"{name:16s} {f['status']:5s} client v ({v}) mm/s  |dv| {1e3 * dv:.4f} mm/s ({rv:.2f} %)  "
            f"base {1e3 * f['base_m']:.3f} mm ({rb:+.2f} %)"), rv, rb


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("variants", nargs="*", help="names from --list (default: all); the nominal truth always runs")
    ap.add_argument("--scenario", default="contact_push_hil", help="a facility scenario of scenarios/ (name or path)")
    ap.add_argument("--out", type=Path, default=None, help="folder for the runs (default: a temporary one)")
    ap.add_argument("--facility", type=Path, default=None, help="a facility run folder of the same scenario")
    ap.add_argument("--list", action="store_true")
    a = ap.parse_args(argv)
    if a.list:
        print("\n".join(VARIANTS))
        return 0
    bad = [n for n in a.variants if n not in VARIANTS]
    if bad:
        print(f"error: unknown variant(s) {bad}; --list names them", file=sys.stderr)
        return 2
    path = Path(a.scenario) if a.scenario.endswith(".yaml") else ROOT / "scenarios" / f"{a.scenario}.yaml"
    has_gripper = load_scenario(path).client is not None and load_scenario(path).client.gripper is not None
    names = ["nominal"] + [n for n in (a.variants or VARIANTS) if n != "nominal"
                           and (has_gripper or n not in GRIPPER_ONLY)]
    if "capture_at_facility" in names:
        t_cap = None
        if a.facility is not None:
            t_cap = json.loads((a.facility / "summary.json").read_text()).get("contact", {}).get("capture_t_s")
        if t_cap is None:
            if a.variants:
                print("error: capture_at_facility needs --facility RUN of a run that captured", file=sys.stderr)
                return 2
            names.remove("capture_at_facility")
        else:
            VARIANTS["capture_at_facility"] = (_gripper(close_at_t_s=float(t_cap)), None)
    out = a.out or Path(tempfile.mkdtemp(prefix="truth_spread_"))
    ref = run_variant(path, "nominal", out)
    print(f"# {path.name}: orbit truth and its variants (runs in {out})")
    worst_v = worst_b = 0.0
    for n in names:
        f = ref if n == "nominal" else run_variant(path, n, out)
        text, rv, rb = _line(n, f, ref)
        print(text, flush=True)
        if n not in GRIPPER_ONLY:  # those change the grasp on purpose: sensitivities, not spread
            worst_v, worst_b = max(worst_v, rv), max(worst_b, abs(rb))
    print(f"spread (largest over the variants but the grasp's): client velocity {worst_v:.2f} %, "
          f"base displacement {worst_b:.2f} %")
    if a.facility is not None:
        f = figures(a.facility)
        print(_line("facility", f, ref)[0])
        if json.loads((a.facility / "summary.json").read_text()).get("contact", {}).get("capture_t_s") is None:
            print("facility: lab minus virtual plate along its normal, in contact mean %.1f um (min %.1f, max %.1f), "
                  "in the 0.5 s before it %.1f um" % plate_offset_um(a.facility))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
