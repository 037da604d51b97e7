"""Helpers shared by the tests: convention conversions and independent MuJoCo read-outs.

Conventions these helpers convert between (and that the tests check):
    * MuJoCo free joint: qpos = [p (3), quat wxyz (4)], qvel = [v in WORLD axes, w in BODY axes].
    * Pinocchio free-flyer: q = [p (3), quat xyzw (4)], v = [v in BODY axes, w in BODY axes].
    * ServicerState: base linear and angular velocity both in WORLD (inertial) axes.
The satellite frame origin is its COM, so "v" is the COM velocity in all three.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from controllers.free_floating import ServicerState

REPO = Path(__file__).resolve().parents[1]
SCENARIO_DIR = REPO / "scenarios"
SCENARIO_FILES = sorted(SCENARIO_DIR.glob("*.yaml"))
N = 7
XYZ = ("x", "y", "z")
WXYZ = ("w", "x", "y", "z")


def quat_wxyz_to_rot(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix of a wxyz quaternion, through MuJoCo (independent of the project)."""
    out = np.zeros(9)
    q = np.asarray(quat_wxyz, float)
    mujoco.mju_quat2Mat(out, q / np.linalg.norm(q))
    return out.reshape(3, 3)


def random_state(rng: np.random.Generator, mj_model: mujoco.MjModel, speed: float = 1.0) -> ServicerState:
    """A random servicer state: any base attitude, joints inside 90 % of their limits."""
    lo = mj_model.jnt_range[1 : N + 1, 0]
    hi = mj_model.jnt_range[1 : N + 1, 1]
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    return ServicerState(
        base_pos_m=rng.normal(size=3),
        base_quat_wxyz=quat,
        base_lin_vel_mps=speed * 0.3 * rng.normal(size=3),
        base_ang_vel_radps=speed * 0.5 * rng.normal(size=3),
        q_rad=0.9 * rng.uniform(lo, hi),
        qd_radps=speed * rng.normal(size=N),
    )


def load_mj_state(m: mujoco.MjModel, d: mujoco.MjData, st: ServicerState) -> None:
    """Write a ServicerState into a rigid-servicer MjData (world linear, body angular)."""
    rot = quat_wxyz_to_rot(st.base_quat_wxyz)
    d.qpos[:] = np.concatenate([st.base_pos_m, st.base_quat_wxyz, st.q_rad])
    d.qvel[:] = np.concatenate([st.base_lin_vel_mps, rot.T @ st.base_ang_vel_radps, st.qd_radps])
    d.ctrl[:] = 0.0
    d.qfrc_applied[:] = 0.0
    mujoco.mj_forward(m, d)


def mj_tool_acceleration(m: mujoco.MjModel, d: mujoco.MjData, tau: np.ndarray) -> np.ndarray:
    """MuJoCo's classical tool acceleration [p'' ; w'] (world axes) under joint torques tau."""
    d.qfrc_applied[:] = 0.0
    d.qfrc_applied[6:] = tau
    mujoco.mj_forward(m, d)
    mujoco.mj_rnePostConstraint(m, d)  # fills cacc, which mj_objectAcceleration reads
    acc = np.zeros(6)  # MuJoCo order: [rot ; lin]; the linear part includes w x v
    mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_SITE, m.site("lwr/tool").id, acc, 0)
    d.qfrc_applied[:] = 0.0
    return np.concatenate([acc[3:], acc[:3]])


def mj_tool_twist(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """MuJoCo's tool twist [v ; w] (world axes) at the current state."""
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, m.site("lwr/tool").id, vel, 0)
    return np.concatenate([vel[3:], vel[:3]])


def mj_momentum(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """System [linear ; angular about the system COM] momentum, world axes, from MuJoCo."""
    mujoco.mj_subtreeVel(m, d)
    sat = m.body("satellite").id  # the root of everything that moves
    return np.concatenate([m.body_subtreemass[sat] * d.subtree_linvel[sat], d.subtree_angmom[sat]])


def columns(trace: dict, prefix: str, suffixes) -> np.ndarray:
    """Stack trace columns ``prefix_<s>`` for s in suffixes into (rows, len(suffixes))."""
    return np.column_stack([trace[f"{prefix}_{s}"] for s in suffixes])


def joint_columns(trace: dict, prefix: str) -> np.ndarray:
    return columns(trace, prefix, range(1, N + 1))


@dataclass
class TracedRun:
    setup: object
    trace: dict
    result: object


def cli(*args, cwd: Path | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run ``facility ARGS...`` as a newcomer would: a real subprocess."""
    return subprocess.run([sys.executable, "-m", "facility.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def assert_one_clear_line(proc: subprocess.CompletedProcess, *fragments: str) -> str:
    """Bad input: exit 2, no traceback, exactly one stderr line containing every fragment."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    for frag in fragments:
        assert frag in lines[0], (frag, lines[0])
    return lines[0]


def stop_row(summary: dict, trace: dict) -> int:
    """The trace row a safety stop happened at, from its time stamp."""
    return int(np.flatnonzero(np.isclose(trace["t_s"], summary["safety_stop"]["t_s"], atol=1e-9))[0])


def assert_stop_trace_complete(summary: dict, trace: dict, out: Path, dt: float = 1e-3) -> None:
    """Every cycle up to a safety stop and through its controlled stop is in the trace, in
    order, and the journal (the crash record) holds the same rows."""
    from facility.trace import JOURNAL_NAME, recover_journal

    t = trace["t_s"]
    assert summary["status"] == "safety_stop"
    assert len(t) == summary["steps"]
    np.testing.assert_allclose(t, dt * np.arange(len(t)), rtol=0, atol=1e-9)
    assert summary["safety_stop"]["controlled_stop_rows"] == len(t) - 1 - stop_row(summary, trace)
    copy_dir = out.parent / f"{out.name}_from_journal"
    copy_dir.mkdir()
    (copy_dir / JOURNAL_NAME).write_bytes((out / JOURNAL_NAME).read_bytes())
    _, rows = recover_journal(copy_dir)
    assert rows == len(t)


def cycle_trace(name: str, cycle: str, tmp_path: Path, **update) -> tuple[dict, dict]:
    """Run scenario ``name`` (with ``update`` as --set overrides) on ``cycle`` ("readable" or
    "compiled") into ``tmp_path / cycle``: (summary, trace columns)."""
    import pyarrow.parquet as pq

    from facility.run import run_scenario
    from facility.scenario import load_scenario

    out = tmp_path / cycle
    summary = run_scenario(load_scenario(SCENARIO_DIR / f"{name}.yaml", update), out, handle_sigint=False, cycle=cycle)
    t = pq.read_table(out / "trace.parquet")
    return summary, {c: t.column(c).to_numpy() for c in t.column_names}


def assert_same_but_cycle_us(a: dict, b: dict) -> None:
    """Two traces equal bit for bit in every column but the cycle's own timing (NaN equal to NaN)."""
    assert list(a) == list(b)
    assert len(a["t_s"]) == len(b["t_s"])
    differ = [c for c in a if c != "cycle_us" and not np.array_equal(a[c], b[c], equal_nan=True)]
    assert not differ, f"columns differing between the readable and the compiled cycle: {differ}"
