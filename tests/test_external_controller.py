"""The external controller over UDP (facility/external, docs/external_controller.md).

Every client here talks to the emulator over loopback on a port the OS picked, with
bounded timeouts: no test can hang on a socket.
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import facility.build
from facility.errors import ControllerLinkError
from facility.external import protocol as P
from facility.external.client import serve
from facility.external.serve import flight_software
from facility.run import run_scenario as _run_scenario
from facility.scenario import load_scenario
from facility.trace import read_trace
from external_clients import misbehave
from helpers import assert_stop_trace_complete, cli

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"
sys.path.insert(0, str(ROOT / "examples" / "c_client"))
from joint_pd import JointPDController  # noqa: E402


def run_scenario(*args, **kwargs):
    """run_scenario keeping the journal: assert_stop_trace_complete checks the crash record too."""
    return _run_scenario(*args, keep_journal=True, **kwargs)


def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def external(name: str, duration_s: float, port: int, **cfg) -> object:
    block = {"type": "external", "port": port, "connect_timeout_s": 20.0, **cfg}
    return load_scenario(SCENARIOS / f"{name}.yaml", {"duration_s": duration_s, "controller": block})


def in_thread(fn, *args) -> threading.Thread:
    th = threading.Thread(target=fn, args=args, daemon=True)
    th.start()
    return th


def assert_same_trace(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for col in a:
        if col != "cycle_us":  # wall-clock time
            np.testing.assert_array_equal(a[col], b[col], err_msg=col)


@pytest.mark.parametrize("name,duration_s,wait", [("paper_hil_jt", 2.5, "block"), ("paper_sim_fl", 1.5, "spin")])
def test_lockstep_behind_the_socket_gives_the_in_process_trace(tmp_path, name, duration_s, wait):
    scn = load_scenario(SCENARIOS / f"{name}.yaml", {"duration_s": duration_s})  # into the move
    run_scenario(scn, tmp_path / "in", handle_sigint=False)
    port = free_port()
    ext = external(name, duration_s, port, wait=wait)
    steps = int(round(duration_s * 1e3))
    served = {}
    th = in_thread(lambda: served.setdefault("r", serve(flight_software(scn), "127.0.0.1", port, 20.0, 20.0)))
    s = run_scenario(ext, tmp_path / "ext", handle_sigint=False)
    th.join(10)
    assert s["status"] == "ok" and s["controller"] == "external"
    assert_same_trace(read_trace(tmp_path / "in")[0], read_trace(tmp_path / "ext")[0])
    cc = s["controller_config"]
    assert cc["packets_sent"] == cc["packets_received"] == steps and cc["missed_packets"] == 0
    assert cc["address"] == f"127.0.0.1:{port}" and cc["parameters"]["mode"] == "lockstep"
    assert 0 < cc["latency_us"]["p50"] <= cc["latency_us"]["p99"] <= cc["latency_us"]["max"]
    assert served["r"].reason == "ok" and served["r"].states == steps  # the END packet reached the client


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) on this machine")
def test_the_c_client_gives_the_trace_of_its_python_twin_in_process(tmp_path, monkeypatch):
    exe = tmp_path / "joint_pd"
    subprocess.run(["cc", "-O2", "-std=c99", "-ffp-contract=off", "-Wall", "-Werror", "-o", str(exe),
                    str(ROOT / "examples" / "c_client" / "joint_pd.c")], check=True, timeout=60)
    port = free_port()
    client = subprocess.Popen([str(exe), "127.0.0.1", str(port)], stderr=subprocess.PIPE, text=True)
    try:
        s = run_scenario(external("paper_hil_jt", 1.5, port), tmp_path / "c", handle_sigint=False)
        _, err = client.communicate(timeout=20)
    finally:
        client.kill()
    assert s["status"] == "ok" and client.returncode == 0, err
    assert "after 1500 states" in err
    # The twin in-process: the same scenario with its controller swapped for the twin.
    monkeypatch.setattr(facility.build, "make_controller",
                        lambda scn, model, plant=None: JointPDController(model))
    run_scenario(load_scenario(SCENARIOS / "paper_hil_jt.yaml", {"duration_s": 1.5}), tmp_path / "py",
                 handle_sigint=False)
    a, b = read_trace(tmp_path / "c")[0], read_trace(tmp_path / "py")[0]
    q4 = a["q_4"]
    assert q4[-1] - q4[0] > 0.01  # the step moved the arm
    assert_same_trace(a, b)


BAD = [  # (what the client does at state 200, the stop's channel, a fragment of its message)
    ("size", "size", "a 71-byte command packet, expected 72 bytes"),
    ("magic", "magic", "magic 0xDEADBEEF"),
    ("version", "version", "protocol version 2"),
    ("kind", "kind", "packet kind 3 (state)"),
    ("replayed", "seq", "sequence number 199 replayed"),
    ("future", "seq", "sequence number 201 from the future"),
    ("nan", "tau_4", "non-finite torque tau_4"),
    ("limit", "tau_6", "beyond the joint's limit 38 Nm"),
]


@pytest.mark.parametrize("bad,channel,fragment", BAD, ids=[b[0] for b in BAD])
def test_a_bad_command_packet_is_a_safety_stop_that_says_which(tmp_path, bad, channel, fragment):
    port = free_port()
    th = in_thread(misbehave, port, bad, 200)
    out = tmp_path / bad
    s = run_scenario(external("paper_sim_jt", 1.0, port), out, handle_sigint=False)
    th.join(10)
    stop = s["safety_stop"]
    assert (stop["rule"], stop["channel"]) == ("controller_packet", channel), stop
    assert fragment in stop["message"], stop["message"]
    trace = read_trace(out)[0]
    assert_stop_trace_complete(s, trace, out)
    k = 199  # state 200 is row 199: recorded with the last applied torque (row 198's), never a bad one
    assert abs(stop["t_s"] - k * 1e-3) < 1e-9
    tau = np.column_stack([trace[f"tau_cmd_{i}"] for i in range(1, 8)])
    np.testing.assert_array_equal(tau[k], tau[k - 1])
    assert np.isfinite(tau).all() and np.abs(tau).max() < 38.0


def test_a_repeated_hello_before_the_first_command_is_dropped(tmp_path):
    port = free_port()
    th = in_thread(misbehave, port, "second_hello", 0)
    s = run_scenario(external("paper_sim_jt", 0.3, port), tmp_path / "r", handle_sigint=False)
    th.join(10)
    assert s["status"] == "ok", s.get("safety_stop")
    assert s["controller_config"]["packets_received"] == 300


@pytest.mark.parametrize("wait", ["block", "spin"])
def test_a_silent_client_in_lockstep_is_a_controller_timeout(tmp_path, wait):
    port = free_port()
    th = in_thread(misbehave, port, "silent", 50)
    s = run_scenario(external("paper_sim_jt", 1.0, port, reply_timeout_s=0.2, wait=wait), tmp_path / "r",
                     handle_sigint=False)
    th.join(10)
    assert s["safety_stop"]["rule"] == "controller_timeout"
    assert "no command for state 50 within reply_timeout_s=0.2 s" in s["safety_stop"]["message"]
    assert_stop_trace_complete(s, read_trace(tmp_path / "r")[0], tmp_path / "r")


def test_a_client_that_goes_away_is_a_controller_timeout_on_the_link(tmp_path):
    port = free_port()
    # In its own process: a thread would need the interpreter lock back to close its socket after
    # its last reply, and the emulator's next state would often be queued on the socket before it.
    client = subprocess.Popen([sys.executable, str(ROOT / "tests" / "external_clients.py"), "misbehave", str(port),
                               "close", "100"], stderr=subprocess.PIPE, text=True)
    s = run_scenario(external("paper_sim_jt", 1.0, port, reply_timeout_s=1.0), tmp_path / "r", handle_sigint=False)
    client.wait(10)
    stop = s["safety_stop"]
    assert (stop["rule"], stop["channel"]) == ("controller_timeout", "link"), stop
    assert "the client's port is closed" in stop["message"]
    assert_stop_trace_complete(s, read_trace(tmp_path / "r")[0], tmp_path / "r")


def test_a_client_that_never_connects_exits_2_and_writes_nothing(tmp_path):
    port = free_port()
    out = tmp_path / "never"
    proc = cli("run", SCENARIOS / "paper_sim_jt.yaml", "--set", "duration_s=1", "--set",
               f"controller={{type: external, port: {port}, connect_timeout_s: 0.5}}", "--viewer", "none",
               "--out", out)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("error: controller: no external controller said hello") and f":{port}" in last, last
    assert not out.exists() and not list(tmp_path.glob(".never*"))


def test_realtime_mode_needs_a_paced_run():
    scn = external("paper_sim_jt", 0.1, 0, mode="realtime")
    with pytest.raises(ControllerLinkError, match="needs `facility run --paced`"):
        run_scenario(scn, None, handle_sigint=False)


def test_a_non_loopback_host_needs_allow_remote(tmp_path):
    proc = cli("validate", SCENARIOS / "paper_sim_jt.yaml", "--set", "controller={type: external, host: 0.0.0.0}")
    assert proc.returncode == 2 and "controller.host" in proc.stderr and "allow_remote" in proc.stderr, proc.stderr
    ok = cli("validate", SCENARIOS / "paper_sim_jt.yaml", "--set",
             "controller={type: external, host: 0.0.0.0, allow_remote: true}")
    assert ok.returncode == 0, ok.stderr


@pytest.mark.parametrize("wait", ["block", "spin"])
def test_a_stalling_client_in_realtime_holds_the_last_torque_then_times_out(tmp_path, wait):
    # A 30-cycle hold and the widest budget: the stop needs 31 misses of at least 0.9 ms
    # each, well inside the 100 ms stall even when this VM runs the emulator slower than real
    # time. With the default hold (10 cycles) the test failed on a clean CI machine: the
    # spinning loop and the suite's other work left the client descheduled for over 10 ms
    # before the stall (stop at 0.439 s), which is the rule working, not this test's case.
    port, hold = free_port(), 30
    client = subprocess.Popen([sys.executable, str(ROOT / "tests" / "external_clients.py"), "stall", str(port), "0.5",
                               "0.1"],
                              stderr=subprocess.PIPE, text=True)
    try:
        s = run_scenario(external("paper_sim_jt", 1.5, port, mode="realtime", max_missed=hold, reply_budget_us=900,
                                  wait=wait),
                         tmp_path / "rt", paced=True, handle_sigint=False)
    finally:
        try:
            client.wait(timeout=20)
        finally:
            client.kill()
    assert s["controller_config"]["parameters"]["max_missed"] == hold
    stop = s["safety_stop"]
    assert stop["rule"] == "controller_timeout" and stop["channel"] == "missed_packets", stop
    assert stop["value"] == hold + 1 and stop["limit"] == hold
    trace = read_trace(tmp_path / "rt")[0]
    assert_stop_trace_complete(s, trace, tmp_path / "rt")
    k = int(round(stop["t_s"] / 1e-3))
    assert 0.49 + hold * 1e-3 <= stop["t_s"] <= 0.5 + 0.1  # the stall began at 0.5 s and lasts 100 ms
    tau = np.column_stack([trace[f"tau_cmd_{i}"] for i in range(1, 8)])
    held = tau[k - hold:k + 1]  # the hold cycles and the stopping row: all the last torque received
    np.testing.assert_array_equal(held, np.broadcast_to(tau[k - hold - 1], held.shape))
    assert not np.array_equal(tau[k - hold - 1], tau[k - hold - 2])  # before it the torque was live
    cc = s["controller_config"]
    assert cc["missed_packets"] >= hold + 1 and cc["max_consecutive_missed"] == hold + 1
    assert cc["latency_us"]["p50"] < 900


def test_in_realtime_a_late_reply_is_a_held_miss_and_a_replayed_one_a_stop(tmp_path):
    port, hold = free_port(), 30
    client = subprocess.Popen([sys.executable, str(ROOT / "tests" / "external_clients.py"), "late-replay", str(port),
                               "0.3", "0.005", "0.8"], stderr=subprocess.PIPE, text=True)
    try:
        s = run_scenario(external("paper_sim_jt", 1.5, port, mode="realtime", max_missed=hold, reply_budget_us=900),
                         tmp_path / "rt", paced=True, handle_sigint=False)
    finally:
        try:
            client.wait(timeout=20)
        finally:
            client.kill()
    cc, stop = s["controller_config"], s.get("safety_stop")
    assert stop is not None, (s["status"], cc)  # the replay must stop the run
    # The 5 ms pause: a few cycles missed (held, within the hold) and their replies dropped as late.
    assert cc["missed_packets"] >= 4 and cc["late_packets"] >= 4
    # Every datagram counted once: the accepted replies, the late ones and the replay.
    assert cc["packets_received"] == cc["latency_us"]["samples"] + cc["late_packets"] + 1
    assert stop["rule"] == "controller_packet" and stop["channel"] == "seq" and "replayed" in stop["message"], stop
    assert 0.8 <= stop["t_s"] <= 0.8 + hold * 1e-3  # the duplicate is read in the cycle after the one it answers
    assert_stop_trace_complete(s, read_trace(tmp_path / "rt")[0], tmp_path / "rt")


def test_the_docs_hold_the_packet_tables():
    text = (ROOT / "docs" / "external_controller.md").read_text()
    for name in ("HELLO", "WELCOME", "STATE", "COMMAND", "END"):
        assert P.layout_markdown(name) in text, name


def test_run_and_serve_controller_on_the_command_line(tmp_path):
    port = free_port()
    server = subprocess.Popen([sys.executable, "-m", "facility.cli", "serve-controller",
                               str(SCENARIOS / "paper_sim_jt.yaml"), "--port", str(port)],
                              stderr=subprocess.PIPE, text=True)
    try:
        run = cli("run", SCENARIOS / "paper_sim_jt.yaml", "--set", "duration_s=0.5", "--set",
                  f"controller={{type: external, port: {port}, connect_timeout_s: 60}}", "--viewer", "none",
                  "--out", tmp_path / "r")
        _, err = server.communicate(timeout=60)
    finally:
        server.kill()
    assert run.returncode == 0, run.stderr
    assert server.returncode == 0 and "the run ended (ok: ok) after 500 states" in err, err
    import json

    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["controller"] == "external" and s["controller_config"]["packets_received"] == 500


def test_serve_controller_refuses_bad_arguments_in_one_line():
    proc = cli("serve-controller", SCENARIOS / "paper_sim_jt.yaml", "--port", "70000")
    assert proc.returncode == 2 and "expected a UDP port 1-65535" in proc.stderr
    ext = cli("serve-controller", SCENARIOS / "paper_sim_jt.yaml", "--set", "controller={type: external}")
    assert ext.returncode == 2 and "Traceback" not in ext.stderr
    assert ext.stderr.strip().splitlines()[-1].startswith("error: scenario 'paper_sim_jt': controller.type is external")


def test_the_reference_client_names_a_bad_welcome():
    from facility.external.client import Link

    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # an "emulator" that answers hello with 10 bytes
    fake.bind(("127.0.0.1", 0))
    fake.settimeout(5.0)

    def answer():
        _, addr = fake.recvfrom(100)
        fake.sendto(b"x" * 10, addr)

    th = in_thread(answer)
    try:
        with pytest.raises(ControllerLinkError, match=r"a bad welcome from the emulator \(size\)"):
            Link("127.0.0.1", fake.getsockname()[1], 2.0, 2.0)
    finally:
        th.join(5)
        fake.close()


def test_the_state_packet_carries_the_compensated_wrist_wrench(tmp_path):
    """With the wrist F/T sensor (hil_jt_tool_push: 2 kg tool) flags bit 1 is set and the
    packet's wrench is the cycle's compensated reading, the trace's ft_comp_* of that row."""
    from facility.external.client import Link

    port, seen = free_port(), []

    def client():
        link = Link("127.0.0.1", port, 20.0, 20.0)
        try:
            while True:
                kind, seq = link.receive()
                if kind == P.END:
                    return
                flags = int.from_bytes(link.rx[24:28], "little")
                a, b = P.STATE_F64["wrench"]
                seen.append((flags, link.rx_f64[a:b].copy()))
                link.send_torque(seq, np.zeros(7))
        finally:
            link.close()

    th = in_thread(client)
    scn = load_scenario(SCENARIOS / "hil_jt_tool_push.yaml",
                        {"duration_s": 0.2, "controller": {"type": "external", "port": port, "connect_timeout_s": 20.0},
                         "faults": [{"type": "ee_wrench", "t_s": 0.05, "duration_s": 0.1, "force_N": [5.0, 0.0, 0.0]}]})
    s = run_scenario(scn, tmp_path / "r", handle_sigint=False)
    th.join(10)
    assert s["status"] == "ok", s.get("safety_stop")
    trace = read_trace(tmp_path / "r")[0]
    comp = np.column_stack([trace[f"ft_comp_{a}"] for a in ("fx", "fy", "fz", "tx", "ty", "tz")])
    assert len(seen) == len(comp) == 200
    assert all(flags & P.FLAG_WRENCH for flags, _ in seen)
    np.testing.assert_array_equal(np.array([w for _, w in seen]), comp)
    assert np.abs(comp[100:140, 0]).max() > 1.0  # the 5 N push is in it
