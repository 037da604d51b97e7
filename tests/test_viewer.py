"""The rerun viewer: what run.rrd holds, read back with rerun's own reader.

Invariants, not snapshots: the body transforms the viewer logs must agree with what the
plant and the flight software recorded independently (Pinocchio's tool pose, the
satellite pose, the pose where the KUKA held the LWR base), at the decimated rate, and
the plots must hold one sample per cycle. Overhead is measured, not tested (timing is
flaky): see the viewer's module docstring and the benchmark command in its report.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections import defaultdict
from pathlib import Path

import mujoco
import numpy as np
import pytest
import rerun as rr
from helpers import SCENARIO_DIR
from rerun.chunk import RrdReader

from controllers.trajectory import euler321_to_matrix
from facility.build import build
from facility.errors import FacilityError
from facility.run import run_scenario
from facility.scenario import load_scenario
from facility.trace import TraceRecorder, read_trace, trace_columns
from facility.viewer import (
    RRD_NAME,
    RunViewer,
    SceneMirror,
    body_entity_paths,
    euler321_from_quat_wxyz,
    joint_columns,
)

STRIDE = 20  # 50 Hz of the default decimate_hz at dt = 1 ms


def _scenario(name: str, duration_s: float):
    return load_scenario(SCENARIO_DIR / name).model_copy(update={"duration_s": duration_s})


def read_rrd(path: Path) -> tuple[dict[str, dict[str, np.ndarray]], set[str]]:
    """Temporal data per entity ({component: values sorted by time, "t_ns": times}) and
    the entities holding static data, from the recording store of ``path``."""
    parts: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    static: set[str] = set()
    for chunk in RrdReader(path).store().stream():
        if chunk.is_static:
            static.add(chunk.entity_path)
            continue
        rb = chunk.to_record_batch()
        for name in rb.schema.names:
            if name == "sim_time":
                parts[chunk.entity_path]["t_ns"].append(rb.column(name).cast("int64").to_numpy())
            elif name not in ("log_time", "log_tick") and not name.startswith("rerun.controls"):  # log(): own timelines
                values = rb.column(name).to_pylist()
                text = name.startswith("TextLog:")
                parts[chunk.entity_path][name].append(np.array(values, dtype=object if text else float))
    temporal = {}
    for entity, cols in parts.items():
        t = np.concatenate(cols.pop("t_ns"))
        order = np.argsort(t, kind="stable")
        temporal[entity] = {"t_ns": t[order], **{c: np.concatenate(v)[order] for c, v in cols.items()}}
    return temporal, static


def _pose(entity: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 3) and rotation matrices (n, 3, 3) of logged Transform3Ds."""
    pos = entity["Transform3D:translation"].reshape(-1, 3)
    quat_xyzw = entity["Transform3D:quaternion"].reshape(-1, 4)
    rot = np.empty((len(pos), 9))
    for i, q in enumerate(quat_xyzw[:, [3, 0, 1, 2]]):  # rerun xyzw -> MuJoCo wxyz
        mujoco.mju_quat2Mat(rot[i], q / np.linalg.norm(q))
    return pos, rot.reshape(-1, 3, 3)


def _rot_wxyz(quat: np.ndarray) -> np.ndarray:
    out = np.empty((len(quat), 9))
    for i, q in enumerate(quat):
        mujoco.mju_quat2Mat(out[i], q)
    return out.reshape(-1, 3, 3)


def _cols(trace: dict, prefix: str, axes: str) -> np.ndarray:
    return np.column_stack([trace[f"{prefix}_{a}"] for a in axes])


@pytest.fixture(scope="module")
def facility_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("viewer_facility")
    # 2.5 s: the move starts at t = 1 s, so the satellite, and the KUKA with it, moves.
    summary = run_scenario(_scenario("paper_hil_jt.yaml", 2.5), out, viewer_mode="save")
    assert summary["status"] == "ok"
    temporal, static = read_rrd(out / RRD_NAME)
    trace, _ = read_trace(out)
    return out, summary, temporal, static, trace


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("viewer_reference")
    summary = run_scenario(_scenario("paper_sim_jt.yaml", 1.0), out, viewer_mode="save")
    assert summary["status"] == "ok"
    temporal, static = read_rrd(out / RRD_NAME)
    trace, _ = read_trace(out)
    return out, summary, temporal, static, trace


FACILITY_BODIES = ["/lab/kuka/kuka_link1", "/lab/kuka/kuka_link6", "/lab/adapter", "/lab/lwr/lwr_base",
                   "/lab/lwr/link_7", "/inertial/satellite", "/inertial/lwr/lwr_base", "/inertial/lwr/link_7"]
