"""Docs that name fields and commands must match the code."""

from __future__ import annotations

import re
from pathlib import Path

from facility.schema_doc import scenario_reference_markdown
from facility.trace import trace_columns

ROOT = Path(__file__).resolve().parent.parent


def test_scenario_reference_is_generated_from_the_current_schema():
    # Regenerate with: facility schema --markdown > docs/scenario_reference.md
    assert (ROOT / "docs" / "scenario_reference.md").read_text() == scenario_reference_markdown()


def test_trace_schema_doc_names_every_column():
    doc = (ROOT / "docs" / "trace_schema.md").read_text()
    from facility.client.client_io import CLIENT_CHANNELS
    from facility.client_robot.rig import CLIENT_FACILITY_CHANNELS
    from facility.tool.ft_sensor import FT_CHANNELS

    extra = ([f"kuka_q_{i}" for i in range(1, 7)] + [f"lab_base_pos_{a}" for a in "xyz"] + list(FT_CHANNELS)
             + [c for c in CLIENT_CHANNELS if c not in FT_CHANNELS]
             + [c for c in CLIENT_FACILITY_CHANNELS if c not in CLIENT_CHANNELS])
    for col in trace_columns(True, extra):
        stem = re.sub(r"_(\d|[xyzw]|[ft][xyz])$", "", col)
        assert stem in doc, f"docs/trace_schema.md does not document {col}"


def test_readme_names_existing_scenarios_and_commands():
    readme = (ROOT / "README.md").read_text()
    for name in re.findall(r"scenarios/([\w/]+\.yaml)", readme):
        assert (ROOT / "scenarios" / name).exists(), name
    ci = (ROOT / ".ci" / "run").read_text()
    for line in ci.splitlines():
        if line and not line.startswith("#") and not line.startswith("set ") and not line.startswith("cd "):
            assert line in readme, f".ci/run runs a command the README does not show: {line}"
