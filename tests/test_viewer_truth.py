"""The orbit truth's ghost in the viewer (facility/viewer/ghost.py), read back with rerun's own reader.

``facility run`` on the facility plant writes RUN/truth/ghost.rrd after the truth: a second
file of the run's recording. Checked against the two traces on disk (independently read
with pyarrow), not against a snapshot: the ghost's recording id is run.rrd's, its satellite
poses are the truth's base_pos/base_quat rows, its difference plots are facility minus
truth at the same instants; with ``--no-truth`` nothing is written and the layout has no
truth views; the facility run's trace and summary are the same with and without the ghost.
"""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers import SCENARIO_DIR
from rerun.chunk import RrdReader
from test_viewer import read_rrd

from facility.cli import main
from facility.viewer import RRD_NAME
from facility.viewer.ghost import GHOST_NAME

DURATION = "duration_s=2"  # the move starts at t = 1 s: the base moves ~40 um in the last second
STRIDE = 20  # run.rrd's 3D rate: 50 Hz at dt = 1 ms (RunViewer's decimate_hz)
XYZ = ("x", "y", "z")


def _run(out: Path, *extra: str) -> int:
    return main(["run", str(SCENARIO_DIR / "paper_hil_jt.yaml"), "--out", str(out), "--set", DURATION, *extra])


def _trace(folder: Path) -> dict[str, np.ndarray]:
    t = pq.read_table(folder / "trace.parquet")
    return {c: t.column(c).to_numpy() for c in t.column_names}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("viewer_truth")
    codes = {name: _run(root / name, *extra) for name, extra in
             (("ghost", ()), ("no_viewer", ("--viewer", "none")), ("no_truth", ("--no-truth",)))}
    assert codes == {"ghost": 0, "no_viewer": 0, "no_truth": 0}
    return root


def test_ghost_is_a_second_file_of_the_runs_recording(runs):
    out = runs / "ghost"
    ghost = out / "truth" / GHOST_NAME
    assert ghost.is_file()
    run_recs, ghost_recs = RrdReader(out / RRD_NAME).recordings(), RrdReader(ghost).recordings()
    assert len(run_recs) == len(ghost_recs) == 1
    assert (ghost_recs[0].application_id, ghost_recs[0].recording_id) == \
        (run_recs[0].application_id, run_recs[0].recording_id)
    assert not RrdReader(ghost).blueprints()  # the layout is run.rrd's (it has the truth's views)


def test_ghost_satellite_follows_the_truths_base(runs):
    out = runs / "ghost"
    temporal, static = read_rrd(out / "truth" / GHOST_NAME)
    truth = _trace(out / "truth")
    body = temporal["/inertial/truth/satellite"]
    t_ns = body["t_ns"]
    rows = np.rint(t_ns * 1e-9 / 1e-3).astype(int)  # the trace's row k is at t = k dt
    assert np.array_equal(rows, np.arange(0, len(truth["t_s"]), STRIDE))
    np.testing.assert_array_equal(t_ns, np.rint(truth["t_s"][rows] * 1e9).astype(np.int64))
    pos = body["Transform3D:translation"].reshape(-1, 3)
    want = np.column_stack([truth[f"base_pos_{a}"][rows] for a in XYZ])
    np.testing.assert_allclose(pos, want, rtol=1e-6, atol=1e-9)  # rerun stores float32
    assert np.ptp(want, axis=0).max() > 1e-5  # the base moved: not a trivially equal zero
    quat_xyzw = body["Transform3D:quaternion"].reshape(-1, 4)
    want_q = np.column_stack([truth[f"base_quat_{a}"][rows] for a in ("x", "y", "z", "w")])
    sign = np.sign(np.sum(quat_xyzw * want_q, axis=1, keepdims=True))  # q and -q are one attitude
    np.testing.assert_allclose(quat_xyzw * sign, want_q, rtol=0, atol=1e-6)
    assert {"/inertial/truth/satellite/box", "/inertial/truth/base_path"} <= static


def test_ghost_plots_are_facility_minus_truth_at_every_cycle(runs):
    out = runs / "ghost"
    temporal, _ = read_rrd(out / "truth" / GHOST_NAME)
    fac, truth = _trace(out), _trace(out / "truth")
    n = len(fac["t_s"])
    assert n == 2000 and len(truth["t_s"]) >= n
    for entity, stem, scale in (("/plots/truth/base_pos_mm", "base_pos", 1e3), ("/plots/truth/err_pos_mm", "err_pos", 1e3),
                                ("/plots/truth/err_ori_deg", "err_ori", np.rad2deg(1.0))):
        got = temporal[entity]
        np.testing.assert_array_equal(got["t_ns"], np.rint(fac["t_s"] * 1e9).astype(np.int64))
        want = np.column_stack([fac[f"{stem}_{a}"] - truth[f"{stem}_{a}"][:n] for a in XYZ]) * scale
        np.testing.assert_allclose(got["Scalars:scalars"].reshape(n, 3), want, rtol=1e-12, atol=1e-12)
    # The attitude difference, through MuJoCo's quaternion algebra (not the viewer's formula).
    angle = np.empty(n)
    for i in range(n):
        qa = np.array([fac[f"base_quat_{a}"][i] for a in "wxyz"])
        qb = np.array([truth[f"base_quat_{a}"][i] for a in "wxyz"])
        neg, dq, vel = np.empty(4), np.empty(4), np.empty(3)
        mujoco.mju_negQuat(neg, qa)
        mujoco.mju_mulQuat(dq, neg, qb)
        mujoco.mju_quat2Vel(vel, dq, 1.0)
        angle[i] = np.rad2deg(np.linalg.norm(vel))
    got = temporal["/plots/truth/base_ori_deg"]["Scalars:scalars"].reshape(n)
    np.testing.assert_allclose(got, angle, rtol=1e-6, atol=1e-9)


