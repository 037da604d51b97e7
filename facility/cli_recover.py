"""``facility recover``: a killed run's trace rebuilt from its journal (facility/trace.py)."""

from __future__ import annotations

from pathlib import Path

from facility.errors import RunDirError

__all__ = ["cmd_recover"]


def _recover_partial(partial: Path, final: Path, force: bool) -> tuple[Path, int]:
    """Rebuild the trace of a killed run's partial folder, then rename it to ``final``.

    A partial folder that already holds trace.parquet (the run ended; only the rename
    was missed) keeps its trace, which has the run's status in its metadata.
    """
    import pyarrow.parquet as pq

    from facility.run_folder import check_not_live, check_target, replace_folder
    from facility.trace import TRACE_NAME

    check_not_live(partial)
    try:
        check_target(final, force)
    except RunDirError as exc:
        raise RunDirError(f"{exc}; the killed run is in {partial}") from None
    if (partial / TRACE_NAME).is_file():
        rows = pq.read_metadata(partial / TRACE_NAME).num_rows
    else:
        rows = _recover_journal(partial)[1]
    replace_folder(partial, final, force)
    return final / TRACE_NAME, rows


def _recover_journal(folder: Path) -> tuple[Path, int]:
    """``recover_journal``, its complaint about a damaged journal as a one-line RunDirError."""
    from facility.trace import JOURNAL_NAME, recover_journal

    if not (folder / JOURNAL_NAME).is_file():
        raise RunDirError(f"{folder}: no {JOURNAL_NAME} to recover")
    try:
        return recover_journal(folder)
    except ValueError as exc:
        raise RunDirError(str(exc)) from None


def cmd_recover(args) -> int:
    """Recover ``DIR``: from a killed run's partial folder ``.DIR.partial-*`` beside it
    (renamed to DIR), else from ``DIR/journal.arrows`` in place."""
    from facility.run_folder import final_of_partial, find_partial, run_target
    from facility.trace import JOURNAL_NAME

    given = run_target(args.dir)
    final = final_of_partial(given)  # DIR may name the partial folder itself
    partial = given if final is not None else find_partial(given)
    if partial is not None:
        path, rows = _recover_partial(partial, final or given, args.force)
    elif (given / JOURNAL_NAME).exists():
        if (given / "summary.json").exists() and not args.force:
            # A finished run: rebuilding its trace would drop the run's own (status) metadata.
            raise RunDirError(f"{args.dir}: holds a finished run (summary.json); pass --force to rebuild "
                              f"its trace.parquet from {JOURNAL_NAME} anyway")
        path, rows = _recover_journal(given)
    else:
        raise RunDirError(f"{args.dir}: no {JOURNAL_NAME} to recover, in it or in a partial folder "
                          f".{given.name}.partial-* beside it")
    print(f"recovered {rows} rows into {path}")
    return 0  # EXIT_OK (facility/cli.py)
