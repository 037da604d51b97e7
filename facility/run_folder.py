"""Run folders written atomically, and names from input kept inside their folder.

A run never writes into its final folder ``DIR``. It writes into a hidden sibling,
``<parent>/.<name>.partial-<pid>-<random>`` (same parent, so same filesystem: the
final rename is atomic), and ``RunFolder.commit`` renames that to ``DIR`` when the run
has ended. So ``DIR`` either does not exist or holds a finished run, and:

* an existing ``DIR`` is refused unless ``force``; with ``force`` the old folder is moved
  aside (``.<name>.old-<pid>-<random>``), the new one renamed into place, then the old
  one deleted: a run that fails never destroys the previous one;
* a killed run leaves its partial folder, whose ``journal.arrows`` (flushed every
  100 ms) is the crash record; ``facility recover DIR`` finds it (``find_partial``);
* a run that raises before it recorded anything (a bad model, a viewer that cannot
  start: ``run_scenario`` fails before its loop) leaves nothing: ``RunFolder.abandon``
  deletes a partial folder without journal rows, and keeps one with rows (a run that
  raised after its loop, e.g. a full disk while writing trace.parquet) for ``recover``.
  A sweep case is committed even then: its case.json says why it failed;
* while a run goes its process holds an ``flock`` on the partial folder, so ``recover``
  never takes the folder of a live run (the lock dies with the process, even on SIGKILL).

``safe_join`` and ``check_safe_name`` keep names that come from input (a scenario's
``name``, a sweep's name, case ids) from leading outside the folder they belong in.
"""

from __future__ import annotations

import errno
import fcntl
import glob
import os
import re
import secrets
import shutil
from pathlib import Path
from typing import Annotated

from pydantic import BeforeValidator, Field

from facility.errors import RunDirError

__all__ = ["RunFolder", "SafeName", "check_safe_name", "safe_join", "run_target", "check_target",
           "find_partial", "final_of_partial", "is_live", "check_not_live", "replace_folder",
           "journal_has_rows", "PARTIAL_TAG"]

PARTIAL_TAG = ".partial-"
_OLD_TAG = ".old-"
_PARTIAL_RE = re.compile(r"\.(?P<name>.+)\.partial-\d+-[0-9a-f]+")
SAFE_NAME_MAX = 100
_SAFE_NAME_RE = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")
# Files by which a folder is recognised as a run (or a sweep case): --force replaces only those.
_RUN_MARKERS = ("summary.json", "trace.parquet", "journal.arrows", "case.json", "run.rrd")


# ------------------------------------------------------------------ names from input
def check_safe_name(value: str) -> str:
    """``value`` if it can name a file or folder on its own, else ValueError saying why.

    Letters, digits, ``.``, ``_``, ``-``, not starting with ``.`` (no hidden names, no
    ``..``), at most 100 characters: such a name cannot hold a path separator, cannot
    climb out of its folder and works in a shell and on every filesystem.
    """
    if not isinstance(value, str):
        return value  # not ours to judge: the schema's type check reports it
    if len(value) > SAFE_NAME_MAX or not _SAFE_NAME_RE.fullmatch(value):
        shown = value if len(value) <= 40 else value[:40] + "..."
        raise ValueError(f"{shown!r} is not a safe file name: use letters, digits, '.', '_' and '-', "
                         f"not starting with '.', at most {SAFE_NAME_MAX} characters")
    return value


# A str field restricted to check_safe_name; the JSON Schema carries the same rule. (The
# Field must come first: after a validator pydantic drops its pattern from the schema.)
SafeName = Annotated[str, Field(pattern=r"^[A-Za-z0-9_-][A-Za-z0-9._-]*$", max_length=SAFE_NAME_MAX),
                     BeforeValidator(check_safe_name)]


def safe_join(folder: str | Path, name: str) -> Path:
    """``folder / name``, refused (RunDirError) unless it resolves strictly inside ``folder``.

    For every file or folder named from input: an absolute name, ``..``, a separator or a
    symbolic link pointing elsewhere would otherwise write outside ``folder``.
    """
    folder = Path(folder)
    if not isinstance(name, str) or not name or "\0" in name or Path(name).is_absolute():
        raise RunDirError(f"{folder}: {name!r} is not a relative name inside it")
    base = folder.resolve()
    target = (base / name).resolve()
    if target == base or not target.is_relative_to(base):
        raise RunDirError(f"{folder}: {name!r} would resolve to {target}, outside the folder; refused")
    return folder / name