SERIES = ["/plots/tracking/err_pos_mm", "/plots/tracking/err_ori_deg", "/plots/base/pos_mm",
          "/plots/base/euler321_deg", "/plots/joints/tau_cmd_Nm"]
EMULATION = ["/plots/emulation/base_pos_err_mm", "/plots/emulation/base_ori_err_deg"]


def test_facility_rrd_has_body_transforms_at_the_decimated_rate(facility_run):
    _, summary, temporal, _, _ = facility_run
    steps = summary["steps"]
    expected_t = np.arange(0, steps, STRIDE) * 1_000_000  # ns
    for body in FACILITY_BODIES:
        assert body in temporal, sorted(temporal)
        np.testing.assert_array_equal(temporal[body]["t_ns"], expected_t, err_msg=body)
        # one instance per row: (rows, instances, components)
        assert temporal[body]["Transform3D:translation"].shape == (len(expected_t), 1, 3)
        assert temporal[body]["Transform3D:quaternion"].shape == (len(expected_t), 1, 4)


def test_facility_rrd_has_every_plot_at_every_cycle(facility_run):
    _, summary, temporal, _, trace = facility_run
    steps = summary["steps"]
    widths = {"/plots/joints/tau_cmd_Nm": 7, "/plots/emulation/base_pos_err_mm": 1,
              "/plots/emulation/base_ori_err_deg": 1}
    for entity in SERIES + EMULATION:
        assert entity in temporal, sorted(temporal)
        np.testing.assert_array_equal(temporal[entity]["t_ns"], np.arange(steps) * 1_000_000, err_msg=entity)
        assert temporal[entity]["Scalars:scalars"].shape == (steps, widths.get(entity, 3)), entity
    np.testing.assert_allclose(temporal["/plots/tracking/err_pos_mm"]["Scalars:scalars"],
                               _cols(trace, "err_pos", "xyz") * 1e3)
    emu = np.linalg.norm(_cols(trace, "lab_base_pos", "xyz") - _cols(trace, "base_pos", "xyz"), axis=1) * 1e3
    np.testing.assert_allclose(temporal["/plots/emulation/base_pos_err_mm"]["Scalars:scalars"][:, 0], emu)


def test_facility_rrd_has_the_shapes_and_a_blueprint(facility_run):
    out, _, _, static, _ = facility_run
    for entity in ["/lab/world/box", "/lab/kuka/kuka_base/box", "/lab/kuka/kuka_link2/capsule",
                   "/lab/adapter/cylinder", "/lab/lwr/link_6/ellipsoid", "/lab/target/mockup/box",
                   "/inertial/satellite/box", "/inertial/lwr/link_1/capsule"]:
        assert entity in static, sorted(static)
    assert RrdReader(out / RRD_NAME).blueprints(), "no default blueprint in run.rrd"


def test_inertial_arm_matches_the_flight_software_tool_pose(facility_run):
    """The display servicer's link 7 (tool site at its origin) is where Pinocchio put the tool."""
    _, _, temporal, _, trace = facility_run
    k = np.arange(0, len(trace["t_s"]), STRIDE)
    pos, rot = _pose(temporal["/inertial/lwr/link_7"])
    np.testing.assert_allclose(pos, _cols(trace, "ee_pos", "xyz")[k], atol=2e-6)
    np.testing.assert_allclose(rot, _rot_wxyz(_cols(trace, "ee_quat", "wxyz")[k]), atol=2e-6)
    sat_pos, sat_rot = _pose(temporal["/inertial/satellite"])
    np.testing.assert_allclose(sat_pos, _cols(trace, "base_pos", "xyz")[k], atol=1e-6)
    np.testing.assert_allclose(sat_rot, _rot_wxyz(_cols(trace, "base_quat", "wxyz")[k]), atol=1e-6)


def test_lab_lwr_base_follows_the_kuka_as_the_plant_recorded(facility_run):
    """T_lab_lwrbase(t) T_mount^-1 lab_base(t)^-1 is the fixed lab-to-inertial map: the
    displayed KUKA (from kuka_q) holds the LWR base where the plant measured it."""
    _, _, temporal, _, trace = facility_run
    k = np.arange(0, len(trace["t_s"]), STRIDE)
    pos, rot = _pose(temporal["/lab/lwr/lwr_base"])
    lab_rot = _rot_wxyz(_cols(trace, "lab_base_quat", "wxyz")[k])
    lab_pos = _cols(trace, "lab_base_pos", "xyz")[k]
    mount = np.array([0.0, 0.0, 0.59])  # the scenario's default mount: +z face, axes aligned
    # T_lab_inertial = T_lab_lwrbase T_mount^-1 T_inertial_sat^-1 (rotation and translation).
    r_li = rot @ np.transpose(lab_rot, (0, 2, 1))
    p_li = pos - np.einsum("nij,j->ni", rot, mount) - np.einsum("nij,nj->ni", r_li, lab_pos)
    tol_m = 1e-5  # float32 storage of ~2 m coordinates: ~2e-7 m
    assert np.ptp(p_li, axis=0).max() < tol_m, np.ptp(p_li, axis=0)
    assert np.abs(r_li - r_li[0]).max() < 1e-5
    # ...and the check can fail: the KUKA moved the base ~0.9 mm by t = 2.5 s, 90x tol_m.
    assert np.ptp(pos, axis=0).max() > 20 * tol_m


