"""The kernels' warm-up (facility/warmup.py): a run compiles only what it uses, before its
clock starts, and the terminal hears about a cold compile.

The no-compile-in-the-loop property is checked in a fresh interpreter per scenario: after
the warm-up, a short run must not give any numba kernel a new specialization (each one
would be compiled in the middle of a cycle on a fresh clone).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
from helpers import REPO, SCENARIO_DIR

import facility.warmup as warmup
from facility.scenario import load_scenario

_PROBE = r"""
import json, sys
from pathlib import Path
from numba.core.registry import CPUDispatcher
from facility.scenario import load_scenario
from facility.warmup import warm_up_for
import facility.run, facility.build, facility.plants, facility.base_integrator, facility.kuka_ik, facility.feasibility

def signatures():
    out = {}
    for m in list(sys.modules.values()):
        if getattr(m, "__name__", "").startswith(("facility", "controllers")):
            for v in vars(m).values():
                if isinstance(v, CPUDispatcher):
                    out[f"{v.py_func.__module__}.{v.__name__}"] = [str(s) for s in v.signatures]
    return out

scn = load_scenario(Path(sys.argv[1]), {"duration_s": 0.06})
warm_up_for(scn)
before = signatures()
facility.run.run_scenario(scn, None, handle_sigint=False)
print(json.dumps({"before": before, "after": signatures()}))
"""


@pytest.mark.parametrize("name", ["paper_sim_jt", "paper_sim_fl_flex", "paper_hil_jt", "hil_jt_sensor_faults",
                                  "contact_push_hil", "capture_tumbling_hil"])
def test_after_the_warm_up_a_run_compiles_nothing_and_only_its_own_law_was_compiled(name):
    proc = subprocess.run([sys.executable, "-c", _PROBE, str(SCENARIO_DIR / f"{name}.yaml")], cwd=REPO,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    sigs = json.loads(proc.stdout.strip().splitlines()[-1])
    before, after = sigs["before"], sigs["after"]
    grown = {k: v[len(before.get(k, [])):] for k, v in after.items() if len(v) > len(before.get(k, []))}
    assert not grown, f"compiled inside the run (missing from the warm-up, or other argument types): {grown}"
    # one signature each, but the wrist probe's contact scan, which takes the bindings' contact view as it comes:
    # strided with several contacts, C-contiguous with one (both compiled by the warm-up on purpose)
    two = {"facility.compiled.facility_contact_kernels.probe_in_contact"}
    assert all(len(v) <= (2 if k in two else 1) for k, v in after.items()), \
        {k: v for k, v in after.items() if len(v) > (2 if k in two else 1)}
    scn = load_scenario(SCENARIO_DIR / f"{name}.yaml")
    other = {"jacobian_transpose": "feedback_linearization_law",
             "feedback_linearization": "jacobian_transpose_law"}[scn.controller.type]
    assert after[f"controllers.kernels.{other}"] == []  # the other control law is never compiled
    lab = ["facility.kernels.servo_into", "facility.kernels.solve6", "facility.kernels.momentum_form_advance"]
    assert all(bool(after[k]) == (scn.plant == "facility") for k in lab)
    contact = [f"facility.compiled.contact_kernels.{k}" for k in ("contact_step_into", "client_sense_into",
                                                                  "contacts_into", "task_relative_into")]
    assert not any(after.get(k) for k in contact)  # none of these runs has the compiled contact stages


def test_the_compiled_contact_stages_are_warmed_up_only_for_the_runs_that_have_them():
    """contact_push_sim through its first contact (2.67 s): after the warm-up, nothing compiles in the loop;
    contacts_into has its two specializations (the bindings' contact views are C-typed for one contact,
    strided for more), every other kernel one."""
    from facility.compiled.warmup import uses_contact_stages

    probe = _PROBE.replace('{"duration_s": 0.06}', '{"duration_s": 2.9}')
    proc = subprocess.run([sys.executable, "-c", probe, str(SCENARIO_DIR / "contact_push_sim.yaml")], cwd=REPO,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    sigs = json.loads(proc.stdout.strip().splitlines()[-1])
    before, after = sigs["before"], sigs["after"]
    grown = {k: v[len(before.get(k, [])):] for k, v in after.items() if len(v) > len(before.get(k, []))}
    assert not grown, f"compiled inside the run: {grown}"
    two = "facility.compiled.contact_kernels.contacts_into"
    assert len(after[two]) == 2 and all(len(v) <= 1 for k, v in after.items() if k != two)
    assert after["facility.compiled.contact_kernels.contact_step_into"]
    assert uses_contact_stages(load_scenario(SCENARIO_DIR / "capture_tumbling_sim.yaml"))
    assert not uses_contact_stages(load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml"))


@pytest.mark.parametrize("name, update", [
    # the gripper closes at 6.47 s: the hold at capture latches (a Python call) and the held reference is compiled
    ("capture_tumbling_sim", {"duration_s": 6.6}),
    # the truth of paper_hil_jt: the facility's arm (flexible joints, Stribeck friction) on the orbit's plant
    ("paper_sim_jt", {"duration_s": 0.3, "arm.joints": "flexible", "arm.friction.model": "stribeck",
                      "arm.friction.coulomb_Nm": [0.5] * 7}),
    ("paper_sim_jt", {"duration_s": 0.3, "arm.friction.model": "stribeck", "arm.friction.coulomb_Nm": [0.5] * 7}),
])
def test_the_hold_at_capture_and_the_stribeck_friction_compile_nothing_in_the_compiled_run(name, update):
    probe = _PROBE.replace('{"duration_s": 0.06}', json.dumps(update)).replace(
        "facility.run.run_scenario(scn, None, handle_sigint=False)",
        "s = facility.run.run_scenario(scn, None, handle_sigint=False)\nassert s['cycle'] == {'path': 'compiled'}, s['cycle']")
    proc = subprocess.run([sys.executable, "-c", probe, str(SCENARIO_DIR / f"{name}.yaml")], cwd=REPO,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    sigs = json.loads(proc.stdout.strip().splitlines()[-1])
    before, after = sigs["before"], sigs["after"]
    grown = {k: v[len(before.get(k, [])):] for k, v in after.items() if len(v) > len(before.get(k, []))}
    assert not grown, f"compiled inside the run: {grown}"
    if name.startswith("capture"):
        assert after["facility.compiled.contact_kernels.task_held_into"]


def test_a_cold_cache_is_announced_before_the_compile_starts(monkeypatch):
    scn = load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml")
    order = []
    monkeypatch.setattr(warmup, "_cache_missing", lambda dispatchers: True)
    monkeypatch.setattr(warmup, "_compile", lambda scn, helper=None: order.append("compile"))
    assert warmup.warm_up_for(scn, notify=order.append) is True
    assert order == [warmup.COMPILE_MESSAGE, "compile"]
    assert warmup.COMPILE_MESSAGE.startswith("compiling the 1 ms kernels, first run only")


def test_a_slow_warm_up_with_cache_files_is_announced_once(monkeypatch):
    scn = load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml")
    said = []
    monkeypatch.setattr(warmup, "_cache_missing", lambda dispatchers: False)
    monkeypatch.setattr(warmup, "_SLOW_S", 0.05)
    monkeypatch.setattr(warmup, "_compile", lambda scn, helper=None: time.sleep(0.5))
    assert warmup.warm_up_for(scn, notify=said.append) is False
    assert said == [warmup.COMPILE_MESSAGE]


_PROBE_HELPER = r"""
import json, sys
from pathlib import Path
import facility.compiled.warmup as cw
import facility.warmup_helper as H
from facility.scenario import load_scenario
from facility.warmup import warm_up_for