# ------------------------------------------------------------------ the final folder
def run_target(out: str | Path) -> Path:
    """The final run folder for ``--out out``: its parent resolved, its own name kept.

    The parent is resolved so the partial folder is created beside the real target
    (same filesystem); ``.`` or ``..`` as the last part are resolved to a real name.
    """
    out = Path(out)
    if out.name in ("", ".", ".."):
        out = out.resolve()
    if not out.name:
        raise RunDirError(f"{out}: cannot be a run folder")
    return out.parent.resolve() / out.name


def _is_empty_dir(path: Path) -> bool:
    return path.is_dir() and not any(path.iterdir())


def _looks_like_run(path: Path) -> bool:
    return path.is_dir() and any((path / m).exists() for m in _RUN_MARKERS)


def check_target(final: Path, force: bool) -> None:
    """Refuse (RunDirError) a final folder that must not be replaced.

    Without ``force`` an existing non-empty ``final`` is refused. Even with ``force`` a
    symbolic link, a file, or a folder that does not look like a run (none of
    summary.json, trace.parquet, journal.arrows, case.json, run.rrd) is refused, so a
    mistyped ``--out ~ --force`` cannot delete a home folder.
    """
    if final.is_symlink():
        raise RunDirError(f"{final}: is a symbolic link; give the folder it points to")
    if not final.exists() or _is_empty_dir(final):
        return
    if not final.is_dir():
        raise RunDirError(f"{final}: exists and is not a folder")
    if not force:
        raise RunDirError(f"{final}: already exists; pass --force to replace it")
    if not _looks_like_run(final):
        raise RunDirError(f"{final}: exists and does not look like a run folder (no summary.json, "
                          "trace.parquet or journal.arrows); refusing to replace it, even with --force")


def _sibling(final: Path, tag: str) -> Path:
    return final.parent / f".{final.name}{tag}{os.getpid()}-{secrets.token_hex(4)}"


def _rename(src: Path, final: Path) -> None:
    """Rename ``src`` to ``final``; the kernel itself refuses a non-empty ``final`` (no race)."""
    try:
        os.rename(src, final)
    except OSError as exc:
        if exc.errno in (errno.ENOTEMPTY, errno.EEXIST):
            raise RunDirError(f"{final}: already exists; pass --force to replace it") from None
        if exc.errno == errno.ENOTDIR:
            raise RunDirError(f"{final}: exists and is not a folder") from None
        raise RunDirError(f"{final}: cannot rename {src.name} to it: {exc.strerror}") from None


def _swap(src: Path, final: Path) -> None:
    """Old ``final`` aside, ``src`` into its place, then the old one deleted (put back on failure)."""
    old = _sibling(final, _OLD_TAG)
    try:
        os.rename(final, old)
    except OSError as exc:
        raise RunDirError(f"{final}: cannot move it aside: {exc.strerror}") from None
    try:
        os.rename(src, final)
    except OSError as exc:
        os.rename(old, final)
        raise RunDirError(f"{final}: cannot rename {src.name} to it: {exc.strerror}") from None
    shutil.rmtree(old, ignore_errors=True)


def replace_folder(src: Path, final: Path, force: bool) -> Path:
    """Rename the finished folder ``src`` to ``final``; returns ``final``.

    Without ``force`` (or when ``final`` is missing or empty) one rename, which refuses
    a non-empty ``final``. With ``force`` an existing run folder is swapped out
    (``_swap``): until ``src`` is in place the old folder is intact. On failure ``src``
    is left where it is and the error says so.
    """
    _sync_folder(src)  # the files reach the disk before the rename makes them the run
    try:
        if force and final.exists() and not _is_empty_dir(final):
            check_target(final, force=True)  # still a run folder, not a link or a file
            _swap(src, final)
        else:
            _rename(src, final)
    except RunDirError as exc:
        raise RunDirError(f"{exc}; the run is kept in {src}") from None
    _sync_dir(final.parent)  # and the rename itself survives a power loss
    return final


def _sync_folder(folder: Path) -> None:
    """fsync every file of ``folder`` and the folder (best effort: not every filesystem can)."""
    for f in folder.iterdir():
        if f.is_file() and not f.is_symlink():
            _fsync(f, os.O_RDONLY)
    _sync_dir(folder)


def _sync_dir(folder: Path) -> None:
    _fsync(folder, os.O_RDONLY | os.O_DIRECTORY)