def test_reference_run_shows_the_servicer_in_the_inertial_frame(reference_run):
    _, summary, temporal, static, trace = reference_run
    assert not any(e.startswith("/lab") for e in list(temporal) + list(static))
    assert not any(e.startswith("/plots/emulation") for e in temporal)
    for entity in SERIES:
        assert len(temporal[entity]["t_ns"]) == summary["steps"], entity
    k = np.arange(0, summary["steps"], STRIDE)
    pos, _ = _pose(temporal["/inertial/satellite"])
    np.testing.assert_allclose(pos, _cols(trace, "base_pos", "xyz")[k], atol=1e-6)
    tool, _ = _pose(temporal["/inertial/lwr/link_7"])
    np.testing.assert_allclose(tool, _cols(trace, "ee_pos", "xyz")[k], atol=2e-6)


def test_euler321_inverts_the_trajectory_convention(rng):
    angles = rng.uniform([-np.pi, -1.5, -np.pi], [np.pi, 1.5, np.pi], size=(50, 3))
    quats = np.empty((50, 4))
    for i, (psi, theta, phi) in enumerate(angles):
        mujoco.mju_mat2Quat(quats[i], euler321_to_matrix(psi, theta, phi).ravel())
    np.testing.assert_allclose(euler321_from_quat_wxyz(quats), angles, atol=1e-9)


def test_every_lab_joint_is_posed_from_the_trace():
    setup = build(_scenario("paper_hil_jt.yaml", 0.1))
    plant = setup.plant
    columns = trace_columns(True, plant.extra_channels())
    adr, idx = joint_columns(plant.model, columns)
    assert sorted(adr) == list(range(plant.model.nq))
    names = {columns[i] for i in idx}
    assert {f"kuka_q_{i}" for i in range(1, 7)} | {f"theta_{i}" for i in range(1, 8)} <= names


def test_every_visual_geom_type_becomes_a_static_shape(tmp_path):
    m = mujoco.MjModel.from_xml_string("""
    <mujoco><asset><mesh name="tet" vertex="0 0 0  1 0 0  0 1 0  0 0 1"/></asset>
      <worldbody><geom type="plane" size="2 3 0.1"/>
        <body name="b" pos="1 0 0">
          <geom type="box" size="0.1 0.2 0.3"/>
          <geom type="capsule" size="0.1" fromto="0 0 0  0 0 1"/>
          <geom type="cylinder" size="0.2 0.4"/>
          <geom type="sphere" size="0.3"/>
          <geom type="ellipsoid" size="0.1 0.2 0.3"/>
          <geom type="mesh" mesh="tet"/>
          <geom type="sphere" size="0.5" group="3"/>
        </body></worldbody></mujoco>""")
    rec = rr.RecordingStream("test_viewer")
    rec.set_sinks(rr.FileSink(str(tmp_path / "s.rrd")))
    SceneMirror("s", m, []).log_static(rec)
    rec.flush()
    rec.disconnect()
    static = {c.entity_path: c.to_record_batch() for c in RrdReader(tmp_path / "s.rrd").store().stream() if c.is_static}
    for entity in ["/s/world/box", "/s/b/box", "/s/b/capsule", "/s/b/cylinder", "/s/b/ellipsoid", "/s/b/mesh_0"]:
        assert entity in static, sorted(static)
    # rerun's capsule starts at its translation and runs +z for its length; MuJoCo's is centred.
    cap = static["/s/b/capsule"]
    start = np.array(cap.column("Capsules3D:translations").to_pylist()[0][0])
    (length,) = cap.column("Capsules3D:lengths").to_pylist()[0]
    x, y, z, w = cap.column("Capsules3D:quaternions").to_pylist()[0][0]
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, np.array([w, x, y, z]))
    end = start + rot.reshape(3, 3) @ [0.0, 0.0, length]
    ends = sorted([tuple(np.round(start, 6) + 0.0), tuple(np.round(end, 6) + 0.0)], key=lambda p: p[2])
    np.testing.assert_allclose(ends, [[0, 0, 0], [0, 0, 1]], atol=1e-6)  # fromto "0 0 0  0 0 1"
    # the sphere of group 3 (collision) is not shown: one ellipsoid each for the sphere and the ellipsoid
    half = np.array(static["/s/b/ellipsoid"].column("Ellipsoids3D:half_sizes").to_pylist()[0])
    np.testing.assert_allclose(half, [[0.3, 0.3, 0.3], [0.1, 0.2, 0.3]], rtol=1e-6)
    # the plane is a flat box whose top face lies on the plane
    floor = static["/s/world/box"]
    np.testing.assert_allclose(floor.column("Boxes3D:half_sizes").to_pylist()[0][0][:2], [2, 3])
    assert floor.column("Boxes3D:centers").to_pylist()[0][0][2] < 0