def test_no_truth_writes_no_ghost_and_no_truth_views(runs):
    out = runs / "no_truth"
    assert not (out / "truth").exists()
    assert (out / RRD_NAME).is_file()
    temporal, static = read_rrd(out / RRD_NAME)
    assert not [e for e in set(temporal) | static if "truth" in e]
    # The layout names the truth's plots only when a truth follows (read from the blueprint store).
    def views(folder: Path) -> str:
        reader = RrdReader(folder / RRD_NAME)
        text = []
        for chunk in reader.stream(store=reader.blueprints()[0]):
            rb = chunk.to_record_batch()
            text += [str(rb.column(i).to_pylist()) for i, f in enumerate(rb.schema) if not pa.types.is_temporal(f.type)]
        return " ".join(text)
    assert "plots/truth" not in views(out)
    assert "plots/truth" in views(runs / "ghost")
    assert not (runs / "no_viewer" / "truth" / GHOST_NAME).exists()  # --viewer none: no recording at all


def test_the_ghost_changes_nothing_of_the_facility_run(runs):
    """The same run with the ghost (viewer save), without a viewer, and without the truth:
    the facility's trace bit for bit (but its cycle timing) and its summary figures."""
    traces = {k: _trace(runs / k) for k in ("ghost", "no_viewer", "no_truth")}
    ref = traces["ghost"]
    for name in ("no_viewer", "no_truth"):
        other = traces[name]
        assert list(other) == list(ref)
        differ = [c for c in ref if c != "cycle_us" and not np.array_equal(ref[c], other[c], equal_nan=True)]
        assert not differ, (name, differ)
    s = {k: json.loads((runs / k / "summary.json").read_text()) for k in traces}
    for key in ("tracking", "base", "momentum", "emulation", "energy", "status", "steps"):
        assert s["ghost"][key] == s["no_viewer"][key], key
    for key in ("quantities", "compare", "energy", "status"):
        assert s["ghost"]["truth"][key] == s["no_viewer"]["truth"][key], key
    a, b = _trace(runs / "ghost" / "truth"), _trace(runs / "no_viewer" / "truth")
    assert list(a) == list(b)
    assert not [c for c in a if c != "cycle_us" and not np.array_equal(a[c], b[c], equal_nan=True)]


def test_live_viewer_gets_the_ghost_decimated_as_its_run(runs, tmp_path):
    """ViewerCore.add_ghost after finish: the live stream (a web viewer's, here into a file)
    gets the same ghost as ghost.rrd, its plots as 10 ms min/max bins (every peak kept) and
    the ghost body at 20 Hz."""
    import rerun as rr

    from facility.build import build
    from facility.scenario import load_scenario
    from facility.trace import trace_columns
    from facility.viewer.core import ViewerCore, ViewerSpec
    from facility.viewer.ghost import GhostRequest
    from facility.viewer.display_model import scene_specs

    run_dir = tmp_path / "run"
    (run_dir / "truth").mkdir(parents=True)
    for rel in ("trace.parquet", "truth/trace.parquet"):
        (run_dir / rel).write_bytes((runs / "ghost" / rel).read_bytes())
    scn = load_scenario(SCENARIO_DIR / "paper_hil_jt.yaml", {"duration_s": 2.0})
    plant = build(scn).plant
    columns = trace_columns(True, plant.extra_channels())
    spec = ViewerSpec("save", tmp_path / "viewer", columns, scene_specs(plant, scn), 1e-3, 50.0, 0.25, 16,
                      live_plot_hz=100.0, live_transform_hz=20.0, truth=True)
    core = ViewerCore(spec)
    live = rr.RecordingStream("oos_facility_test")
    live.set_sinks(rr.FileSink(str(tmp_path / "live.rrd")))
    core.sink.live_rec = live
    core.finish()
    info = core.add_ghost(GhostRequest(run_dir, run_dir / "truth"))
    core.close()
    assert info["paired_rows"] == 2000 and Path(info["path"]) == run_dir / "truth" / GHOST_NAME
    full, _ = read_rrd(run_dir / "truth" / GHOST_NAME)
    dec, _ = read_rrd(tmp_path / "live.rrd")
    for entity in ("/plots/truth/base_pos_mm", "/plots/truth/err_pos_mm"):
        v_full, v_live = full[entity]["Scalars:scalars"].reshape(-1, 3), dec[entity]["Scalars:scalars"].reshape(-1, 3)
        assert len(v_full) == 2000 and len(v_live) <= 2 * 200 + 2
        np.testing.assert_array_equal(v_live.max(axis=0), v_full.max(axis=0))  # min/max bins: no peak lost
        np.testing.assert_array_equal(v_live.min(axis=0), v_full.min(axis=0))
    t_body = dec["/inertial/truth/satellite"]["t_ns"]
    assert len(full["/inertial/truth/satellite"]["t_ns"]) == 2000 // STRIDE
    assert len(t_body) == 2000 // 50 and np.all(t_body % 50_000_000 == 0)
