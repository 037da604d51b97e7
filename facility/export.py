"""Export a run's trace for MATLAB (.mat) or spreadsheets (.csv).

* ``mat``: one double column vector per trace column, named as the column (the names
  are checked to be valid MATLAB identifiers), plus a struct ``meta`` with the
  scenario name, plant, the other trace metadata (scenario YAML, its SHA-256, package
  version, git revision, dt_s, frames, status) and ``meta.units.<column>``, the unit in
  the column's Parquet field metadata.
* ``csv``: a header row of column names, then one row per sample, each value written
  as the shortest decimal that reads back to the same float64.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from facility.compare import RunData, RunDirError, load_run
from facility.trace import COLUMN_UNITS, TRACE_NAME

__all__ = ["FORMATS", "column_units", "matlab_name_problem", "export_mat", "export_csv", "export_run"]

FORMATS = ("mat", "csv")
# MATLAB: a letter, then letters, digits, underscores; at most namelengthmax = 63 chars.
_MATLAB_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,62}")
_MATLAB_KEYWORDS = frozenset({
    "break", "case", "catch", "classdef", "continue", "else", "elseif", "end", "for", "function",
    "global", "if", "otherwise", "parfor", "persistent", "return", "spmd", "switch", "try", "while",
})


def matlab_name_problem(name: str) -> str | None:
    """Why ``name`` cannot be a MATLAB variable or struct field, or None if it can."""
    if not _MATLAB_NAME.fullmatch(name):
        return "not a MATLAB identifier (a letter, then letters, digits or _, at most 63 chars)"
    if name in _MATLAB_KEYWORDS:
        return "a MATLAB keyword"
    return None


def column_units(run_dir: Path) -> dict[str, str]:
    """Unit of every trace column, from its Parquet field metadata ``unit`` (else the
    documented table in facility.trace)."""
    schema = pq.read_schema(Path(run_dir) / TRACE_NAME)
    units = {}
    for f in schema:
        unit = (f.metadata or {}).get(b"unit")
        units[f.name] = unit.decode() if unit is not None else COLUMN_UNITS(f.name)
    return units


def _meta_struct(run: RunData) -> dict:
    meta = {k: v for k, v in run.meta.items() if matlab_name_problem(k) is None and k != "units"}
    if "dt_s" in meta:
        meta["dt_s"] = float(meta["dt_s"])
    meta["scenario"] = run.summary.get("scenario") or run.meta.get("scenario", "")
    meta["plant"] = run.summary.get("plant") or run.meta.get("plant", "")
    meta["units"] = column_units(run.path)
    return meta


def export_mat(run: RunData, path: Path) -> Path:
    """Write ``path`` (.mat, v5) with one variable per column and a ``meta`` struct."""
    from scipy.io import savemat

    for name in run.trace:
        problem = matlab_name_problem(name) or ("clashes with the meta struct" if name == "meta" else None)
        if problem:
            raise RunDirError(f"{run.path / TRACE_NAME}: column {name!r} is {problem}; cannot export to .mat")
    data = {name: np.asarray(col, dtype=np.float64) for name, col in run.trace.items()}
    data["meta"] = _meta_struct(run)
    savemat(path, data, oned_as="column", do_compression=True)
    return path


def export_csv(run: RunData, path: Path) -> Path:
    """Write ``path`` (.csv): a header row of column names, then one row per sample."""
    names = list(run.trace)
    block = np.column_stack([run.trace[n] for n in names]).astype(np.float64)
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(",".join(names) + "\n")
        for row in block.tolist():
            fh.write(",".join(map(repr, row)) + "\n")  # repr: shortest round-trip decimal
    return path


def export_run(run_dir: str | Path, fmt: str, out: str | Path | None = None) -> Path:
    """Export ``run_dir``'s trace as ``fmt``; default path ``run_dir/trace.<fmt>``."""
    if fmt not in FORMATS:
        raise RunDirError(f"{fmt=} is unknown; choose one of {list(FORMATS)}")
    run = load_run(run_dir)
    path = Path(out) if out is not None else run.path / f"trace.{fmt}"
    if path.is_dir():
        raise RunDirError(f"--out {path}: is a folder; give a file name (e.g. {path / f'trace.{fmt}'})")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return (export_mat if fmt == "mat" else export_csv)(run, path)
    except OSError as exc:
        raise RunDirError(f"{path}: cannot write ({exc.strerror or exc})") from None