cw._compile_in_background = lambda kind="reference", contact=False: None  # not the compiled cycle's 50 s here
started = []
real_start = H.start

def start(parts):
    proc = real_start(parts)
    started.append([list(parts), proc is not None])
    return proc

H.start = start
scn = load_scenario(Path(sys.argv[1]), {"duration_s": 0.001})
said = []
cold = warm_up_for(scn, notify=said.append)
import controllers.kernels as ck
import facility.kernels as fk
from facility.friction import _friction_into
from facility.kuka_ik import kernels as ikk
from facility.safety.supervisor import check_row

def stats(d):
    return [sum(d.stats.cache_hits.values()), sum(d.stats.cache_misses.values())]

lab = {d.__name__: stats(d) for d in (ikk.ik_solve_into, ikk.flange_target_into, fk.servo_into, fk.pose_chain_into,
                                      fk.momentum_form_advance, fk.solve6, check_row, _friction_into)}
print(json.dumps({"cold": cold, "said": len(said), "started": started, "lab": lab,
                  "own": {d.__name__: stats(d) for d in (ck.reduce_free_floating, ck.jacobian_transpose_law)}}))
"""


def test_a_cold_command_warm_up_compiles_the_lab_in_the_helper_and_loads_it_from_the_cache(tmp_path):
    """On an empty NUMBA_CACHE_DIR the command's warm-up (notify given) starts the helper on the lab's part;
    this process then compiles none of that part (only cache hits: the helper's machine code, the same a warm
    run loads) and compiles its own part (the controllers') itself."""
    import os

    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "cache")
    proc = subprocess.run([sys.executable, "-c", _PROBE_HELPER, str(SCENARIO_DIR / "paper_hil_jt.yaml")], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["cold"] is True and out["said"] == 1
    assert out["started"] == [[["lab", "check_row", "friction"], True]]
    for name, (hits, misses) in out["lab"].items():
        assert misses == 0 and hits >= 1, (name, hits, misses)  # loaded, never compiled here
    for name, (hits, misses) in out["own"].items():
        assert misses >= 1 and hits == 0, (name, hits, misses)  # the cache was empty: compiled here


def test_only_a_command_s_cold_facility_warm_up_starts_the_helper(monkeypatch):
    import facility.warmup_helper as H

    hil, sim = (load_scenario(SCENARIO_DIR / f"{n}.yaml") for n in ("paper_hil_jt", "paper_sim_jt"))
    assert H.parts_for(hil) == ("lab", "check_row", "friction") and H.parts_for(sim) == ()
    started = []
    monkeypatch.setattr(H, "start", lambda parts: started.append(parts))
    monkeypatch.setattr(warmup, "_compile", lambda scn, helper=None: None)
    for missing in (True, False):
        monkeypatch.setattr(warmup, "_cache_missing", lambda dispatchers, m=missing: m)
        warmup.warm_up_for(hil)  # silent (a sweep worker's): never
        warmup.warm_up_for(hil, notify=lambda msg: None)  # a command's: only when cold
    assert started == [("lab", "check_row", "friction")]


def test_a_failing_warm_up_stops_and_reaps_its_helper(monkeypatch):
    import facility.warmup_helper as H

    procs = []

    def start(parts):
        procs.append(subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"]))
        return procs[-1]

    def fail(scn, helper=None):
        raise RuntimeError("the warm-up failed")

    monkeypatch.setattr(H, "start", start)
    monkeypatch.setattr(warmup, "_cache_missing", lambda dispatchers: True)
    monkeypatch.setattr(warmup, "_compile", fail)
    with pytest.raises(RuntimeError, match="the warm-up failed"):
        warmup.warm_up_for(load_scenario(SCENARIO_DIR / "paper_hil_jt.yaml"), notify=lambda msg: None)
    assert len(procs) == 1 and procs[0].poll() is not None  # killed and reaped, not left running


def test_the_helper_refuses_an_unknown_part():
    import facility.warmup_helper as H

    with pytest.raises(ValueError, match="unknown part 'nope'"):
        H.main(["nope"])


def test_a_warm_cache_is_silent_and_its_index_files_are_found():
    scn = load_scenario(SCENARIO_DIR / "paper_sim_jt.yaml")
    warmup.warm_up_for(scn)  # compiles if this is the first run: the cache files exist afterwards
    said = []
    assert warmup._cache_missing(warmup._dispatchers(scn)) is False
    assert warmup.warm_up_for(scn, notify=said.append) is False
    assert said == []


def test_a_facility_client_warms_up_the_virtual_client_and_nothing_else_does():
    """The facility's virtual client (facility/client/virtual_kernels.py) is compiled with the
    argument types VirtualClient passes, and only when the facility renders a client."""
    import numpy as np

    import facility.client.virtual_kernels as vk
    from facility.client.config import ClientCfg
    from facility.client.virtual import VirtualClient

    hil = load_scenario(SCENARIO_DIR / "paper_hil_jt.yaml")
    assert vk.step_into not in warmup._dispatchers(hil)
    sim_client = load_scenario(SCENARIO_DIR / "contact_push_sim.yaml")
    assert vk.step_into not in warmup._dispatchers(sim_client)
    # The facility plant with a client (the rig's wiring lifts the schema's refusal; model_copy skips it).
    hil_client = hil.model_copy(update={"client": ClientCfg()})
    assert {vk.step_into, vk.set_state_into, vk.wrench_to_com_into} <= set(warmup._dispatchers(hil_client))
    warmup._compile(hil_client)
    before = {d: len(d.signatures) for d in (vk.step_into, vk.set_state_into, vk.wrench_to_com_into)}
    assert all(before.values())
    c = VirtualClient(ClientCfg().params(), 1e-3, "passive")
    c.reset(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3))
    w = np.zeros(6)
    vk.wrench_to_com_into(np.ones(6), np.eye(3), np.ones(3), w)
    c.step(w)
    assert {d: len(d.signatures) for d in before} == before  # the loop's calls compile nothing new


def test_the_virtual_base_wrench_term_is_compiled_before_the_clock():
    """hil_jt_tool_push (wrench_feedback on): the base integrator's wrench kernel is warmed up
    with the loop's argument types (the F/T sensor's kernels are the facility side's)."""
    probe = _PROBE.replace('{"duration_s": 0.06}', '{"duration_s": 0.06, "faults": []}')  # its push acts at 11 s
    proc = subprocess.run([sys.executable, "-c", probe, str(SCENARIO_DIR / "hil_jt_tool_push.yaml")], cwd=REPO,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    sigs = json.loads(proc.stdout.strip().splitlines()[-1])
    name = "facility.base_integrator.wrench.wrench_impulse_into"
    assert sigs["before"].get(name) and sigs["after"][name] == sigs["before"][name]
    assert "wrench_impulse_into" not in str(warmup._dispatchers(load_scenario(SCENARIO_DIR / "paper_hil_jt.yaml")))


_PROBE_COMPILED = r"""
import json, sys
from pathlib import Path
from numba.core.registry import CPUDispatcher
from facility.scenario import load_scenario
from facility.warmup import warm_up_for
from facility.compiled.warmup import ensure_warm, warmed
import facility.run

def signatures():
    out = {}
    for m in list(sys.modules.values()):
        if getattr(m, "__name__", "").startswith(("facility", "controllers")):
            for v in vars(m).values():
                if isinstance(v, CPUDispatcher):
                    out[f"{v.py_func.__module__}.{v.__name__}"] = [str(s) for s in v.signatures]
    return out

scn = load_scenario(Path(sys.argv[1]), {"duration_s": float(sys.argv[2])})
warm_up_for(scn)
ensure_warm("facility")  # in the foreground, whatever the cache held
before = signatures()
s = facility.run.run_scenario(scn, None, handle_sigint=False, cycle="compiled")
print(json.dumps({"before": before, "after": signatures(), "path": s["cycle"]["path"],
                  "reference_warmed": warmed("reference")}))
"""


# contact_push_hil through its first contact (~3.03 s): the contact side's readable kernels too
@pytest.mark.parametrize("name, duration_s", [("paper_hil_jt", 0.06), ("paper_hil_fl", 0.06), ("contact_push_hil", 3.3),
                                              ("capture_tumbling_hil", 6.6)])
def test_the_facility_compiled_cycle_compiles_nothing_in_its_run_and_not_the_reference_cycle(name, duration_s):
    proc = subprocess.run([sys.executable, "-c", _PROBE_COMPILED, str(SCENARIO_DIR / f"{name}.yaml"), str(duration_s)],
                          cwd=REPO,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    before, after = out["before"], out["after"]
    assert out["path"] == "compiled"
    grown = {k: v[len(before.get(k, [])):] for k, v in after.items() if len(v) > len(before.get(k, []))}
    assert not grown, f"compiled inside the run (missing from the warm-up, or other argument types): {grown}"
    assert after["facility.compiled.facility_kernels.lab_actuate_step_into"]  # the facility's kernels ran
    if not name.startswith("paper"):
        assert after["facility.compiled.facility_kernels.lab_step_into"]  # the contact side's split step
    for k in ("contact_sense_into", "client_command_into", "contact_record_into", "base_contact_into",
              "probe_in_contact"):  # the contact side's own kernels: warmed for the contact runs only
        assert bool(after.get(f"facility.compiled.facility_contact_kernels.{k}")) == (not name.startswith("paper")), k
    assert not out["reference_warmed"] and after["facility.compiled.kernels.sense_into"] == []  # only what it uses


_CALLEE = '''
from numba import njit

SCALE = {scale}


@njit(cache=True)
def scaled(x):
    return SCALE * x
'''
_CALLER = '''
from numba import njit

from facility._stamp_probe_callee import scaled


@njit(cache=True)
def caller(x):
    return scaled(x) + 1.0
'''
_RUN = ("import json\nfrom facility._stamp_probe_caller import caller\nr = caller(2.0)\n"
        "print(json.dumps([r, sum(caller.stats.cache_hits.values()), sum(caller.stats.cache_misses.values())]))")


def _copy_of_the_sources(tmp_path):
    """The project's two packages in ``tmp_path`` (no caches), with a caller kernel in one file and its callee in
    another (facility/_stamp_probe_*.py)."""
    import shutil

    for pkg in ("controllers", "facility"):
        shutil.copytree(REPO / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "facility" / "_stamp_probe_caller.py").write_text(_CALLER)
    (tmp_path / "facility" / "_stamp_probe_callee.py").write_text(_CALLEE.format(scale="2.0"))


def _run_probe(tmp_path, env):
    proc = subprocess.run([sys.executable, "-c", _RUN], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("cache_dir", [False, True], ids=["in_tree", "NUMBA_CACHE_DIR"])
def test_an_edit_to_a_callee_in_another_file_recompiles_the_cached_caller(tmp_path, cache_dir):
    """controllers.numba_cache: the caller's cache is stamped with its import closure, so after an edit to the
    callee's file alone the caller's next process compiles again and returns the new result (numba's own stamp,
    the caller's file only, would load the stale machine code); without an edit it loads from the cache."""
    import os

    _copy_of_the_sources(tmp_path)
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CACHE")}
    env["PYTHONPATH"] = str(tmp_path)
    if cache_dir:
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "numba_cache")
    assert _run_probe(tmp_path, env) == [5.0, 0, 1]  # compiled: 2 * 2 + 1
    assert _run_probe(tmp_path, env) == [5.0, 1, 0]  # loaded from the cache
    (tmp_path / "facility" / "_stamp_probe_callee.py").write_text(_CALLEE.format(scale="3.0"))
    assert _run_probe(tmp_path, env) == [7.0, 0, 1]  # the callee's edit: compiled again, 3 * 2 + 1
    assert _run_probe(tmp_path, env) == [7.0, 1, 0]
    if not cache_dir:  # the control: numba's own locator alone serves the stale caller after the callee's edit
        env["NUMBA_CACHE_LOCATOR_CLASSES"] = "InTreeCacheLocator"
        assert _run_probe(tmp_path, env)[0] == 7.0  # its first run with numba's stamp: compiles, caches
        (tmp_path / "facility" / "_stamp_probe_callee.py").write_text(_CALLEE.format(scale="4.0"))
        assert _run_probe(tmp_path, env) == [7.0, 1, 0]  # stale: 4 * 2 + 1 = 9 expected, the old code ran


def test_the_compiled_cycles_kernels_are_stamped_with_their_callees_files():
    """actuate_step_into (facility/compiled/kernels.py) calls friction_kernels.friction_apply, which calls
    facility.friction._friction_into: both files are in its cache stamp's closure, cli.py is not."""
    from controllers import numba_cache
    from facility.compiled import kernels as K

    locator = K.actuate_step_into._cache._impl.locator
    assert isinstance(locator, (numba_cache.InTreeClosureLocator, numba_cache.UserProvidedClosureLocator))
    files = {str(p.relative_to(REPO)) for p in map(__import__("pathlib").Path, numba_cache.closure(K.__file__))}
    assert {"facility/compiled/friction_kernels.py", "facility/friction.py", "controllers/kernels.py",
            "facility/safety/supervisor.py", "facility/kernels.py"} <= files
    assert "facility/cli.py" not in files and "facility/compiled/reference.py" not in files
    assert locator.get_source_stamp() == numba_cache.source_stamp(K.__file__)
