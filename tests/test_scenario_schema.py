"""facility.scenario in-process: validation rules and file / line / field in every error.

(The CLI's handling of the same errors is in test_cli.py; this file needs no subprocess.)
"""

from __future__ import annotations

import pytest
from helpers import SCENARIO_DIR

from facility.errors import ScenarioError
from facility.scenario import load_scenario

JT = (SCENARIO_DIR / "paper_sim_jt.yaml").read_text()
FL = (SCENARIO_DIR / "paper_sim_fl.yaml").read_text()


def _line_of(text: str, needle: str) -> int:
    for i, line in enumerate(text.splitlines(), start=1):
        if needle in line:
            return i
    raise AssertionError(needle)


def _error(path, overrides=None) -> str:
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path, overrides)
    return str(exc.value)


@pytest.fixture
def jt_pair(tmp_path):
    """paper_sim_jt.yaml copied as base.yaml, so children can extend it."""
    (tmp_path / "base.yaml").write_text(JT)
    return tmp_path


def _child(dirpath, body: str, name="child.yaml"):
    path = dirpath / name
    path.write_text("extends: base.yaml\nname: child\n" + body)
    return path


def test_extends_merges_over_the_base(jt_pair):
    scn = load_scenario(_child(jt_pair, "satellite:\n  mass_kg: 200.0\n"))
    assert scn.name == "child" and scn.satellite.mass_kg == 200.0
    assert scn.satellite.inertia_kgm2 == (38.0, 20.0, 23.0)  # kept from the base
    assert scn.controller.kp == (1000.0, 1000.0, 1000.0, 200.0, 200.0, 200.0)


def test_overrides_win_and_are_validated(jt_pair):
    scn = load_scenario(jt_pair / "base.yaml", {"controller.kp": [1, 2, 3, 4, 5, 6], "arm.joints": "flexible"})
    assert scn.controller.kp == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0) and scn.arm.joints == "flexible"
    msg = _error(jt_pair / "base.yaml", {"controller.kd": [1, 2]})
    assert msg == "--set controller.kd: controller.kd: expected 6 values, got 2"


def test_waypoint_error_names_its_line(jt_pair):
    text = JT.replace("pos_offset_m: [0.10, 0.10, -0.10]", "pos_offset_m: [0.10, 0.10]")
    (jt_pair / "wp.yaml").write_text(text)
    n = _line_of(text, "pos_offset_m: [0.10, 0.10]")
    assert _error(jt_pair / "wp.yaml").endswith(f"wp.yaml:{n}: trajectory.waypoints.1.pos_offset_m: expected 3 values, got 2")


def test_all_errors_are_reported_one_per_line(jt_pair):
    text = JT.replace("kp: [1000, 1000, 1000, 200, 200, 200]", "kp: [1000]").replace("mass_kg: 150.0", "mass_kg: -1")
    (jt_pair / "two.yaml").write_text(text)
    lines = _error(jt_pair / "two.yaml").splitlines()
    assert len(lines) == 2
    assert any(f"two.yaml:{_line_of(text, 'mass_kg')}: satellite.mass_kg:" in ln for ln in lines)
    assert any(f"two.yaml:{_line_of(text, 'kp: [1000]')}: controller.kp: expected 6 values, got 1" in ln for ln in lines)


def test_error_in_the_base_names_the_base_file(tmp_path):
    text = JT.replace("kd: [25, 25, 25, 4, 4, 4]", "kd: [25, 25, 4, 4, 4]")
    (tmp_path / "base.yaml").write_text(text)
    msg = _error(_child(tmp_path, ""))
    assert msg.endswith(f"base.yaml:{_line_of(text, 'kd: [')}: controller.kd: expected 6 values, got 5")


def test_error_in_a_replaced_block_names_the_child(tmp_path):
    # paper_sim_fl.yaml replaces paper_sim_jt.yaml's whole controller block (controller
    # is not merged). If the child forgets kd, the error must point into the child, not
    # at the base's JT kd line (which the child discarded).
    (tmp_path / "paper_sim_jt.yaml").write_text(JT)
    child = "\n".join(ln for ln in FL.splitlines() if not ln.strip().startswith("kd:")) + "\n"
    (tmp_path / "fl.yaml").write_text(child)
    msg = _error(tmp_path / "fl.yaml")
    assert "controller.kd: missing required field" in msg
    assert f"fl.yaml:{_line_of(child, 'controller:')}:" in msg, msg


def test_physical_checks(jt_pair):
    cases = {
        "mount:\n  quat_wxyz: [1, 0, 0, 0.1]\n": "mount.quat_wxyz: expected a unit quaternion",
        "satellite:\n  inertia_kgm2: [1, 1, 5]\n": "triangle inequality",
        "trajectory:\n  waypoints:\n    - {t_s: 2.0}\n    - {t_s: 1.0}\n": "must increase strictly",
        "arm:\n  q0_deg: [0, 0, 0, 0, 0, 0, .nan]\n": "arm.q0_deg: expected finite numbers",
        "arm:\n  q0_deg: [0, 0, 0, 0, 0, 0, true]\n": "arm.q0_deg: expected numbers",
        "duration_s: .inf\n": "duration_s:",
        "dt_s: 0.5\n": "dt_s:",
        "arm:\n  joints: elastic\n": "arm.joints:",
    }
    for i, (body, fragment) in enumerate(cases.items()):
        msg = _error(_child(jt_pair, body, name=f"c{i}.yaml"))
        assert f"c{i}.yaml:" in msg and fragment in msg, (body, msg)
        assert len(msg.splitlines()) == 1, msg


def test_a_run_shorter_than_its_trajectory_is_accepted(jt_pair):
    # A quick look (--set duration_s=0.3) must not need the waypoints moved; the summary
    # windows are clipped to the run instead.
    from facility.scenario import load_scenario

    scn = load_scenario(_child(jt_pair, "duration_s: 0.3\n", name="short.yaml"))
    assert scn.duration_s == 0.3 and scn.trajectory.waypoints[-1].t_s > scn.duration_s


def test_scientific_notation_without_a_dot_is_a_number(jt_pair):
    # PyYAML's YAML 1.1 would read 1e4 as the string "1e4"; scenario files read it as 10000.
    from facility.scenario import load_scenario

    scn = load_scenario(_child(jt_pair, "arm:\n  joints: flexible\n  stiffness_Nm_per_rad: [1e4, 1e4, 1e4, 5e3, 5e3, 5e3, 5E+3]\n",
                               name="sci.yaml"))
    assert scn.arm.stiffness_Nm_per_rad == (1e4, 1e4, 1e4, 5e3, 5e3, 5e3, 5e3)
