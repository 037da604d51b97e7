"""Deterministic for a given scenario and seed: two runs give the same trace, bit for bit."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import read_trace

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


@pytest.mark.parametrize("name", ["paper_hil_jt", "paper_sim_fl_flex"])
def test_two_runs_give_identical_traces(tmp_path, name):
    scn = load_scenario(SCENARIOS / f"{name}.yaml", {"duration_s": 1.5})
    traces = []
    for i in range(2):
        run_scenario(scn, tmp_path / str(i), handle_sigint=False)
        traces.append(read_trace(tmp_path / str(i))[0])
    a, b = traces
    assert a.keys() == b.keys()
    for col in a:
        if col != "cycle_us":  # wall-clock time, the one column that may differ
            np.testing.assert_array_equal(a[col], b[col], err_msg=col)
