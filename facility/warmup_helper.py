"""A cold start's second compiling process: part of the 1 ms kernels compiled on the other core (issue 15).

numba compiles one kernel at a time in a process (its compiler lock), and a cold start's
warm-up (facility/warmup.py) is that compile: CPU-bound, one core busy, the other idle. So
when the command's warm-up finds the cache cold, it first starts this helper, which compiles
one part of the scenario's kernels into numba's cache (``NUMBA_CACHE_DIR`` or the clone's
``__pycache__``, inherited), while the command compiles the controllers' kernels; the command
then waits for the helper and loads its part from the cache. Same sources, same argument types
(the same warm-up calls): the same machine code as a one-process compile, and the same a warm
run loads (tests/test_warmup.py runs both and compares the traces).

The helper's part (``PARTS``): the lab's kernels (facility.kernels.warm_up_lab: the KUKA servo,
the pose chain, the momentum-form base and the compiled KUKA IK, about half of a facility run's
compile: numba's compile events), the supervisor's check and the Stribeck friction.

Used only by a command's own warm-up on a cold cache with two cores or more (``facility run``,
a local sweep's warm-up before its workers start); never by a sweep worker or a warm start, so
it never oversubscribes the cores. It runs in the command's process group (a Ctrl-C reaches
both), prints nothing (a failure of the helper leaves its part to the command, which compiles
what the cache lacks), and is stopped and reaped if the command's warm-up ends by an exception.
"""

from __future__ import annotations

import os
import subprocess
import sys

__all__ = ["PARTS", "parts_for", "start", "join", "stop", "main"]

PARTS = ("lab", "check_row", "friction")
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def parts_for(scn) -> tuple[str, ...]:
    """The helper's parts for a run of ``scn`` (empty: nothing worth a second process)."""
    if scn.plant != "facility":  # the reference plant has no lab kernels: its compile stays in one process
        return ()
    return ("lab", "check_row") + (("friction",) if scn.arm.friction.model == "stribeck" else ())


def start(parts: tuple[str, ...]) -> subprocess.Popen | None:
    """Start the helper on ``parts`` (None if there is nothing to do, one core, or it cannot start)."""
    if not parts or (os.cpu_count() or 1) < 2:
        return None
    try:
        # this process's sources (the folder holding facility/), whatever the child's sys.path: the same stamps
        code = f"import sys; sys.path.insert(0, {_ROOT!r}); from facility.warmup_helper import main; main(sys.argv[1:])"
        return subprocess.Popen([sys.executable, "-c", code, *parts], stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=dict(os.environ))
    except OSError:
        return None


def join(proc: subprocess.Popen | None) -> None:
    """Wait for the helper to finish (its part is then in numba's cache, or left to the caller)."""
    if proc is not None:
        proc.wait()


def stop(proc: subprocess.Popen | None) -> None:
    """End the helper if it still runs (the command's warm-up failed or was interrupted) and reap it."""
    if proc is None or proc.poll() is not None:
        return
    proc.kill()
    proc.wait()


def _compile(part: str) -> None:
    if part == "lab":
        from facility.kernels import warm_up_lab

        warm_up_lab()
    elif part == "check_row":
        from facility.warmup import warm_up_check_row

        warm_up_check_row()
    elif part == "friction":
        from facility.friction import warm_up as warm_up_friction

        warm_up_friction()
    else:
        raise ValueError(f"warmup_helper: unknown part {part!r}; choose from {list(PARTS)}")


def main(argv: list[str]) -> int:
    for part in argv:
        _compile(part)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
