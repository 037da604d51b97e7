"""Before a facility run: a trajectory the KUKA cannot follow is refused, naming the limit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers import cli

from facility.build import build, initial_state
from facility.errors import SafetyStop
from facility.feasibility import check_kuka_feasibility, predict_base_motion
from facility.run import run_scenario
from facility.scenario import load_scenario

HIL = Path(__file__).resolve().parent.parent / "scenarios" / "paper_hil_jt.yaml"


def test_joint_limit_is_refused_before_the_run(tmp_path):
    # A1 starts 0.5 deg from its +185 deg limit and the satellite spins about z: the KUKA
    # would have to turn A1 past the limit a few seconds in.
    out = tmp_path / "run"
    proc = cli("run", HIL, "--out", out, "--viewer", "none", "--set", "facility.kuka_home_deg=[184.5,-80,110,0,-30,0]",
                "--set", "facility.initial_momentum=[0,0,0,0,0,3]")
    assert proc.returncode == 3, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "feasibility check refused the run" in proc.stdout and "kuka_a1" in proc.stdout
    assert "[kuka_feasibility]" in proc.stdout
    assert not out.exists() and not any(tmp_path.iterdir())  # refused before the start: nothing written


def test_a_refused_case_of_the_api_says_why_in_its_summary(tmp_path):
    # The API (and a sweep's case) keeps the record the CLI does not write: the rule and channel.
    scn = load_scenario(HIL, {"facility.kuka_home_deg": [184.5, -80, 110, 0, -30, 0],
                              "facility.initial_momentum": [0, 0, 0, 0, 0, 3]})
    summary = run_scenario(scn, tmp_path / "api", handle_sigint=False)
    assert summary["status"] == "safety_stop" and summary["steps"] == 0
    assert summary["safety_stop"]["rule"] == "kuka_feasibility" and summary["safety_stop"]["channel"] == "kuka_a1"
    assert pq.read_table(tmp_path / "api" / "trace.parquet").num_rows == 0  # no cycle ran


def test_paper_trajectory_is_feasible_and_prediction_matches_the_reference_motion():
    scn = load_scenario(HIL)
    setup = build(scn)
    pred = predict_base_motion(setup.model, setup.trajectory, initial_state(scn), scn.duration_s)
    report = check_kuka_feasibility(setup.plant, pred)
    # The kinematic prediction of the satellite's displacement agrees with what the
    # reference plant's dynamics give for the same controller and trajectory (the tool
    # tracks to < 1 mm there, so the kinematic assumption holds to a few %).
    reference = run_scenario(load_scenario(HIL.parent / "paper_sim_jt.yaml"), None, handle_sigint=False)
    assert report["predicted_max_base_displacement_m"] == pytest.approx(
        reference["base"]["max_displacement_m"], rel=0.05)
    assert np.all(np.isfinite(report["kuka_q_min_deg"]))


def test_runaway_base_is_refused():
    scn = load_scenario(HIL, {"facility.initial_momentum": [30.0, 0, 0, 0, 0, 0]})
    setup = build(scn)
    pred = predict_base_motion(setup.model, setup.trajectory, initial_state(scn), scn.duration_s,
                               initial_momentum=scn.facility.initial_momentum)
    with pytest.raises(SafetyStop, match="kuka_a"):
        check_kuka_feasibility(setup.plant, pred)
