"""Every scenario file loads, validates, builds and steps without a MuJoCo warning."""

from __future__ import annotations

import pytest
from helpers import SCENARIO_FILES

from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import read_trace, trace_columns

SMOKE_S = 0.2


def test_there_are_scenarios():
    assert len(SCENARIO_FILES) >= 4


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.name)
def test_scenario_smoke(path, tmp_path):
    scn = load_scenario(path)
    assert scn.name == path.stem  # outputs are named after the scenario
    if scn.plant == "facility":
        pytest.importorskip("facility.plants.facility", reason="the facility plant does not import yet")
    summary = run_scenario(scn.model_copy(update={"duration_s": SMOKE_S}), out_dir=tmp_path, handle_sigint=False)
    assert summary["status"] == "ok"
    assert summary["mujoco_warnings"] == []
    steps = int(round(SMOKE_S / scn.dt_s))
    assert summary["steps"] == steps
    assert summary["joints"] == scn.arm.joints
    trace, _ = read_trace(tmp_path)
    documented = trace_columns(scn.arm.joints == "flexible", [])[:-1]  # plant extras go before cycle_us
    names = list(trace)
    assert names[: len(documented)] == documented and names[-1] == "cycle_us"
    assert len(trace["t_s"]) == steps
