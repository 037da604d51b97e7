"""RunViewer: a run streamed to rerun while the 1 ms loop goes, at almost no cost to it.

The loop calls ``on_block(recorder, k)`` after every block of 100 rows and ``finish`` at
the end. The viewer hands each block to its worker process (facility.viewer.worker)
with one ``writev`` into a 1 MiB pipe; the worker does every rerun call (see core.py)
on the other core. Measured on the 2-core VM: in-process sends cost the loop ~6 us per
cycle and 0.7-1.5 ms per send, enough to overrun paced 1 ms cycles; the hand-over costs
well under 1 us per cycle.
"""

from __future__ import annotations

import fcntl
import os
import pickle
import select
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from facility.errors import FacilityError
from facility.viewer.core import ViewerCore, ViewerSpec
from facility.viewer.display_model import scene_specs, servicer_display_model
from facility.viewer.sinks import VIEWER_MODES, check_display
from facility.viewer.protocol import FRAME, read_message, write_message

__all__ = ["RunViewer", "ViewerStats", "servicer_display_model"]

_F_SETPIPE_SZ = 1031  # Linux fcntl
_PIPE_BYTES = 1 << 20
_START_TIMEOUT_S = 60.0
_FINISH_TIMEOUT_S = 120.0
_MAX_FRAME_ROWS = 10_000
_SERVE_CLOSE_S = 1.0  # after the run: run.rrd is complete, a slow worker is killed
SEND_PERIOD_S = {"save": 1.0, "spawn": 0.25, "web": 0.25}
# The live viewer's rates. 100 Hz bins: a 10 ms peak still shows at its height, 5x fewer
# points than every cycle; 20 Hz bodies: smooth to the eye at the arm's speeds (a 9 s move).
LIVE_PLOT_HZ = 100.0
LIVE_TRANSFORM_HZ = 20.0


@dataclass
class ViewerStats:
    """Wall time the viewer took inside the loop's hooks (``finish`` not included)."""

    hook_calls: int = 0
    hook_s: float = 0.0
    hook_max_s: float = 0.0
    sends: int = 0  # send_dataframe calls the worker made