def test_body_paths_escape_a_name_that_is_another_bodys_prefix():
    m = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="a"><geom size="0.1"/><body name="a/b"><geom size="0.1"/>'
        "</body></body></worldbody></mujoco>")
    assert body_entity_paths(m, "s") == ["s/world", "s/a", "s/a.b"]


def test_cli_run_mentions_run_rrd_and_none_writes_none(tmp_path):
    def run(out, *extra):
        return subprocess.run([sys.executable, "-m", "facility.cli", "run", str(SCENARIO_DIR / "paper_sim_jt.yaml"),
                               "--set", "duration_s=0.3", "--out", str(out), *extra],
                              capture_output=True, text=True, timeout=120)
    proc = run(tmp_path / "save")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "save" / RRD_NAME).is_file()
    assert str(tmp_path / "save" / RRD_NAME) in proc.stdout
    proc = run(tmp_path / "none", "--viewer", "none")
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "none" / RRD_NAME).exists()


def test_cli_spawn_without_a_display_is_one_clear_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-m", "facility.cli", "run", str(SCENARIO_DIR / "paper_sim_jt.yaml"),
                           "--set", "duration_s=0.1", "--out", str(tmp_path), "--viewer", "spawn"],
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == FacilityError.exit_code
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "needs a display" in lines[0], proc.stderr


def test_web_mode_serves_on_localhost_and_stops_its_server(tmp_path):
    setup = build(_scenario("paper_sim_jt.yaml", 0.1))
    columns = trace_columns(False, setup.plant.extra_channels())
    viewer = RunViewer("web", tmp_path, setup.plant, columns, linger=False)
    try:
        assert viewer.url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(viewer.url, timeout=10) as page:
            assert page.status == 200 and b"Rerun" in page.read()
    finally:
        viewer.finish(TraceRecorder(columns, None))
    web_port = int(viewer.url.split(":")[2].split("/")[0])
    with socket.socket() as s:
        assert s.connect_ex(("127.0.0.1", web_port)) != 0, "the web viewer server outlived finish()"
    assert (tmp_path / RRD_NAME).is_file()


def test_in_process_mode_writes_the_same_recording(tmp_path):
    """The worker process and the in-process path share ViewerCore: same entities, same rows."""
    scn = _scenario("paper_sim_jt.yaml", 0.5)
    setup = build(scn)
    columns = trace_columns(False, setup.plant.extra_channels())
    rec = TraceRecorder(columns, None)
    viewer = RunViewer("save", tmp_path, setup.plant, columns, in_process=True)
    rows = np.zeros((500, len(columns)))
    rows[:, columns.index("t_s")] = np.arange(500) * 1e-3
    rows[:, columns.index("base_quat_w")] = 1.0
    for i in range(0, 500, 100):
        for r in rows[i:i + 100]:
            rec.row()[:] = r
        viewer.on_block(rec, i + 100)
    viewer.finish(rec)
    temporal, _ = read_rrd(tmp_path / RRD_NAME)
    assert len(temporal["/plots/joints/tau_cmd_Nm"]["t_ns"]) == 500
    assert len(temporal["/inertial/lwr/link_7"]["t_ns"]) == 500 // STRIDE


def test_unknown_mode_names_the_choices():
    with pytest.raises(FacilityError, match="choose one of"):
        RunViewer("movie")


def test_a_safety_stop_is_logged_in_the_recording_at_its_time(tmp_path):
    scn = load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml", {"duration_s": 2.0, "safety.max_tracking_error_m": 5e-5})
    summary = run_scenario(scn, tmp_path, viewer_mode="save", handle_sigint=False)
    stop = summary["safety_stop"]
    texts, times = [], []
    for chunk in RrdReader(tmp_path / RRD_NAME).store().stream():
        if chunk.entity_path.strip("/") == "events" and not chunk.is_static:
            rb = chunk.to_record_batch()
            texts += [t for row in rb.column("TextLog:text").to_pylist() for t in (row if isinstance(row, list) else [row])]
            times += rb.column("sim_time").cast("int64").to_pylist()
    assert len(texts) == 1 and texts[0].startswith("SAFETY STOP [tracking_position]")
    assert times[0] == round(stop["t_s"] * 1e9)


