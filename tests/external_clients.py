"""Clients for tests/test_external_controller.py: well-behaved until told otherwise.

Run as a script (``python tests/external_clients.py stall PORT AT_S STALL_S``, or
``late-replay PORT LATE_AT_S LATE_S REPLAY_AT_S``) it is a client of the realtime tests,
in its own process (a thread would share the paced loop's interpreter lock and miss
packets for that reason alone).
"""

from __future__ import annotations

import struct
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from facility.external import protocol as P  # noqa: E402
from facility.external.client import Link  # noqa: E402

D_NMS_PER_RAD = 2.0  # joint damping of these clients, as examples/c_client


def damping(link: Link) -> np.ndarray:
    a, b = P.STATE_F64["qd_radps"]
    return -D_NMS_PER_RAD * link.rx_f64[a:b]


def misbehave(port: int, bad: str, at_seq: int, timeout_s: float = 20.0) -> None:
    """Answer with joint damping; at state ``at_seq`` send the ``bad`` packet instead, then
    keep answering (the emulator must have stopped listening to us)."""
    link = Link("127.0.0.1", port, timeout_s, timeout_s)
    if bad == "second_hello":  # as if the welcome had been slow: a repeated hello queued before the first command
        link.sock.send(P.header_bytes(P.HELLO) + P.N_JOINTS.to_bytes(4, "little") + bytes(4))
    try:
        while True:
            kind, seq = link.receive()
            if kind == P.END:
                return
            tau = damping(link)
            if seq != at_seq:
                link.send_torque(seq, tau)
                continue
            link.tx_u64[1] = seq
            link.tx_f64[2:9] = tau
            pkt = bytearray(link.tx)
            if bad == "size":
                pkt = pkt[:-1]
            elif bad == "magic":
                pkt[0:4] = struct.pack("<I", 0xDEADBEEF)
            elif bad == "version":
                pkt[4:6] = struct.pack("<H", P.PROTOCOL_VERSION + 1)
            elif bad == "kind":
                pkt[6:8] = struct.pack("<H", P.STATE)
            elif bad == "replayed":
                pkt[8:16] = struct.pack("<Q", seq - 1)
            elif bad == "future":
                pkt[8:16] = struct.pack("<Q", seq + 1)
            elif bad == "nan":
                pkt[16 + 8 * 3:16 + 8 * 4] = struct.pack("<d", float("nan"))
            elif bad == "limit":
                pkt[16 + 8 * 5:16 + 8 * 6] = struct.pack("<d", 1e4)
            elif bad == "second_hello":  # then a normal client
                link.send_torque(seq, tau)
                continue
            elif bad == "silent":
                continue
            elif bad == "close":  # answers this state, then the client process goes away
                link.send_torque(seq, tau)
                return
            else:
                raise ValueError(bad)
            link.sock.send(bytes(pkt))
    except Exception:  # noqa: BLE001 - the emulator closed on us: fine
        return
    finally:
        link.close()


def stall(port: int, stall_at_s: float, stall_s: float) -> int:
    """Joint damping plus a 1 Nm, 2 Hz sine on every joint (so every command differs from
    the last), answering at once, except one stall of ``stall_s`` at ``stall_at_s``."""
    link = Link("127.0.0.1", port, 30.0, 30.0)
    stalled = False
    while True:
        kind, seq = link.receive()
        if kind == P.END:
            return 0
        t_s = link.rx_f64[2]
        if not stalled and t_s >= stall_at_s:
            stalled = True
            time.sleep(stall_s)
        link.send_torque(seq, damping(link) + np.sin(2 * np.pi * 2.0 * t_s))


def late_then_replay(port: int, late_at_s: float, late_s: float, replay_at_s: float) -> int:
    """Like ``stall`` (a ``late_s`` pause at ``late_at_s``, shorter than the hold), then from
    ``replay_at_s`` on every command is sent twice: the second copy is a replay. Every one, not
    only the first: if the first answer was late itself (a loaded machine descheduled this
    process), the emulator drops it and its copy as late, rightly, and the next pair is the
    test."""
    link = Link("127.0.0.1", port, 30.0, 30.0)
    late = False
    while True:
        kind, seq = link.receive()
        if kind == P.END:
            return 0
        t_s = link.rx_f64[2]
        if not late and t_s >= late_at_s:
            late = True
            time.sleep(late_s)
        link.send_torque(seq, damping(link) + np.sin(2 * np.pi * 2.0 * t_s))
        if t_s >= replay_at_s:
            link.sock.send(link.tx)


if __name__ == "__main__":
    if sys.argv[1] == "misbehave":
        sys.exit(misbehave(int(sys.argv[2]), sys.argv[3], int(sys.argv[4])))
    if sys.argv[1] == "stall":
        sys.exit(stall(int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])))
    sys.exit(late_then_replay(int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5])))