class RunViewer:
    """A run's live 3D scene and plots in rerun.

    Args:
        mode: "save" writes ``out_dir/run.rrd`` (no display needed); "spawn" opens the
            native viewer live; "web" serves the web viewer on 127.0.0.1 and prints its
            URL on stderr; "none" does nothing. spawn and web also write run.rrd when
            ``out_dir`` is given.
        out_dir: the run folder.
        plant: the plant the loop runs (its ``model``/``data``; on the facility also its
            ``servicer_model``, shown in the inertial frame as a second 3D view).
        columns: the trace columns (``TraceRecorder.columns``).
        decimate_hz: rate of the 3D body transforms in run.rrd [Hz]; its plots get every cycle.
        live_plot_hz, live_transform_hz: what the live viewer (spawn, web) gets: the plots
            as min/max bins at ``live_plot_hz`` (two samples a bin; 0: every cycle) and the
            bodies at ``live_transform_hz`` [Hz]. The browser cannot take every cycle
            (docs/viewer.md); run.rrd is not decimated.
        send_period_s: simulated time the worker gathers per send [s]; default 1.0 for
            "save", 0.25 for the live modes. A send costs per entity, not per row, so
            longer periods cost the worker less; a live view lags by about this much.
        max_entities_per_send: entities per ``send_dataframe`` call.
        linger: web mode only: after the run, keep serving until Ctrl-C if the caller
            asks (``finish(keep_serving=True)``, then ``serve``).
        in_process: do the rerun work inside the hooks instead of in the worker
            process (debugging; the loop then pays for it).
        spawn_port, grpc_port, web_port: the native viewer's port (default 9876); the
            web mode's gRPC and HTTP ports (default: free ones).
        title: the recording's name (default: the output folder's name).
        scenario: the run's scenario: its tool and client in the 3D views where the plant's
            model lacks them, the probe where the force arrows start (optional).
        truth: an orbit truth follows the run (facility/truth): the layout gets the truth's
            plots, and ``finish`` keeps the worker for ``start_ghost`` / ``end_ghost``
            (facility/viewer/ghost.py); the caller closes the viewer (``serve`` or ``close``).
    """

    def __init__(self, mode: str = "save", out_dir: Path | None = None, plant=None, columns: list[str] | None = None,
                 decimate_hz: float = 50.0, send_period_s: float | None = None, max_entities_per_send: int = 16,
                 linger: bool = True, in_process: bool = False, spawn_port: int = 9876,
                 grpc_port: int | None = None, web_port: int | None = None, title: str | None = None,
                 live_plot_hz: float = LIVE_PLOT_HZ, live_transform_hz: float = LIVE_TRANSFORM_HZ,
                 scenario=None, truth: bool = False) -> None:
        if mode not in VIEWER_MODES:
            raise FacilityError(f"viewer mode {mode!r} is unknown; choose one of {list(VIEWER_MODES)}")
        self.mode = mode
        self.stats = ViewerStats()
        self.url: str | None = None
        self.rrd_path: Path | None = None
        self._core: ViewerCore | None = None
        self._proc: subprocess.Popen | None = None
        self._failed = False
        self._rows_seen = 0
        self._truth = bool(truth)
        self._serve_after = False  # web mode, asked to keep serving after the run
        self._ghost_pending = False
        self.ghost: dict | None = None  # what the truth's ghost sent (ghost.write_ghost), once it has
        if mode == "none":
            return
        if plant is None or not columns:
            raise FacilityError(f"viewer {mode!r} needs the plant and the trace columns")
        if mode == "save" and out_dir is None:
            raise FacilityError("viewer 'save' writes run.rrd into the run's output folder, but none was given")
        if mode == "spawn":
            check_display()
        self.columns = list(columns)
        self._linger = linger
        if send_period_s is None:
            send_period_s = SEND_PERIOD_S[mode]
        ports = {"spawn_port": spawn_port, "grpc_port": grpc_port, "web_port": web_port}
        # ``title``: the run's name as the user knows it (out_dir may be a partial folder).
        label = title or (Path(out_dir).name if out_dir is not None else None)
        name = f"{label} ({plant.name})" if label else plant.name
        tool = scenario.arm.tool if scenario is not None else None
        probe = tuple(tool.probe_tip_m) if tool is not None and tool.probe_radius_m > 0 else (0.0, 0.0, 0.0)
        spec = ViewerSpec(mode, Path(out_dir) if out_dir is not None else None, self.columns,
                          scene_specs(plant, scenario), float(plant.model.opt.timestep), decimate_hz, send_period_s,
                          max_entities_per_send, name, ports, live_plot_hz, live_transform_hz, probe,
                          truth=self._truth)
        if in_process:
            self._core = ViewerCore(spec)
            self.url, self.rrd_path = self._core.sink.url, self._core.sink.rrd_path
        else:
            self._start_worker(spec)
        if self.url:
            print(f"rerun web viewer: {self.url}", file=sys.stderr)

    # ------------------------------------------------------------------ worker
    def _start_worker(self, spec: ViewerSpec) -> None:
        linux = sys.platform.startswith("linux")
        # The worker asks for SIGTERM on our death itself (no preexec_fn in this process).
        self._proc = subprocess.Popen([sys.executable, "-m", "facility.viewer.worker"], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE)
        if linux:
            try:
                fcntl.fcntl(self._proc.stdin.fileno(), _F_SETPIPE_SZ, _PIPE_BYTES)
            except OSError:
                pass  # a smaller pipe only means the hand-over may wait for the worker
        write_message(self._proc.stdin, spec)
        reply = self._reply(_START_TIMEOUT_S)
        if reply is None or reply[0] != "ready":
            self._stop_worker()
            why = reply[1] if reply else "the viewer worker exited during start-up (see the lines above)"
            raise FacilityError(why)
        _, self.url, rrd = reply
        self.rrd_path = Path(rrd) if rrd else None
        self._fd = self._proc.stdin.fileno()

    def _reply(self, timeout_s: float):
        ready, _, _ = select.select([self._proc.stdout], [], [], timeout_s)
        return read_message(self._proc.stdout) if ready else None

    def _write(self, kind: bytes, rows: np.ndarray | None = None) -> None:
        parts = [FRAME.pack(kind, 0 if rows is None else len(rows))]
        if rows is not None:
            parts.append(memoryview(np.ascontiguousarray(rows)).cast("B"))
        total = sum(len(p) for p in parts)
        done = os.writev(self._fd, parts)
        if done < total:  # a blocking pipe writes it all unless a signal came in between
            rest = memoryview(b"".join(bytes(p) for p in parts))[done:]
            while len(rest):
                rest = rest[os.write(self._fd, rest):]

    def _stop_worker(self, wait_s: float = 10.0) -> None:
        proc, self._proc = self._proc, None
        if proc is None:
            return
        try:
            proc.stdin.close()
        except OSError:
            pass
        try:
            proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:  # its web server dies with it (PR_SET_PDEATHSIG)
            proc.kill()
            proc.wait()
        proc.stdout.close()

    # ------------------------------------------------------------------ hooks
    def on_block(self, recorder, k: int) -> None:
        """The loop completed cycle ``k - 1``; hand over the rows since the last call."""
        if self._failed or (self._proc is None and self._core is None):
            return
        t0 = time.perf_counter()
        self._hand_over(self._new_rows(recorder, k))
        dt = time.perf_counter() - t0
        st = self.stats
        st.hook_calls += 1
        st.hook_s += dt
        st.hook_max_s = max(st.hook_max_s, dt)

    def finish(self, recorder, events: list[tuple[float, str]] = (), keep_serving: bool = False) -> bool:
        """Send the rest and ``events`` ((t_s, text), e.g. a safety stop) and complete run.rrd.

        Returns True if the viewer is still open: web mode with ``keep_serving`` (and
        ``linger``), where the caller renames the run folder, then calls ``serve``, or any
        mode with ``truth``, where the caller first draws the truth's ghost. Otherwise
        everything is closed when this returns.
        """
        if self._proc is None and self._core is None:
            return False
        keep = False
        try:
            rows = recorder.array()[self._rows_seen:]
            for i in range(0, len(rows), _MAX_FRAME_ROWS):
                self._hand_over(rows[i:i + _MAX_FRAME_ROWS])
            for t_s, text in events:
                self._event(t_s, text)
            if not self._failed:
                self._finish_sends()
            self._serve_after = self.mode == "web" and self._linger and keep_serving and not self._failed
            keep = self._serve_after or (self._truth and not self._failed)
        finally:
            if not keep:
                self._close()
        return keep

    def serve(self, stream=None) -> None:
        """Web mode after ``finish(keep_serving=True)``: say so on its own line, serve the
        finished run until Ctrl-C, SIGTERM (as KeyboardInterrupt, see facility.cli) or the
        viewer's exit, then close at once (run.rrd is already complete)."""
        stream = stream or sys.stderr
        if self._proc is None and self._core is None:
            return
        if not self._serve_after:  # kept only for the truth's ghost
            self._close(wait_s=_SERVE_CLOSE_S)
            return
        try:
            print(f"rerun web viewer: {self.url} still serving the finished run; press Ctrl-C to stop",
                  file=stream, flush=True)
            self._wait_for_interrupt()
        finally:
            self._close(wait_s=_SERVE_CLOSE_S)

    # ------------------------------------------------------------------ the truth's ghost
    def start_ghost(self, truth_dir: Path) -> bool:
        """After ``finish``: have the worker draw the orbit truth in ``truth_dir`` (inside the
        run's folder: ``RUN/truth``) into ``truth_dir/ghost.rrd`` and the live viewer
        (ghost.py), on its own core while the caller goes on; ``end_ghost`` waits for it.
        False if the viewer is closed, failed or was not built with ``truth``."""
        from facility.viewer.ghost import GhostRequest

        if not self._truth or self._failed or self._ghost_pending or (self._proc is None and self._core is None):
            return False
        request = GhostRequest(Path(truth_dir).parent, Path(truth_dir))
        try:
            if self._core is not None:
                self.ghost = self._core.add_ghost(request)
                return True
            self._write_bytes(b"G", pickle.dumps(request))
        except Exception as exc:  # noqa: BLE001 - the ghost is extra: one line, the run stands
            print(f"viewer: the orbit truth's ghost failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            return False
        self._ghost_pending = True
        return True

    def end_ghost(self, timeout_s: float = _FINISH_TIMEOUT_S) -> dict | None:
        """Wait for the ghost ``start_ghost`` asked for; its summary (ghost.write_ghost), or None
        (a failure is one line on stderr, never raised: the run and its truth stand)."""
        if not self._ghost_pending:
            return self.ghost
        self._ghost_pending = False
        t0 = time.perf_counter()
        try:
            reply = self._reply(timeout_s)
        except OSError as exc:
            reply = ("ghost_error", str(exc))
        if reply is not None and reply[0] == "ghost":
            self.ghost = {**reply[1], "wait_s": time.perf_counter() - t0}  # what the caller waited [s]
            return self.ghost
        why = reply[1] if reply is not None else f"the viewer worker did not answer within {timeout_s:g} s"
        print(f"viewer: the orbit truth's ghost failed: {why}", file=sys.stderr)
        return None

    # ------------------------------------------------------------------ work
    def _new_rows(self, recorder, k: int) -> np.ndarray:
        need = k - self._rows_seen
        block = recorder.current_block()
        if need <= len(block):
            return block[len(block) - need:]
        return recorder.array()[self._rows_seen:k]  # the recorder flushed in between

    def _hand_over(self, rows: np.ndarray) -> None:
        if self._failed or len(rows) == 0:
            return
        try:
            if self._core is not None:
                self._core.add_rows(rows)
            else:
                self._write(b"B", rows)
        except Exception as exc:  # noqa: BLE001 - the run matters more than its picture
            self._fail(exc)
        self._rows_seen += len(rows)

    def _event(self, t_s: float, text: str) -> None:
        if self._failed:
            return
        try:
            if self._core is not None:
                self._core.add_event(t_s, text)
            else:
                data = pickle.dumps((float(t_s), str(text)))
                self._write_bytes(b"E", data)
        except Exception as exc:  # noqa: BLE001 - the run matters more than its picture
            self._fail(exc)

    def _write_bytes(self, kind: bytes, data: bytes) -> None:
        view = memoryview(FRAME.pack(kind, len(data)) + data)
        while len(view):
            view = view[os.write(self._fd, view):]

    def _finish_sends(self) -> None:
        if self._core is not None:
            self._core.finish()
            self.stats.sends = self._core.sends
            return
        try:
            self._write(b"F")
            reply = self._reply(_FINISH_TIMEOUT_S)
        except OSError as exc:
            self._fail(exc)
            return
        if reply is None or reply[0] != "done":
            self._fail(RuntimeError("the viewer worker did not finish (see the lines above)"))
        else:
            self.stats.sends = reply[1]

    def _wait_for_interrupt(self) -> None:
        if self._core is not None:
            self._core.sink.wait_for_interrupt()
            return
        try:
            while self._proc is not None and self._proc.poll() is None:
                time.sleep(0.1)
        except KeyboardInterrupt:
            pass

    def abort(self) -> None:
        """The run failed: stop the worker without waiting (no lingering web viewer)."""
        self._close()

    def close(self) -> None:
        """Close the viewer (a no-op once closed)."""
        self._close(wait_s=_SERVE_CLOSE_S)

    def _close(self, wait_s: float = 10.0) -> None:
        if self._core is not None:
            core, self._core = self._core, None
            core.close()
        if self._proc is not None:
            try:
                self._write(b"C")
            except OSError:
                pass
            self._stop_worker(wait_s)

    def _fail(self, exc: Exception) -> None:
        self._failed = True
        print(f"viewer: stopped after {type(exc).__name__}: {exc}; the run goes on without it", file=sys.stderr)