def _start_web_run(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "facility.cli", "run", str(SCENARIO_DIR / "paper_sim_jt.yaml"),
                             "--viewer", "web", "--out", str(out), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _read_until(proc: subprocess.Popen, needle: bytes, timeout_s: float) -> bytes:
    """stderr of ``proc`` until ``needle`` appears (or the process ends / the time is up)."""
    os.set_blocking(proc.stderr.fileno(), False)
    text, deadline = b"", time.monotonic() + timeout_s
    while needle not in text and time.monotonic() < deadline and proc.poll() is None:
        text += proc.stderr.read() or b""
        time.sleep(0.02)
    return text


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_web_run_is_complete_while_serving_and_one_signal_exits(tmp_path, sig):
    out = tmp_path / "run"
    proc = _start_web_run(out, "--set", "duration_s=0.3")
    try:
        err = _read_until(proc, b"still serving", 120)
        assert b"still serving" in err, err.decode(errors="replace")
        # While the viewer still serves, the run folder is complete under its final name.
        assert sorted(p.name for p in tmp_path.iterdir()) == ["run"], "a partial folder is left"
        trace, _ = read_trace(out)
        assert len(trace["t_s"]) == 300
        temporal, _ = read_rrd(out / RRD_NAME)  # run.rrd readable: its stream was closed
        assert len(temporal["/plots/joints/tau_cmd_Nm"]["t_ns"]) == 300
        serving = [ln for ln in err.decode().replace("\r", "\n").splitlines() if "still serving" in ln]
        assert serving and serving[0].startswith("rerun web viewer: http://127.0.0.1:")  # a line of its own
        t0 = time.monotonic()
        proc.send_signal(sig)
        rc = proc.wait(timeout=10)  # a run that needed a second signal would hang here until killed
        # The exit waits up to run_viewer._SERVE_CLOSE_S (1 s) for the worker, then tears the
        # interpreter down: ~1.2 s on an idle 2-core VM, 3.1 s seen at load average 13.
        assert time.monotonic() - t0 < 5.0
        assert rc == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_web_run_interrupted_during_the_run_exits_without_serving(tmp_path):
    """`timeout -s INT` on a paced web run: the signal ends the run; no second one needed."""
    out = tmp_path / "run"
    proc = _start_web_run(out, "--paced", "--set", "duration_s=30")
    try:
        err = _read_until(proc, b"rerun web viewer:", 120)
        assert b"rerun web viewer:" in err, err.decode(errors="replace")
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=30)
        err += proc.stderr.read() or b""
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == 0, err.decode(errors="replace")
    assert b"still serving" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and 0 < summary["steps"] < 30_000
    assert len(read_rrd(out / RRD_NAME)[0]["/plots/joints/tau_cmd_Nm"]["t_ns"]) == summary["steps"]


