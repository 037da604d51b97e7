"""The orbit truth beside a facility run (facility/truth, docs/truth.md).

Independent checks: the derived truth against the two-command recipe it replaces (parsed
from docs/truth.md), the truth block against ``facility compare`` of the two folders and
against the two summaries, the emulation energy against kinetic energies computed here
from the two traces (the servicer's by MuJoCo, a second engine; the client's by its own
formula), a fault run that keeps its trace and still has its truth, a bad derived field
as one located error line, and the facility trace unchanged by the truth.
"""

from __future__ import annotations

import json
import re
import shlex

import mujoco
import numpy as np
import pytest

from facility.cli import _parse_set, main
from facility.compare import compare_runs, load_run
from facility.errors import ScenarioError
from facility.scenario import Scenario, load_scenario
from facility.scenario.record import scenario_data
from facility.trace import read_trace
from facility.truth import derive as derive_mod
from facility.truth.derive import FIELD_MAP, derive_truth, truth_data
from helpers import REPO, SCENARIO_DIR, load_mj_state, quat_wxyz_to_rot

from controllers.free_floating import ServicerState


def _recipe_commands() -> list[list[str]]:
    """The `facility run` commands of docs/truth.md's two-command recipe (the bash block after 'by hand')."""
    text = (REPO / "docs" / "truth.md").read_text()
    block = text.split("by hand", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    return [shlex.split(c) for c in block.replace("\\\n", " ").splitlines() if c.strip().startswith("facility run")]


def test_the_derived_truth_of_contact_push_hil_is_the_docs_two_command_recipe():
    hil_cmd, ref_cmd = _recipe_commands()
    assert hil_cmd[2].endswith("contact_push_hil.yaml") and ref_cmd[2].endswith("contact_push_sim.yaml")
    sets = [ref_cmd[i + 1] for i, a in enumerate(ref_cmd) if a == "--set"]
    assert len(sets) == 4
    recipe = load_scenario(REPO / ref_cmd[2], _parse_set(sets))
    truth, derived, _ = derive_truth(load_scenario(REPO / hil_cmd[2]))
    a, b = scenario_data(truth), scenario_data(recipe)
    assert a.keys() == b.keys()
    for key in a:
        if key in ("name", "description"):  # the identity: the truth names the facility scenario it is of
            continue
        assert a[key] == b[key], key
    assert a["name"] == "contact_push_hil_truth" and a["plant"] == "reference"
    fields = {d.field for d in derived.dropped}
    assert {"facility.wrench_feedback", "facility.kuka_period_cycles", "facility.client_robot",
            "safety.max_emulation_error_m"} <= fields


def test_every_scenario_field_has_its_place_in_the_mapping():
    """A field added to the schema later must be given a rule here, not fall through silently."""
    assert set(FIELD_MAP) == set(Scenario.model_fields)


def test_facility_hardware_faults_are_dropped_and_the_robots_kept_in_order():
    scn = load_scenario(SCENARIO_DIR / "hil_jt_sensor_faults.yaml", {"faults": [
        {"type": "kuka_command_drop", "t_s": 1.0, "duration_s": 0.01},
        {"type": "torque_sensor_noise", "std_Nm": 0.05},
        {"type": "joint_brake", "t_s": 2.0, "duration_s": 0.1, "joints": [4]}]})
    derived = truth_data(scn)
    assert [f["type"] for f in derived.data["faults"]] == ["torque_sensor_noise", "joint_brake"]
    assert any(d.field == "faults.0" and d.value["type"] == "kuka_command_drop" for d in derived.dropped)
    assert any("faults.1 (torque_sensor_noise) is faults.0" in n for n in derived.notes)  # its noise stream moved
    with pytest.raises(ScenarioError, match="only a facility run"):
        truth_data(load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml"))


def test_the_old_facility_initial_momentum_moves_to_the_top_level():
    h = [0.0, 0.0, 0.0, 0.0, 0.0, 0.5]
    scn = load_scenario(SCENARIO_DIR / "paper_hil_jt.yaml", {"facility.initial_momentum": h,
                                                              "facility.feasibility_check": False})
    truth, _, _ = derive_truth(scn)
    assert list(truth.servicer_initial_momentum) == h and not any(truth.facility.initial_momentum)


# ------------------------------------------------------------------ one contact run with its truth
@pytest.fixture(scope="module")
def push_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("truth") / "push"
    rc = main(["run", str(SCENARIO_DIR / "contact_push_hil.yaml"), "--out", str(out), "--viewer", "none",
               "--set", "duration_s=3.6"])  # first contact at ~3.03 s, the client pushed away by 3.6 s
    assert rc == 0
    return out


def test_the_truth_is_a_full_run_folder_and_the_block_says_it_ran(push_run):
    for name in ("trace.parquet", "summary.json", "scenario.resolved.yaml"):
        assert (push_run / "truth" / name).is_file()
    s = json.loads((push_run / "summary.json").read_text())
    t = s["truth"]
    assert t["status"] == "ok" and t["folder"] == "truth" and t["scenario"] == "contact_push_hil_truth"
    truth_summary = json.loads((push_run / "truth" / "summary.json").read_text())
    assert truth_summary["plant"] == "reference" and truth_summary["joints"] == "flexible"
    # `facility run --from RUN/truth` reads the truth's record back
    assert load_scenario(push_run / "truth" / "scenario.resolved.yaml").plant == "reference"


def test_the_block_differences_are_those_of_the_two_summaries_and_of_compare(push_run):
    s = json.loads((push_run / "summary.json").read_text())
    ts = json.loads((push_run / "truth" / "summary.json").read_text())
    q = s["truth"]["quantities"]
    pairs = {"base_max_displacement_m": ("base", "max_displacement_m"), "impulse_Ns": ("contact", "impulse_Ns"),
             "tracking_max_position_error_m": ("tracking", "max_position_error_m"),
             "first_contact_t_s": ("contact", "first_contact_t_s")}
    for name, (sec, key) in pairs.items():
        assert q[name]["facility"] == s[sec][key] and q[name]["truth"] == ts[sec][key]
        assert q[name]["difference"] == pytest.approx(s[sec][key] - ts[sec][key], abs=1e-15)
    v = q["client_linvel_after_mps"]
    d = np.subtract(s["contact"]["client_linvel_after_mps"], ts["contact"]["client_linvel_after_mps"])
    assert v["difference"] == pytest.approx(list(d), abs=1e-15) and v["difference_norm"] == pytest.approx(np.linalg.norm(d))
    # the compare groups: what `facility compare RUN/truth RUN` computes from the folders
    cmp = compare_runs(load_run(push_run / "truth"), load_run(push_run))
    groups = s["truth"]["compare"]["groups"]
    norms = {r.group: r for r in cmp.rows if r.channel == "norm"}
    for r in cmp.rows:
        g = norms.get(r.group, r)
        assert groups[r.group]["max_abs"] == pytest.approx(g.max_abs, rel=0, abs=0)
    assert s["truth"]["compare"]["passed"] == cmp.passed


def _servicer_ke_mujoco(scn, trace: dict, k: int) -> float:
    """The servicer's kinetic energy at row k by MuJoCo (rigid-joint scene of the same servicer)."""
    from facility.build import servicer_params, tool_params
    from facility.models import JointParams, servicer_spec

    sat, mount, _ = servicer_params(scn)
    m = servicer_spec(sat, mount, JointParams(kind="rigid"), tool_params(scn)).compile()
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    d = mujoco.MjData(m)

    def c(prefix, axes):
        return np.array([trace[f"{prefix}{a}"][k] for a in axes])

    load_mj_state(m, d, ServicerState(c("base_pos_", "xyz"), c("base_quat_", "wxyz"), c("base_linvel_", "xyz"),
                                      c("base_angvel_", "xyz"), c("q_", range(1, 8)), c("qd_", range(1, 8))))
    mujoco.mj_forward(m, d)
    return float(d.energy[1])


def _client_ke(scn, trace: dict, k: int) -> float:
    v = np.array([trace[f"client_linvel_{a}"][k] for a in "xyz"])
    w = np.array([trace[f"client_angvel_{a}"][k] for a in "xyz"])
    R = quat_wxyz_to_rot([trace[f"client_quat_{a}"][k] for a in "wxyz"])
    I_world = R @ np.diag(scn.client.inertia_kgm2) @ R.T
    return 0.5 * scn.client.mass_kg * v @ v + 0.5 * w @ I_world @ w


def test_emulation_energy_is_the_kinetic_energy_difference_of_the_two_traces(push_run):
    s = json.loads((push_run / "summary.json").read_text())
    scn = load_scenario(push_run / "scenario.resolved.yaml")
    fac, _ = read_trace(push_run)
    tru, _ = read_trace(push_run / "truth")
    t_end = min(fac["t_s"][-1], tru["t_s"][-1])
    kf, kt = int(np.flatnonzero(fac["t_s"] <= t_end + 1e-9)[-1]), int(np.flatnonzero(tru["t_s"] <= t_end + 1e-9)[-1])
    e_fac = _servicer_ke_mujoco(scn, fac, kf) + _client_ke(scn, fac, kf)
    e_tru = _servicer_ke_mujoco(scn, tru, kt) + _client_ke(scn, tru, kt)
    assert e_fac > 1e-4 and e_tru > 1e-4  # the pushed client moves: not a test of zeros
    en = s["energy"]
    assert en["emulation_energy_J"] == pytest.approx(e_fac - e_tru, rel=1e-6, abs=1e-9)
    assert en["energy_estimate"].startswith("facility minus truth")
    # the observer's estimate keeps its own key: -E at the end of the facility's port energy
    assert en["observer_emulation_energy_J"] == pytest.approx(-float(fac["port_energy_J"][-1]), rel=0, abs=0)


def test_compare_with_one_argument_compares_the_run_with_its_truth(push_run, capsys):
    rc1 = main(["compare", str(push_run), "--out", str(push_run / "one")])
    one = capsys.readouterr().out
    rc2 = main(["compare", str(push_run / "truth"), str(push_run), "--out", str(push_run / "two")])
    two = capsys.readouterr().out
    assert rc1 == rc2
    strip = lambda text: [ln for ln in text.splitlines() if "wrote" not in ln]  # noqa: E731
    assert strip(one) == strip(two)
    assert json.loads((push_run / "one" / "compare.json").read_text())["rows"] == \
        json.loads((push_run / "two" / "compare.json").read_text())["rows"]


def test_compare_with_one_argument_without_a_truth_is_one_error_line(tmp_path, capsys):
    (tmp_path / "r").mkdir()
    assert main(["compare", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no truth/ folder" in err[0]


# ------------------------------------------------------------------ off, faults, bad input
def _trace_wo_cycle(folder):
    tr, _ = read_trace(folder)
    return {k: v for k, v in tr.items() if k != "cycle_us"}


def test_the_truth_changes_nothing_of_the_facility_run(tmp_path):
    """paper_hil_jt with and without its truth: the facility trace bit for bit, and the summary
    keys of the facility run (but the energy block's estimate) as they were."""
    on, off = tmp_path / "on", tmp_path / "off"
    base = [str(SCENARIO_DIR / "paper_hil_jt.yaml"), "--viewer", "none", "--set", "duration_s=1.5"]
    assert main(["run", *base, "--out", str(on)]) == 0
    assert main(["run", *base, "--out", str(off), "--no-truth"]) == 0
    a, b = _trace_wo_cycle(on), _trace_wo_cycle(off)
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
    s_on, s_off = (json.loads((p / "summary.json").read_text()) for p in (on, off))
    assert "truth" not in s_off and not (off / "truth").exists()
    assert set(s_on) - set(s_off) == {"truth"}
    for key in ("tracking", "base", "momentum", "emulation"):
        assert s_on[key] == s_off[key]
    assert s_on["truth"]["status"] == "ok"
    assert s_off["energy"].get("energy_estimate") is None or "observer" in s_off["energy"]["energy_estimate"]


def test_scenario_truth_false_skips_it(tmp_path):
    out = tmp_path / "r"
    assert main(["run", str(SCENARIO_DIR / "paper_hil_jt.yaml"), "--viewer", "none", "--out", str(out),
                 "--set", "duration_s=0.3", "--set", "facility.truth=false"]) == 0
    assert not (out / "truth").exists() and "truth" not in json.loads((out / "summary.json").read_text())


def test_a_safety_stop_keeps_its_trace_and_still_gets_its_truth(tmp_path):
    out = tmp_path / "dead"
    rc = main(["run", str(SCENARIO_DIR / "hil_jt_dead_torque_sensor.yaml"), "--viewer", "none", "--out", str(out),
               "--set", "duration_s=2.0", "--set", "faults.0.t_s=1.0"])
    assert rc == 3
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "safety_stop" and s["safety_stop"]["rule"] == "torque_sensor_plausibility"
    fac, _ = read_trace(out)
    stop_row = int(round(s["safety_stop"]["t_s"] / s["dt_s"]))
    assert len(fac["t_s"]) == stop_row + 1 + s["safety_stop"]["controlled_stop_rows"]  # every row to the stop kept
    t = s["truth"]
    assert t["status"] in ("ok", "safety_stop") and (out / "truth" / "trace.parquet").is_file()
    assert t["spans_s"]["truth"][1] > t["spans_s"]["facility"][1]  # the truth covers the scenario's duration
    assert "note" in t and "safety_stop" in t["note"]
    assert t["compare"]["t_end_s"] == pytest.approx(t["spans_s"]["facility"][1])


def test_a_bad_field_in_the_derived_truth_is_one_located_line_and_the_facility_run_stands(tmp_path, monkeypatch,
                                                                                         capsys):
    original = derive_mod.truth_data

    def broken(scn):
        d = original(scn)
        d.data["controller"]["kp"] = [1.0, 2.0]  # what a wrong mapping would write
        return d

    monkeypatch.setattr(derive_mod, "truth_data", broken)
    out = tmp_path / "r"
    assert main(["run", str(SCENARIO_DIR / "paper_hil_jt.yaml"), "--viewer", "none", "--out", str(out),
                 "--set", "duration_s=0.3"]) == 0  # the facility's own status
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("error")]
    assert len(err) == 1
    m = re.search(r"(\S+truth/scenario\.resolved\.yaml):(\d+): controller\.kp: ", err[0])
    assert m, err[0]
    lines = (out / "truth" / "scenario.resolved.yaml").read_text().splitlines()
    assert lines[int(m.group(2)) - 1].strip().startswith("kp:")  # the line is the field's
    t = json.loads((out / "summary.json").read_text())["truth"]
    assert t["status"] == "invalid" and "controller.kp" in t["error"]
    assert (out / "trace.parquet").is_file()


def test_a_truth_run_that_raises_is_reported_not_raised(tmp_path, monkeypatch, capsys):
    import facility.run as run_mod

    real = run_mod.run_scenario

    def failing(scn, *a, **k):
        if scn.plant == "reference":
            raise RuntimeError("boom in the truth")
        return real(scn, *a, **k)

    monkeypatch.setattr(run_mod, "run_scenario", failing)
    out = tmp_path / "r"
    assert main(["run", str(SCENARIO_DIR / "paper_hil_jt.yaml"), "--viewer", "none", "--out", str(out),
                 "--set", "duration_s=0.3"]) == 0
    t = json.loads((out / "summary.json").read_text())["truth"]
    assert t["status"] == "failed" and "boom in the truth" in t["error"]
    assert "Traceback" not in capsys.readouterr().err


def test_a_sweep_case_gets_its_truth_and_the_table_its_differences(tmp_path):
    import pyarrow.parquet as pq

    spec = tmp_path / "sw.yaml"
    spec.write_text(f"scenario: {SCENARIO_DIR / 'paper_hil_jt.yaml'}\nname: truth_sweep\n"
                    "set: {duration_s: 0.4}\ngrid: {facility.truth: [true, false]}\n")
    assert main(["sweep", str(spec), "--workers", "1", "--out", str(tmp_path / "out")]) == 0
    table = pq.read_table(tmp_path / "out" / "sweep.parquet").to_pylist()
    on, off = sorted(table, key=lambda r: not r["facility.truth"])
    assert on["truth_status"] == "ok" and off["truth_status"] == "off"
    col = "truth.quantities.base_max_displacement_m.difference"
    assert on[col] == pytest.approx(on["base.max_displacement_m"]
                                    - on["truth.quantities.base_max_displacement_m.truth"], abs=1e-15)
    assert off.get(col) is None


def test_an_external_controller_skips_the_truth_and_names_the_command(tmp_path):
    from facility.truth.run import run_truth

    scn = load_scenario(SCENARIO_DIR / "paper_hil_jt.yaml", {"controller": {"type": "external", "port": 30299}})
    block = run_truth(scn, tmp_path, {"status": "ok"})
    assert block["status"] == "skipped" and "external" in block["error"] and "facility run" in block["error"]
    assert load_scenario(tmp_path / "truth" / "scenario.resolved.yaml").controller.type == "external"


def test_the_final_table_shows_the_run_against_its_truth(push_run, capsys):
    from facility.cli_table import print_summary

    s = json.loads((push_run / "summary.json").read_text())
    print_summary(s)
    out = capsys.readouterr().out
    q = s["truth"]["quantities"]
    assert "orbit truth" in out and "ok  (truth/" in out
    imp = next(ln for ln in out.splitlines() if "impulse: facility / truth" in ln)
    assert f"{q['impulse_Ns']['facility']:.4g} N s / {q['impulse_Ns']['truth']:.4g} N s" in imp
    assert "emulation energy (fac. - truth)" in out
