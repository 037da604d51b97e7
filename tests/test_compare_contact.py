"""``facility compare`` on the contact channels (issue 12): the client's state, the F/T
sensors, the true contact wrench and the lab-rendered client.

A contact_push_sim run against itself differs by exactly 0 on every contact group; a known
change of one channel (0.3 mm/s on the client's velocity, 0.1 deg on its attitude) is found
with its exact size and named; a facility-only group against a reference run is listed as
not compared, with the side that lacks it, and does not crash or fail the comparison; a
paper run without a client says nothing about the contact groups.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from facility.compare import CONTACT_GROUPS, compare_runs, load_run
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import TRACE_NAME
from helpers import cli

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
FACILITY_ONLY = ("ft_client_force", "ft_client_torque", "lab_client_position", "lab_client_orientation")


@pytest.fixture(scope="module")
def push_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("push")
    scn = load_scenario(SCENARIOS / "contact_push_sim.yaml", {"duration_s": 3.0})  # contact from 2.67 s
    assert run_scenario(scn, out, handle_sigint=False)["status"] == "ok"
    return out


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("paper")
    assert run_scenario(load_scenario(SCENARIOS / "paper_sim_jt.yaml", {"duration_s": 0.5}), out,
                        handle_sigint=False)["status"] == "ok"
    return out


def _edit(src: Path, dst: Path, fn) -> None:
    """Copy run folder ``src`` to ``dst`` with its trace columns changed by fn(dict of arrays) in place."""
    shutil.copytree(src, dst)
    table = pq.read_table(dst / TRACE_NAME)
    cols = {name: table.column(name).to_numpy().copy() for name in table.column_names}
    fn(cols)
    pq.write_table(pa.table(cols).replace_schema_metadata(table.schema.metadata), dst / TRACE_NAME)


def _as_facility(cols: dict) -> None:
    """Add the facility-only columns: the client F/T reading and the lab-rendered client (= the virtual one)."""
    n = len(cols["t_s"])
    for a in ("fx", "fy", "fz", "tx", "ty", "tz"):
        cols[f"ft_client_{a}"] = -cols[f"contact_{a}"] if f"contact_{a}" in cols else np.zeros(n)
    for a in "xyz":
        cols[f"lab_client_pos_{a}"] = cols[f"client_pos_{a}"].copy()
    for a in "wxyz":
        cols[f"lab_client_quat_{a}"] = cols[f"client_quat_{a}"].copy()


def test_contact_run_against_itself_is_exactly_zero_on_every_contact_group(push_run):
    run = load_run(push_run)
    cmp = compare_runs(run, run)
    compared = {r.group for r in cmp.rows}
    present = {g.name for g in CONTACT_GROUPS if g.name not in FACILITY_ONLY and not g.name.startswith("ft_wrist")}
    assert present <= compared  # the reference plant has the client and the true contact wrench
    assert all(r.max_abs == 0.0 for r in cmp.rows) and cmp.passed and not cmp.not_compared
    # the contact happened in this window: the force channels are not trivially zero
    assert np.abs(run.trace["contact_fx"]).max() > 1.0


def test_a_known_change_of_client_velocity_and_attitude_is_found_and_named(push_run, tmp_path):
    axis = np.array([0.3, -0.5, 0.81])
    axis /= np.linalg.norm(axis)
    dq = pin.Quaternion(pin.exp3(np.radians(0.1) * axis))  # 0.1 deg

    def perturb(cols):
        cols["client_linvel_y"] = cols["client_linvel_y"] + 0.3e-3  # 0.3 mm/s
        q = np.column_stack([cols[f"client_quat_{a}"] for a in "wxyz"])
        out = np.array([(pin.Quaternion(w, x, y, z) * dq).coeffs() for w, x, y, z in q])  # xyzw
        for i, a in enumerate("xyzw"):
            cols[f"client_quat_{a}"] = out[:, i]

    bad = tmp_path / "perturbed"
    _edit(push_run, bad, perturb)
    proc = cli("compare", push_run, bad, cwd=tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    rows = {f"{r['group']}/{r['channel']}": r for r in json.loads((bad / "compare.json").read_text())["rows"]}
    assert rows["client_linear_velocity/client_linvel_y"]["max_abs"] == pytest.approx(0.3, rel=1e-6)
    assert rows["client_orientation/client_quat"]["max_abs"] == pytest.approx(0.1, rel=1e-6)
    failed = {k for k, r in rows.items() if not r["passed"]}
    assert failed == {"client_linear_velocity/client_linvel_y", "client_linear_velocity/norm",
                      "client_orientation/client_quat"}
    assert "FAIL: 3 of" in proc.stdout and "client_linvel_y" in proc.stdout.splitlines()[-2]
    # a group override loosens it (group names are --tolerance names)
    proc = cli("compare", push_run, bad, "--tolerance", "client_linear_velocity=0.5",
               "--tolerance", "client_orientation=0.2", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout


def test_facility_only_channels_against_a_reference_run_are_listed_not_compared(push_run, tmp_path):
    fac = tmp_path / "facility_like"
    _edit(push_run, fac, _as_facility)
    for a, b, side in ((push_run, fac, "A"), (fac, push_run, "B")):
        proc = cli("compare", a, b, "--out", tmp_path / side, cwd=tmp_path)
        assert proc.returncode == 0, proc.stdout + proc.stderr  # nothing else differs
        assert "Traceback" not in proc.stderr
        data = json.loads((tmp_path / side / "compare.json").read_text())
        missing = {n["group"]: n for n in data["not_compared"]}
        assert set(missing) == set(FACILITY_ONLY)
        assert all(n["missing_in"] == side for n in missing.values())
        assert missing["lab_client_orientation"]["columns"] == [f"lab_client_quat_{k}" for k in "wxyz"]
        for g in FACILITY_ONLY:
            line = next(x for x in proc.stdout.splitlines() if x.startswith(f"not compared: {g}:"))
            assert f"({side}) has no" in line
    # two facility-like runs compare those groups too
    cmp = compare_runs(load_run(fac), load_run(fac))
    assert set(FACILITY_ONLY) <= {r.group for r in cmp.rows} and not cmp.not_compared


def test_a_paper_run_says_nothing_about_contact_and_against_a_contact_run_lists_the_gap(paper_run, push_run, tmp_path):
    cmp = compare_runs(load_run(paper_run), load_run(paper_run))
    assert not cmp.not_compared and not {r.group for r in cmp.rows} & {g.name for g in CONTACT_GROUPS}
    proc = cli("compare", paper_run, push_run, "--out", tmp_path, cwd=tmp_path)
    assert proc.returncode in (0, 1) and "Traceback" not in proc.stderr, proc.stderr
    missing = {n["group"] for n in json.loads((tmp_path / "compare.json").read_text())["not_compared"]}
    assert {"client_position", "client_orientation", "contact_force"} <= missing