def _fsync(path: Path, flags: int) -> None:
    try:
        fd = os.open(path, flags)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# ------------------------------------------------------------------ partial folders
def _lock(path: Path) -> int | None:
    """A non-blocking exclusive flock on the folder ``path``; its fd, or None if held elsewhere."""
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    except OSError:
        pass  # a filesystem without flock: the folder is usable, only not protected
    return fd


def _unlock(fd: int | None) -> None:
    if fd is not None:
        os.close(fd)  # closing the only descriptor releases the flock


def journal_has_rows(folder: Path) -> bool:
    """Whether ``folder/journal.arrows`` holds at least one complete block of rows."""
    import pyarrow as pa
    import pyarrow.ipc as ipc

    from facility.trace import JOURNAL_NAME

    try:
        with open(folder / JOURNAL_NAME, "rb") as fh:
            return ipc.open_stream(fh).read_next_batch().num_rows > 0
    except (OSError, StopIteration, pa.ArrowInvalid):
        return False


def final_of_partial(path: Path) -> Path | None:
    """``runs/x`` for a partial folder ``runs/.x.partial-<pid>-<hex>``, else None."""
    m = _PARTIAL_RE.fullmatch(Path(path).name)
    return Path(path).parent / m.group("name") if m else None


def _recorded(partial: Path) -> Path | None:
    """What a partial folder recorded: its journal, or its trace.parquet (a run that ended
    and deleted its journal, but did not get to rename its folder), else None."""
    from facility.trace import JOURNAL_NAME, TRACE_NAME

    for name in (JOURNAL_NAME, TRACE_NAME):
        if (partial / name).is_file():
            return partial / name
    return None


def find_partial(final: Path) -> Path | None:
    """The newest partial folder of ``final`` that holds a journal or a trace, or None.

    Partial folders still locked by a running process are skipped; if only such
    folders exist, RunDirError says so (recovering a live run would take its folder).
    """
    parent = final.parent
    if not parent.is_dir():
        return None
    found = [p for p in parent.glob(f".{glob.escape(final.name)}{PARTIAL_TAG}*")
             if final_of_partial(p) == final and _recorded(p) is not None]
    free = [p for p in found if not is_live(p)]
    if found and not free:
        check_not_live(found[0])
    return max(free, key=lambda p: _recorded(p).stat().st_mtime_ns, default=None)


def is_live(partial: Path) -> bool:
    """Whether a running process holds the lock of this partial folder (it is being written)."""
    fd = _lock(partial)
    _unlock(fd)
    return fd is None


def check_not_live(partial: Path) -> None:
    """Refuse (RunDirError) a partial folder a running process is still writing."""
    if is_live(partial):
        raise RunDirError(f"{partial}: is still being written by a running process; let it end or stop it first")


class RunFolder:
    """The partial folder a run writes into, then ``commit`` (rename into place) or ``abandon``.

    Creating one checks the final folder (``check_target``), creates the partial folder
    (and missing parents) and locks it for this process.
    """

    def __init__(self, final: str | Path, force: bool = False) -> None:
        self.final = run_target(final)
        self.force = force
        check_target(self.final, force)
        try:
            self.final.parent.mkdir(parents=True, exist_ok=True)
            self.path = _sibling(self.final, PARTIAL_TAG)
            self.path.mkdir()
        except OSError as exc:
            raise RunDirError(f"{self.final}: cannot create the run folder: {exc.strerror}") from None
        self._fd = _lock(self.path)

    def commit(self) -> Path:
        """Rename the partial folder to the final one (see ``replace_folder``); returns it."""
        try:
            return replace_folder(self.path, self.final, self.force)
        finally:
            self._release()

    def discard(self) -> None:
        """Delete the partial folder whatever it holds (a run refused before its start: nothing is kept)."""
        try:
            shutil.rmtree(self.path, ignore_errors=True)
        finally:
            self._release()

    def abandon(self) -> Path | None:
        """After a failure: keep the partial folder if its journal holds rows or its trace is
        written (returns it, the crash record for ``facility recover``), else delete it
        (nothing was recorded)."""
        from facility.trace import TRACE_NAME

        try:
            if journal_has_rows(self.path) or (self.path / TRACE_NAME).is_file():
                return self.path
            shutil.rmtree(self.path, ignore_errors=True)
            return None
        finally:
            self._release()

    def _release(self) -> None:
        fd, self._fd = self._fd, None
        _unlock(fd)
