"""The byte protocol between RunViewer and its worker process (see worker.py)."""

from __future__ import annotations

import pickle
import struct

__all__ = ["FRAME", "write_message", "read_message", "read_exact"]

FRAME = struct.Struct("<cI")
_LEN = struct.Struct("<Q")


def write_message(stream, obj) -> None:
    data = pickle.dumps(obj)
    stream.write(_LEN.pack(len(data)) + data)
    stream.flush()


def read_exact(stream, n: int) -> bytes | None:
    data = stream.read(n)
    return data if data is not None and len(data) == n else None


def read_message(stream):
    """The next message, or None at end of stream."""
    head = read_exact(stream, _LEN.size)
    if head is None:
        return None
    body = read_exact(stream, _LEN.unpack(head)[0])
    return None if body is None else pickle.loads(body)
