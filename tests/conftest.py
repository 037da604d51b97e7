"""Shared fixtures: the two engines' servicer models and a traced loop run."""

from __future__ import annotations

import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for ``import helpers``

from controllers.free_floating import FreeFloatingModel  # noqa: E402
from facility.models import (  # noqa: E402
    JointParams,
    MountPose,
    SatelliteParams,
    compile_spec,
    pinocchio_servicer,
    servicer_spec,
)
from helpers import TracedRun  # noqa: E402


@pytest.fixture(scope="session")
def rigid_mj() -> mujoco.MjModel:
    """MuJoCo model of the rigid free-floating servicer (default parameters)."""
    return compile_spec(servicer_spec(SatelliteParams(), MountPose(), JointParams(kind="rigid")))


@pytest.fixture(scope="session")
def flex_mj() -> mujoco.MjModel:
    """MuJoCo model of the flexible-joint free-floating servicer (default parameters)."""
    return compile_spec(servicer_spec(SatelliteParams(), MountPose(), JointParams(kind="flexible")))


@pytest.fixture(scope="session")
def pin_model():
    """Pinocchio model of the rigid free-floating servicer (default parameters)."""
    return pinocchio_servicer(SatelliteParams(), MountPose())


@pytest.fixture
def ff(pin_model) -> FreeFloatingModel:
    return FreeFloatingModel(pin_model)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240613)


@pytest.fixture(scope="session")
def traced_run():
    """Run a scenario through the real loop (no files): returns a TracedRun.

    ``trajectory`` replaces the scenario's own reference (any callable t_s -> Reference).
    """
    from facility.build import build
    from facility.rt_loop import AsFastAsPossible, run_loop
    from facility.trace import TraceRecorder, trace_columns

    def run(scn, trajectory=None) -> TracedRun:
        setup = build(scn)
        plant = setup.plant
        cols = trace_columns(plant.joints == "flexible", plant.extra_channels())
        rec = TraceRecorder(cols, None, flush_rows=100)
        steps = int(round(scn.duration_s / scn.dt_s))
        res = run_loop(plant, setup.controller, trajectory or setup.trajectory, steps, scn.dt_s, rec,
                       AsFastAsPossible())
        arr = rec.array()
        return TracedRun(setup, {c: arr[:, i] for i, c in enumerate(cols)}, res)

    return run
