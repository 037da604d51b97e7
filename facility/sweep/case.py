"""One sweep case in a worker process: load, run, flatten the summary; never raise.

``run_case`` is a top-level function of plain arguments, so any
``concurrent.futures.Executor`` can run it: a local process pool or a Dask cluster's
executor. It builds its own models (nothing is shared between cases) and writes the
case's run folder: ``case.json`` (the overrides, then the result), ``summary.json``,
``trace.parquet`` and ``scenario.resolved.yaml`` from ``run_scenario`` (the record a
``facility run`` writes: ``facility run --from CASE_DIR`` re-runs a case). The folder is written as a partial folder beside
it and renamed into place when the case ends (facility/run_folder.py).
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path
from typing import Any

from facility.errors import FacilityError
from facility.scenario import Scenario
from facility.scenario.record import resolved_yaml, scenario_sha256

__all__ = ["run_case", "flatten_summary", "scenario_text", "scenario_sha256", "load_done", "CASE_NAME"]

CASE_NAME = "case.json"


def scenario_text(scn: Scenario) -> str:
    """The resolved scenario of a case as YAML: the run record's (facility/scenario/record.py)."""
    return resolved_yaml(scn)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def flatten_summary(summary: dict, prefix: str = "") -> dict[str, float | int | None]:
    """Every numeric leaf of a summary as ``section.key``; number lists as ``key_1..key_n``.

    Strings, booleans and keys starting with ``_`` are left out; ``None`` (a metric
    whose window was empty) is kept so the column exists.
    """
    out: dict[str, Any] = {}
    for key, value in summary.items():
        if key.startswith("_"):
            continue
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten_summary(value, name + "."))
        elif value is None or _is_number(value):
            out[name] = value
        elif isinstance(value, (list, tuple)) and value and all(v is None or _is_number(v) for v in value):
            out.update({f"{name}_{i}": v for i, v in enumerate(value, start=1)})
    return out


def _one_line(text: str) -> str:
    return "; ".join(line.strip() for line in str(text).splitlines() if line.strip())


def _canonical(obj: Any) -> Any:
    return json.loads(json.dumps(obj))


def _write_json(path: Path, obj: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(obj, indent=2, allow_nan=True) + "\n")
    tmp.replace(path)


def _why(summary: dict) -> str:
    """A failed run's reason: the safety stop's message, else its status."""
    stop = summary.get("safety_stop")
    return f"safety_stop: {stop['message']}" if stop else summary["status"]


def run_case(scenario_path: str, overrides: dict, out_dir: str) -> dict:
    """Run one case into ``out_dir``; return a small result dict, never raise.

    Args:
        scenario_path: base scenario file (absolute, so any worker finds it).
        overrides: dotted.path -> value, as for ``load_scenario``.
        out_dir: the case's run folder; its name is the case id.

    Returns:
        ``case_id``; ``status`` ("ok" or "failed"); ``run_status`` (the run's own
        status, None if it never ran); ``error`` (why it failed, one line, or None);
        ``wall_s`` (load + build + run, the orbit truth's included); ``metrics``
        (``flatten_summary``; a facility case's ``truth.*`` too); ``scenario_sha256``;
        ``truth_status`` (a facility case's orbit truth, facility/truth: its status,
        ``skipped``, ``off`` with ``facility.truth: false``; None on the reference plant).
    """
    from facility.run import run_scenario
    from facility.run_folder import RunFolder
    from facility.scenario import load_scenario

    t0 = time.perf_counter()
    out = Path(out_dir)
    result = {"case_id": out.name, "status": "failed", "run_status": None, "error": None,
              "wall_s": None, "metrics": {}, "scenario_sha256": None, "truth_status": None}
    record, folder = None, None
    try:
        scn = load_scenario(scenario_path, copy.deepcopy(overrides))  # it mutates nested values
        result["scenario_sha256"] = scenario_sha256(scn)
        # Written beside out_dir, renamed into place at the end: the previous attempt stays
        # whole until then, and a killed worker leaves its journal in the partial folder.
        folder = RunFolder(out, force=True)
        record = {"case_id": out.name, "scenario": str(scenario_path), "overrides": _canonical(overrides)}
        _write_json(folder.path / CASE_NAME, record)
        # The same record as `facility run`: scenario.resolved.yaml and the trace metadata.
        summary = run_scenario(scn, folder.path, handle_sigint=True, source=str(scenario_path),
                               overrides=_canonical(overrides))
        _truth(scn, folder.path, summary, result)
        status = summary["status"]
        result.update(run_status=status, metrics=flatten_summary(summary),
                      status="ok" if status == "ok" else "failed",
                      error=None if status == "ok" else _one_line(_why(summary)))
    except FacilityError as exc:
        result["error"] = _one_line(f"{type(exc).__name__}: {exc}")
    except Exception as exc:  # noqa: BLE001 - a case never takes the sweep down
        result["error"] = _one_line(f"{type(exc).__name__}: {exc}")
    except BaseException:  # Ctrl-C, exit: keep the partial folder only if it recorded rows
        if folder is not None:
            folder.abandon()
        raise
    result["wall_s"] = time.perf_counter() - t0
    if record is not None:
        try:
            _write_json(folder.path / CASE_NAME, {**record, "result": result})
        except OSError as exc:
            result["error"] = result["error"] or _one_line(f"cannot write {CASE_NAME}: {exc}")
    if folder is not None:
        _commit(folder, result)
    return result


def _truth(scn, folder: Path, summary: dict, result: dict) -> None:
    """A facility case's orbit truth into ``folder/truth`` by ``facility run``'s rule (facility/truth):
    its figures reach the metrics as ``truth.*``; ``truth_status`` says whether it ran, or why not."""
    from facility.truth.run import run_truth, wants_truth

    if not wants_truth(scn):
        result["truth_status"] = "off" if scn.plant == "facility" else None
        return
    result["truth_status"] = run_truth(scn, folder, summary)["status"]


def _commit(folder, result: dict) -> None:
    """Rename the case's folder into place, also for a run that raised: its case.json says
    why, and without summary.json the case is run again on resume."""
    try:
        folder.commit()
    except FacilityError as exc:
        result.update(status="failed", error=_one_line(f"{type(exc).__name__}: {exc}"))


def load_done(case_dir: Path, overrides: dict, sha256: str) -> dict | None:
    """The stored result of a finished case with these overrides and this scenario, else None.

    Finished: ``summary.json`` exists, ``case.json`` holds a result for the same
    overrides and resolved scenario, and the run was not interrupted.
    """
    from facility.run import SUMMARY_NAME

    try:
        record = json.loads((case_dir / CASE_NAME).read_text())
    except (OSError, ValueError):
        return None
    result = record.get("result") if isinstance(record, dict) else None
    if not isinstance(result, dict) or not (case_dir / SUMMARY_NAME).is_file():
        return None
    if record.get("overrides") != _canonical(overrides) or result.get("scenario_sha256") != sha256:
        return None
    if result.get("run_status") in (None, "interrupted"):
        return None
    return result