def test_live_stream_plots_minmax_bins_while_run_rrd_keeps_every_cycle(tmp_path):
    """ViewerCore routes every row to run.rrd and 100 Hz min/max bins to the live stream."""
    from facility.viewer.core import ViewerCore, ViewerSpec
    from facility.viewer.display_model import scene_specs

    setup = build(_scenario("paper_sim_jt.yaml", 1.0))
    columns = trace_columns(False, setup.plant.extra_channels())
    spec = ViewerSpec("save", tmp_path, columns, scene_specs(setup.plant), 1e-3, 50.0, 0.25, 16, live_plot_hz=100.0,
                      live_transform_hz=20.0)
    core = ViewerCore(spec)
    live = rr.RecordingStream("oos_facility_test")
    live.set_sinks(rr.FileSink(str(tmp_path / "live.rrd")))
    core.sink.live_rec = live  # what a web viewer would get, into a file
    n = 1000
    rows = np.zeros((n, len(columns)))
    rows[:, columns.index("t_s")] = np.arange(n) * 1e-3
    rows[:, columns.index("base_quat_w")] = 1.0
    tau = np.sin(np.arange(n) * 0.05)
    tau[333] = 50.0  # a one-cycle spike
    rows[:, columns.index("tau_cmd_3")] = tau
    for i in range(0, n, 70):  # blocks not aligned with the bins
        core.add_rows(rows[i:i + 70])
    core.finish()
    core.close()
    full, _ = read_rrd(tmp_path / RRD_NAME)
    dec, _ = read_rrd(tmp_path / "live.rrd")
    key = "Scalars:scalars"
    assert len(full["/plots/joints/tau_cmd_Nm"]["t_ns"]) == n
    t_live = dec["/plots/joints/tau_cmd_Nm"]["t_ns"]
    assert len(t_live) <= 2 * (n // 10) + 8  # two per 10 ms bin (+ bins cut by a send)
    tau_live = dec["/plots/joints/tau_cmd_Nm"][key].reshape(len(t_live), 7)[:, 2]
    assert tau_live.max() == 50.0 and tau_live.min() == pytest.approx(tau.min())
    spike_t = t_live[np.argmax(tau_live)] * 1e-9
    assert 0.330 <= spike_t <= 0.339  # inside the spike's bin
    assert len(full["/inertial/lwr/link_7"]["t_ns"]) == n // STRIDE  # run.rrd: the bodies at 50 Hz
    t_body = dec["/inertial/lwr/link_7"]["t_ns"]
    assert len(t_body) == n // 50 and np.all(t_body % 50_000_000 == 0)  # live: 20 Hz, on the 50 ms grid


# ---------------------------------------------------------------- contact (issue 12)
FORCE, TORQUE = ("fx", "fy", "fz"), ("tx", "ty", "tz")

@pytest.fixture(scope="module")
def contact_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("viewer_contact")
    scn = _scenario("contact_push_sim.yaml", 3.5)  # the probe meets the plate at ~2.67 s
    summary = run_scenario(scn, out, viewer_mode="save")
    assert summary["status"] == "ok"
    temporal, static = read_rrd(out / RRD_NAME)
    trace, _ = read_trace(out)
    return scn, summary, temporal, static, trace


@pytest.fixture(scope="module")
def pushed_facility_run(tmp_path_factory):
    """hil_jt_tool_push with its 5 N push (inertial +x) moved to 0.3-0.7 s."""
    out = tmp_path_factory.mktemp("viewer_push")
    push = [{"type": "ee_wrench", "t_s": 0.3, "duration_s": 0.4, "force_N": [5.0, 0.0, 0.0]}]
    scn = load_scenario(SCENARIO_DIR / "hil_jt_tool_push.yaml", {"duration_s": 1.0, "faults": push})
    summary = run_scenario(scn, out, viewer_mode="save")
    assert summary["status"] == "ok"
    temporal, static = read_rrd(out / RRD_NAME)
    trace, _ = read_trace(out)
    return scn, summary, temporal, static, trace


def test_client_moves_in_the_inertial_view_as_recorded(contact_run):
    scn, summary, temporal, static, trace = contact_run
    k = np.arange(0, summary["steps"], STRIDE)
    pos, rot = _pose(temporal["/inertial/client"])
    np.testing.assert_allclose(pos, _cols(trace, "client_pos", "xyz")[k], atol=2e-6)
    np.testing.assert_allclose(rot, _rot_wxyz(_cols(trace, "client_quat", "wxyz")[k]), atol=2e-6)
    assert np.ptp(pos[:, 0]) > 1e-4  # pushed: the check would see a client left where it started
    assert {"/inertial/client/box", "/inertial/client/capsule"} <= static  # body + plate, handle


def test_contact_arrow_starts_at_the_probe_on_the_plate_and_points_out_of_it(contact_run):
    """The arrow, from ee_pos/ee_quat and contact_*, checked against the client's own pose:
    in contact its origin (the probe centre) is one probe radius in front of the plate's
    face, and the force on the tool points out of the plate (-x of the client)."""
    from facility.viewer.arrows import ARROW_M_PER_N

    scn, summary, temporal, static, trace = contact_run
    arrows = temporal["/inertial/forces/contact_force"]
    k = np.arange(0, summary["steps"], STRIDE)
    np.testing.assert_array_equal(arrows["t_ns"], k * 1_000_000)
    origin, vec = arrows["Arrows3D:origins"][:, 0], arrows["Arrows3D:vectors"][:, 0]
    np.testing.assert_allclose(np.linalg.norm(vec, axis=1),
                               np.linalg.norm(_cols(trace, "contact", FORCE)[k], axis=1) * ARROW_M_PER_N, atol=1e-6)
    touching = (trace["in_contact"][k] > 0.5) & (np.linalg.norm(vec, axis=1) > 1.0 * ARROW_M_PER_N)
    assert touching.sum() >= 5, touching.sum()
    c_rot = _rot_wxyz(_cols(trace, "client_quat", "wxyz")[k][touching])
    local = np.einsum("nji,nj->ni", c_rot, origin[touching] - _cols(trace, "client_pos", "xyz")[k][touching])
    client = scn.client.params()
    face_x = client.plate_pos_m[0] - client.plate_half_m[0]
    np.testing.assert_allclose(local[:, 0], face_x - scn.arm.tool.probe_radius_m, atol=1e-3)  # mm penetration
    assert np.all(np.abs(local[:, 1:] - np.asarray(client.plate_pos_m[1:])) < client.plate_half_m[1])  # on the plate
    normal_part = np.einsum("nij,nj->ni", np.transpose(c_rot, (0, 2, 1)), vec[touching])[:, 0]
    assert np.all(normal_part < 0), normal_part


def test_contact_plots_and_events_hold_the_trace(contact_run):
    _, summary, temporal, _, trace = contact_run
    steps = summary["steps"]
    np.testing.assert_allclose(temporal["/plots/ft/contact/force_N"]["Scalars:scalars"], _cols(trace, "contact", FORCE))
    np.testing.assert_allclose(temporal["/plots/ft/contact/torque_Nm"]["Scalars:scalars"], _cols(trace, "contact", TORQUE))
    state = temporal["/plots/contact/state"]["Scalars:scalars"]
    np.testing.assert_array_equal(state, np.column_stack([trace["in_contact"], trace["gripper_closed"]]))
    np.testing.assert_allclose(temporal["/plots/client/linvel_mmps"]["Scalars:scalars"],
                               _cols(trace, "client_linvel", "xyz") * 1e3)
    assert len(temporal["/plots/client/angvel_degps"]["t_ns"]) == steps
    events = temporal["/events/contact"]
    first = int(np.flatnonzero(trace["in_contact"] > 0.5)[0])
    assert events["TextLog:text"][0, 0] == f"contact begins at t={trace['t_s'][first]:.3f} s"
    assert events["t_ns"][0] == round(trace["t_s"][first] * 1e9)


def test_facility_arrows_in_both_views_show_the_push(pushed_facility_run):
    """The truth arrow is the 5 N push (inertial +x) in the inertial view; in the lab and the
    inertial view each arrow, taken back to the tool frame with that view's tool-body pose,
    is the trace's force; the compensated reading's arrow agrees with the truth's."""
    from facility.viewer.arrows import ARROW_M_PER_N

    scn, summary, temporal, _, trace = pushed_facility_run
    k = np.arange(0, summary["steps"], STRIDE)
    t = trace["t_s"][k]
    inside = (t > 0.32) & (t < 0.68)  # clear of the push's edges (the F/T columns lag one cycle)
    truth = temporal["/inertial/forces/contact_force"]["Arrows3D:vectors"][:, 0]
    np.testing.assert_allclose(truth[inside], np.tile([5.0 * ARROW_M_PER_N, 0, 0], (inside.sum(), 1)), atol=1e-4)
    assert np.abs(truth[~((t > 0.29) & (t < 0.71))]).max() < 1e-9  # no push, no arrow
    for view in ("inertial", "lab"):
        body_pos, body_rot = _pose(temporal[f"/{view}/lwr/tool_body"])
        for stem in ("contact", "ft_comp"):
            a = temporal[f"/{view}/forces/{stem}_force"]
            local = np.einsum("nji,nj->ni", body_rot, a["Arrows3D:vectors"][:, 0]) / ARROW_M_PER_N
            np.testing.assert_allclose(local, _cols(trace, stem, FORCE)[k], atol=2e-4, err_msg=f"{view} {stem}")
            np.testing.assert_allclose(a["Arrows3D:origins"][:, 0], body_pos, atol=2e-5)  # no probe: the flange
    comp = temporal["/inertial/forces/ft_comp_force"]["Arrows3D:vectors"][:, 0]
    assert np.abs(comp[inside] - truth[inside]).max() < 0.2 * ARROW_M_PER_N  # within 0.2 N


def test_facility_ft_plots_per_sensor(pushed_facility_run):
    _, summary, temporal, _, trace = pushed_facility_run
    for stem in ("ft_wrist", "ft_comp", "contact"):
        np.testing.assert_allclose(temporal[f"/plots/ft/{stem}/force_N"]["Scalars:scalars"], _cols(trace, stem, FORCE))
        np.testing.assert_allclose(temporal[f"/plots/ft/{stem}/torque_Nm"]["Scalars:scalars"], _cols(trace, stem, TORQUE))
    assert "/plots/contact/state" in temporal  # in_contact (the wrist sensor's truth columns)


def test_paper_runs_have_no_contact_entities(facility_run, reference_run):
    for _, _, temporal, static, _ in (facility_run, reference_run):
        names = list(temporal) + list(static)
        assert not [e for e in names if "/forces/" in e or e.startswith(("/plots/ft", "/plots/contact", "/plots/client",
                                                                           "/events/contact", "/inertial/client"))]


def test_a_second_robot_under_its_own_prefix_is_posed_from_its_columns():
    """Another instance of the KUKA ("client_kuka/kuka_a1"..) reads client_kuka_q_*; the
    servicer's KUKA keeps kuka_q_*; the client's free joint reads client_pos/quat."""
    m = mujoco.MjModel.from_xml_string("""
    <mujoco><worldbody>
      <body name="kuka/kuka_link1"><joint name="kuka/kuka_a1" axis="0 0 1"/><geom size="0.1"/></body>
      <body name="client_kuka/kuka_link1"><joint name="client_kuka/kuka_a1" axis="0 0 1"/><geom size="0.1"/></body>
      <body name="client"><freejoint name="client_free"/><geom size="0.1"/></body>
    </worldbody></mujoco>""")
    cols = ["t_s", "kuka_q_1", "client_kuka_q_1"] + [f"client_pos_{a}" for a in "xyz"] + [f"client_quat_{a}" for a in "wxyz"]
    adr, idx = joint_columns(m, cols)
    assert dict(zip(adr.tolist(), [cols[i] for i in idx])) == {
        0: "kuka_q_1", 1: "client_kuka_q_1", 2: "client_pos_x", 3: "client_pos_y", 4: "client_pos_z",
        5: "client_quat_w", 6: "client_quat_x", 7: "client_quat_y", 8: "client_quat_z"}
    assert body_entity_paths(m, "lab")[1:3] == ["lab/kuka/kuka_link1", "lab/client_kuka/kuka_link1"]


@pytest.fixture(scope="module")
def facility_contact_run(tmp_path_factory):
    """contact_push_hil (the facility's client robot) to 3.3 s: the probe meets the mockup at ~3.03 s."""
    out = tmp_path_factory.mktemp("viewer_contact_hil")
    scn = _scenario("contact_push_hil.yaml", 3.3)
    summary = run_scenario(scn, out, viewer_mode="save")
    assert summary["status"] == "ok"
    temporal, static = read_rrd(out / RRD_NAME)
    trace, _ = read_trace(out)
    return scn, summary, temporal, static, trace


def test_facility_lab_shows_the_client_robot_and_the_probe_on_the_mockup_plate(facility_contact_run):
    """In the lab, two kinematic chains posed from their own joint columns (the LWR on the
    servicer's KUKA, the mockup on the client's KUKA) must put the probe's centre (the
    contact arrow's origin) one probe radius in front of the mockup plate's face."""
    from facility.client.model import PLATE_GEOM

    scn, summary, temporal, static, trace = facility_contact_run
    assert {"/lab/client_kuka/kuka_link6", "/lab/client", "/inertial/client"} <= set(temporal)
    assert {"/lab/client_kuka/kuka_base/box", "/lab/client/box"} <= static
    k = np.arange(0, summary["steps"], STRIDE)
    pos, rot = _pose(temporal["/inertial/client"])
    np.testing.assert_allclose(pos, _cols(trace, "client_pos", "xyz")[k], atol=2e-6)  # the virtual client
    plant = build(scn).plant
    g = plant.model.geom(PLATE_GEOM)
    assert plant.model.body(int(g.bodyid[0])).name == "client"
    arrows = temporal["/lab/forces/contact_force"]
    touching = (trace["in_contact"][k] > 0.5) & (np.linalg.norm(_cols(trace, "contact", FORCE)[k], axis=1) > 1.0)
    assert touching.sum() >= 3, touching.sum()
    body_pos, body_rot = _pose(temporal["/lab/client"])
    origin = arrows["Arrows3D:origins"][:, 0][touching]
    local = np.einsum("nji,nj->ni", body_rot[touching], origin - body_pos[touching]) - g.pos
    np.testing.assert_allclose(local[:, 0], -g.size[0] - scn.arm.tool.probe_radius_m, atol=1.5e-3)
    assert np.all(np.abs(local[:, 1:]) < g.size[1:])


def test_facility_contact_tab_has_both_flange_sensors_and_the_client_emulation_error(facility_contact_run):
    _, summary, temporal, _, trace = facility_contact_run
    for stem in ("ft_wrist", "ft_comp", "contact", "ft_client", "ft_client_comp", "contact_client"):
        np.testing.assert_allclose(temporal[f"/plots/ft/{stem}/force_N"]["Scalars:scalars"], _cols(trace, stem, FORCE))
    err = np.linalg.norm(_cols(trace, "lab_client_pos", "xyz") - _cols(trace, "client_pos", "xyz"), axis=1) * 1e3
    np.testing.assert_allclose(temporal["/plots/client/emulation_pos_err_mm"]["Scalars:scalars"][:, 0], err)
    assert err.max() < 1.0  # mm: the client robot renders the virtual client
