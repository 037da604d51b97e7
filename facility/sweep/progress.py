"""Sweep progress on stderr: a redrawn bar on a terminal, a line per case otherwise."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress", "format_eta"]


def format_eta(seconds: float | None) -> str:
    """``1m12s``, ``45s``, ``2h03m``; ``?`` before anything is known."""
    if seconds is None:
        return "?"
    s = int(round(seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{s % 3600 // 60:02d}m"


class Progress:
    """Counts finished cases and reports them.

    Args:
        total: number of cases in the sweep.
        stream: where to write (default: stderr).
        tty: redraw one bar line (True) or print a line per case (False); default:
            whether ``stream`` is a terminal.
        width: bar width in characters.
    """

    def __init__(self, total: int, stream: TextIO | None = None, tty: bool | None = None, width: int = 24):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self.total, self.width = total, width
        self.done = self.failed = self.reused = self.ran = 0
        self.to_run = total
        self._t0 = time.perf_counter()
        self._last_len = 0

    def start(self, reused: int, invalid: list[tuple[str, str]]) -> None:
        """Report what is known before anything runs: reused cases and invalid cases (id, reason)."""
        self.reused = reused
        self.failed += len(invalid)
        self.done = reused + len(invalid)
        self.to_run = self.total - self.done
        if not self.tty:
            if reused:
                print(f"{reused} cases reused from an earlier run", file=self.stream, flush=True)
            for cid, reason in invalid:
                print(f"{cid} failed (invalid scenario): {reason}", file=self.stream, flush=True)
        self._t0 = time.perf_counter()
        self._draw()

    def case_done(self, case_id: str, result: dict) -> None:
        self.done += 1
        self.ran += 1
        failed = result.get("status") != "ok"
        self.failed += failed
        if self.tty:
            self._draw()
            return
        w = len(str(self.total))
        wall = result.get("wall_s")
        line = f"[{self.done:>{w}}/{self.total}] {case_id} {result.get('status')}"
        line += f" ({wall:.1f} s)" if wall is not None else ""
        line += f": {result.get('error')}" if failed else ""
        print(line, file=self.stream, flush=True)

    def eta_s(self) -> float | None:
        if not self.ran:
            return None
        elapsed = time.perf_counter() - self._t0
        return elapsed / self.ran * (self.to_run - self.ran)

    def _draw(self) -> None:
        if not self.tty:
            return
        filled = int(self.width * self.done / max(self.total, 1))
        text = (f"[{'#' * filled}{' ' * (self.width - filled)}] {self.done}/{self.total} cases, "
                f"{self.failed} failed")
        if self.reused:
            text += f", {self.reused} reused"
        text += f", ETA {format_eta(self.eta_s())}"
        pad = " " * max(self._last_len - len(text), 0)
        self._last_len = len(text)
        self.stream.write("\r" + text + pad)
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
