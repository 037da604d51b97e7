"""sweep.parquet: one row per case, the varied values, the status and every metric.

Columns, in order (docs/sweeps.md):

* ``case_id``, ``case_index``, ``status`` ("ok", "failed", "pending"), ``error``,
  ``run_status``, ``reused``, ``wall_s``, ``run_dir`` (relative to the sweep folder),
  ``seed`` (the scenario seed of the case), ``truth_status`` (a facility case's orbit
  truth: its run status, ``skipped``, ``invalid``, ``failed``, or ``off``; null on the
  reference plant; facility/truth);
* the varied fields, named by their dotted path: a scalar is one column, a vector of n
  numbers is expanded to ``<path>_1 .. <path>_n`` (the trace's ``q_1..q_7`` convention),
  anything else (a mapping, a list of mappings) is a JSON string; a ``scale_uniform``
  field adds ``<path>.scale``, the factor it drew;
* every numeric summary metric, flattened: ``tracking.max_position_error_m``, ...,
  ``emulation.*``, ``timing.*``, and for a facility case its orbit truth's
  ``truth.quantities.<figure>.{facility,truth,difference}``, ``truth.compare.groups.<group>.max_abs``,
  ``truth.energy.difference_J``; number lists as ``_1.._n``. A summary echo of a scenario
  field (``duration_s``, ``dt_s``) that is also varied keeps the varied column.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from facility.sweep.sampling import Case

__all__ = ["SWEEP_TABLE", "case_row", "value_columns", "write_table"]

SWEEP_TABLE = "sweep.parquet"


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def value_columns(path: str, value: Any) -> dict:
    """The parquet columns of one varied field's value."""
    if isinstance(value, (list, tuple)) and value and all(_is_number(v) for v in value):
        return {f"{path}_{i}": v for i, v in enumerate(value, start=1)}
    if value is None or isinstance(value, (bool, int, float, str)):
        return {path: value}
    return {path: json.dumps(value)}


def case_row(case: Case, result: dict | None, reused: bool = False) -> dict:
    """One row of sweep.parquet; ``result`` None means the case has not run."""
    result = result or {}
    row = {
        "case_id": case.case_id,
        "case_index": case.index,
        "status": result.get("status", "pending"),
        "error": result.get("error"),
        "run_status": result.get("run_status"),
        "reused": reused,
        "wall_s": result.get("wall_s"),
        "run_dir": f"cases/{case.case_id}" if result.get("scenario_sha256") else None,
        "seed": case.seed,
        "truth_status": result.get("truth_status"),
    }
    for path, value in case.varied.items():
        row.update(value_columns(path, value))
    for path, factor in case.factors.items():
        row[f"{path}.scale"] = factor
    for name, value in result.get("metrics", {}).items():
        row.setdefault(name, value)
    return row


def _column(values: list) -> pa.Array:
    try:
        return pa.array(values)
    except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types: keep them readable as text
        return pa.array([None if v is None else json.dumps(v) if not isinstance(v, str) else v for v in values])


def write_table(rows: list[dict], path: Path) -> Path:
    """Write ``rows`` (union of their keys, first-seen order) atomically to ``path``."""
    names: dict[str, None] = {}
    for row in rows:
        names.update(dict.fromkeys(row))
    table = pa.table({name: _column([row.get(name) for row in rows]) for name in names})
    tmp = Path(path).with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return Path(path)
