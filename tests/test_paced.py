"""Paced mode runs against the wall clock (no pass/fail on timing: the machine is shared)."""

from __future__ import annotations

from pathlib import Path

import pytest

from facility.run import run_scenario
from facility.scenario import load_scenario

HIL = Path(__file__).resolve().parent.parent / "scenarios" / "paper_hil_jt.yaml"


@pytest.mark.parametrize("pacing", ["spin", "sleep-spin"])
def test_paced_run_takes_at_least_its_simulated_time_and_reports_its_clock(pacing):
    scn = load_scenario(HIL, {"duration_s": 0.5})
    s = run_scenario(scn, None, paced=True, pacing=pacing, handle_sigint=False)
    assert s["status"] == "ok" and s["steps"] == 500
    # Absolute deadlines: cycle 499 cannot start before 499 ms of wall time have passed.
    assert s["timing"]["wall_s"] >= 0.499
    clock = s["clock"]
    assert clock["clock"] == "paced" and clock["strategy"] == pacing
    assert {"overruns", "lateness_us_p50", "lateness_us_p99", "lateness_us_max", "worst_slack_us",
            "granted"} <= set(clock)
    assert clock["overruns"] >= 0 and clock["lateness_us_max"] >= clock["lateness_us_p50"] >= 0.0
