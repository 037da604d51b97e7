"""Sim vs hardware: channel-by-channel differences of two runs on a common time grid.

Run B is resampled by linear interpolation onto run A's time grid, restricted to the
overlap of the two time spans (runs of the same scenario share the 1 ms grid, so this
is then exact indexing). For every channel the max and RMS of |B - A| are reported, in
the channel group's report unit, and for every group of several channels the max and
RMS of the norm of the difference vector (e.g. |err_pos_B - err_pos_A|).

A run passes when, in every row, the max absolute difference is within its tolerance.
The default tolerance of a group bounds its norm and, by default, each of its channels;
``--tolerance NAME=VALUE`` overrides a group (its norm and every channel of it not named
itself) or a single channel (that channel only), in the group's report unit.

The paper's groups are in every run. The contact groups (client state, F/T sensors, the
true contact wrench, the lab-rendered client; issue 12) are optional: compared where both
runs have them, skipped without a word where neither has (the paper's runs), and listed as
"not compared" with the side that lacks them where only one has (the facility-only
``ft_client_*`` and ``lab_client_*`` against a reference run). A channel ``*_quat`` is the
angle between the two runs' quaternions.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from facility.errors import RunDirError
from facility.summary import quat_angle_deg
from facility.trace import JOURNAL_NAME, TRACE_NAME, read_trace

__all__ = ["RunDirError", "RunData", "load_run", "Group", "GROUPS", "Row", "NotCompared", "Comparison",
           "parse_tolerances", "compare_runs", "format_table", "write_json", "COMPARE_NAME"]

COMPARE_NAME = "compare.json"
_XYZ = ("x", "y", "z")
_WXYZ = ("w", "x", "y", "z")


@dataclass(frozen=True)
class RunData:
    """One run folder: its trace columns, the trace's file metadata and summary.json."""

    path: Path
    trace: dict[str, np.ndarray]
    meta: dict[str, str]
    summary: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        """``scenario (plant)``, from summary.json or else the trace metadata."""
        scenario = self.summary.get("scenario") or self.meta.get("scenario") or self.path.name
        plant = self.summary.get("plant") or self.meta.get("plant") or "?"
        return f"{scenario} ({plant})"


def load_run(run_dir: str | Path) -> RunData:
    """Read ``run_dir/trace.parquet`` (required) and ``run_dir/summary.json`` (optional)."""
    path = Path(run_dir)
    if not path.is_dir():
        raise RunDirError(f"{path}: no such run folder")
    if not (path / TRACE_NAME).is_file():
        hint = f"; it holds {JOURNAL_NAME}: run 'facility recover {path}'" if (path / JOURNAL_NAME).is_file() else ""
        raise RunDirError(f"{path}: no {TRACE_NAME}, not a run folder{hint}")
    try:
        trace, meta = read_trace(path)
    except Exception as exc:  # pyarrow raises several types for a damaged file
        raise RunDirError(f"{path / TRACE_NAME}: not a readable Parquet trace ({type(exc).__name__}: {exc})") from None
    if "t_s" not in trace or len(trace["t_s"]) == 0:
        raise RunDirError(f"{path / TRACE_NAME}: the trace has no rows (or no t_s column)")
    summary = {}
    if (path / "summary.json").is_file():
        try:
            summary = json.loads((path / "summary.json").read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise RunDirError(f"{path / 'summary.json'}: not valid JSON ({exc})") from None
    return RunData(path, trace, meta, summary)


@dataclass(frozen=True)
class Group:
    """Channels compared together.

    Attributes:
        name: group name, usable in ``--tolerance``.
        channels: trace columns (or ``base_quat``: the angle between the base quaternions).
        unit: report unit of differences and tolerances.
        scale: factor from the trace unit to the report unit.
        tolerance: default bound on the max absolute difference [report unit].
        why: where the default comes from.
        optional: compared only where both runs have it (module docstring).
    """

    name: str
    channels: tuple[str, ...]
    unit: str
    scale: float
    tolerance: float
    why: str
    optional: bool = False

    def columns(self) -> tuple[str, ...]:
        """The trace columns the group reads (a ``*_quat`` channel reads its four)."""
        return tuple(col for c in self.channels
                     for col in ((f"{c}_{k}" for k in _WXYZ) if c.endswith("_quat") else (c,)))


def _j(prefix: str) -> tuple[str, ...]:
    return tuple(f"{prefix}_{i}" for i in range(1, 8))


_W = ("fx", "fy", "fz", "tx", "ty", "tz")


def _w(prefix: str, part: str) -> tuple[str, ...]:
    return tuple(f"{prefix}_{a}" for a in (_W[:3] if part == "force" else _W[3:]))


# Contact (issue 12), optional. Not yet measured on an ideal facility contact run (the rig's
# _hil scenarios are not on this branch): the defaults are issue 12's acceptance bounds
# where it has one, else the servicer's bound of the same kind, else as said.
_FORCE_WHY = ("5 % (issue 12's relative bound) of the 39 N impact peak of contact_push_sim, the largest "
              "contact force of the scenarios; a 1 ms shift of the impact moves the force by more: loosen it then")
_TORQUE_WHY = "the force bound (2 N) at the probe's ~0.1 m lever from the sensor origin"
CONTACT_GROUPS: tuple[Group, ...] = (
    Group("client_position", tuple(f"client_pos_{a}" for a in _XYZ), "mm", 1e3, 1.0,
          "the servicer's base_position bound; a 0.2 mm/s velocity error (issue 12's bound) makes 1 mm in 5 s", True),
    Group("client_orientation", ("client_quat",), "deg", 1.0, 0.05, "the servicer's base_orientation bound", True),
    Group("client_linear_velocity", tuple(f"client_linvel_{a}" for a in _XYZ), "mm/s", 1e3, 0.2,
          "issue 12's acceptance: the client's post-contact velocity within 0.2 mm/s", True),
    Group("client_angular_velocity", tuple(f"client_angvel_{a}" for a in _XYZ), "deg/s", math.degrees(1.0), 0.02,
          "issue 12's acceptance: the client's post-contact angular velocity within 0.02 deg/s", True),
    Group("contact_force", _w("contact", "force"), "N", 1.0, 2.0, _FORCE_WHY, True),
    Group("contact_torque", _w("contact", "torque"), "N m", 1.0, 0.2, _TORQUE_WHY, True),
    Group("ft_wrist_force", _w("ft_wrist", "force"), "N", 1.0, 2.0, _FORCE_WHY, True),
    Group("ft_wrist_torque", _w("ft_wrist", "torque"), "N m", 1.0, 0.2, _TORQUE_WHY, True),
    Group("ft_client_force", _w("ft_client", "force"), "N", 1.0, 2.0, _FORCE_WHY, True),
    Group("ft_client_torque", _w("ft_client", "torque"), "N m", 1.0, 0.2, _TORQUE_WHY, True),
    Group("lab_client_position", tuple(f"lab_client_pos_{a}" for a in _XYZ), "mm", 1e3, 1.0,
          "the client_position bound (facility runs only)", True),
    Group("lab_client_orientation", ("lab_client_quat",), "deg", 1.0, 0.05,
          "the client_orientation bound (facility runs only)", True),
)

# Defaults: what an ideal facility (rigid joints, no friction, 1 ms KUKA interface, no
# delay; the IDEAL overrides of tests/test_sim_vs_facility.py) must achieve against the
# reference simulation. The first, third and fourth are that test's bounds. Measured on
# paper_sim_jt vs the ideal paper_hil_jt over 30 s (the "ideal" figures below), every
# default holds with a margin of 2.5x (joint velocity) to 1000x (base position).
GROUPS: tuple[Group, ...] = (
    Group("tracking_position", tuple(f"err_pos_{a}" for a in _XYZ), "mm", 1e3, 0.5,
          "bound of tests/test_sim_vs_facility.py; the reference's own max error is 0.53 mm; ideal: 0.006 mm"),
    Group("tracking_orientation", tuple(f"err_ori_{a}" for a in _XYZ), "deg", math.degrees(1.0), 0.01,
          "the paper's simulated JT orientation error (0.01 deg, Sec. 4.1); ideal: 0.0003 deg"),
    Group("base_position", tuple(f"base_pos_{a}" for a in _XYZ), "mm", 1e3, 1.0,
          "bound of tests/test_sim_vs_facility.py, 7 % of the ~14 mm base motion; ideal: 0.001 mm"),
    Group("base_orientation", ("base_quat",), "deg", 1.0, 0.05,
          "bound of tests/test_sim_vs_facility.py, 1 % of the ~4.4 deg base rotation; ideal: 0.0008 deg"),
    Group("joint_position", _j("q"), "rad", 1.0, 1e-3,
          "1 mrad moves the tool up to ~1 mm (lever arms up to ~1 m), the tracking bound's size; ideal: 0.0002 rad"),
    Group("joint_velocity", _j("qd"), "rad/s", 1.0, 1e-2,
          "~10 mm/s at the tool, a quarter of the move's peak speed; ideal: 0.004 rad/s (end of the move)"),
    Group("torque_command", _j("tau_cmd"), "N m", 1.0, 0.5,
          "K_P (1000 N/m) x the 0.5 mm bound = 0.5 N at the tool, ~0.5 N m at the joints; ideal: 0.05 N m"),
    *CONTACT_GROUPS,
)
_GROUP_OF = {c: g for g in GROUPS for c in g.channels}
_BY_NAME = {g.name: g for g in GROUPS}
NORM = "norm"


@dataclass(frozen=True)
class Row:
    """One line of the comparison: a channel, or a group's norm (``channel == "norm"``)."""

    group: str
    channel: str
    unit: str
    max_abs: float
    rms: float
    tolerance: float

    @property
    def passed(self) -> bool:
        return bool(self.max_abs <= self.tolerance)  # NaN fails


@dataclass(frozen=True)
class NotCompared:
    """An optional group only one run has: ``missing_in`` is "A" or "B", ``columns`` the absent ones."""

    group: str
    missing_in: str
    columns: tuple[str, ...]


@dataclass(frozen=True)
class Comparison:
    run_a: str
    run_b: str
    label_a: str
    label_b: str
    t_start_s: float
    t_end_s: float
    samples: int
    grid: str
    rows: tuple[Row, ...]
    not_compared: tuple[NotCompared, ...] = ()

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.rows)

    @property
    def failures(self) -> list[Row]:
        return [r for r in self.rows if not r.passed]

    def to_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if k not in ("rows", "not_compared")}
        d["not_compared"] = [{"group": n.group, "missing_in": n.missing_in, "columns": list(n.columns)}
                             for n in self.not_compared]
        d["passed"] = self.passed
        d["tolerance_rule"] = "max |B - A| <= tolerance, in each row's unit"
        d["rows"] = [{**{k: _finite_or_none(v) for k, v in asdict(r).items()}, "passed": r.passed}
                     for r in self.rows]
        d["default_tolerances"] = {g.name: {"tolerance": g.tolerance, "unit": g.unit, "why": g.why}
                                   for g in GROUPS}
        return d


def _finite_or_none(v):
    return None if isinstance(v, float) and not math.isfinite(v) else v


def parse_tolerances(items: list[str] | None) -> dict[str, float]:
    """``["NAME=VALUE", ...]`` -> {name: value}; NAME is a group or a channel."""
    out = {}
    for item in items or []:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep:
            raise RunDirError(f"--tolerance {item}: expected CHANNEL=VALUE")
        if name not in _BY_NAME and name not in _GROUP_OF:
            raise RunDirError(f"--tolerance {item}: {name!r} is not a channel or group; choose a group "
                              f"({', '.join(_BY_NAME)}) or one of its channels")
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not (math.isfinite(value) and value >= 0.0):
            raise RunDirError(f"--tolerance {item}: {text.strip()!r} is not a number >= 0 "
                              f"(in {(_BY_NAME.get(name) or _GROUP_OF[name]).unit})")
        out[name] = value
    return out


def _common_grid(a: RunData, b: RunData) -> tuple[np.ndarray, np.ndarray | None]:
    """(A's times within the overlap as an index mask, B's matching row indices or None)."""
    ta, tb = a.trace["t_s"], b.trace["t_s"]
    for run, t in ((a, ta), (b, tb)):
        if len(t) > 1 and not np.all(np.diff(t) > 0):
            raise RunDirError(f"{run.path / TRACE_NAME}: t_s is not strictly increasing")
    lo, hi = max(ta[0], tb[0]), min(ta[-1], tb[-1])
    eps = 1e-9
    sel = (ta >= lo - eps) & (ta <= hi + eps)
    if hi <= lo or sel.sum() < 2:
        raise RunDirError(f"{a.path} ({ta[0]:g}-{ta[-1]:g} s) and {b.path} ({tb[0]:g}-{tb[-1]:g} s): "
                          "the time spans do not overlap")
    tg = ta[sel]
    idx = np.clip(np.searchsorted(tb, tg), 0, len(tb) - 1)
    return sel, (idx if np.array_equal(tb[idx], tg) else None)


def _column(run: RunData, name: str) -> np.ndarray:
    if name not in run.trace:
        raise RunDirError(f"{run.path / TRACE_NAME}: no column {name!r} to compare")
    return run.trace[name]


def _continuous_quat(q: np.ndarray) -> np.ndarray:
    """Flip signs so consecutive quaternions lie in one hemisphere (for interpolation)."""
    flips = np.sign(np.sum(q[1:] * q[:-1], axis=1))
    flips[flips == 0] = 1.0
    return q * np.concatenate([[1.0], np.cumprod(flips)])[:, None]


def _present(a: RunData, b: RunData) -> tuple[list[Group], list[NotCompared]]:
    """The groups to compare, and the optional ones only one run has."""
    groups, missing = [], []
    for g in GROUPS:
        cols = g.columns()
        lack = {side: tuple(c for c in cols if c not in run.trace) for side, run in (("A", a), ("B", b))}
        if not g.optional or not (lack["A"] or lack["B"]):
            groups.append(g)  # a required group's absent column is _column's clear error
        elif lack["A"] and lack["B"] and len(lack["A"]) == len(lack["B"]) == len(cols):
            continue  # neither run has it (a run without contact): nothing to say
        else:
            missing += [NotCompared(g.name, side, cols_) for side, cols_ in lack.items() if cols_]
    return groups, missing


def _differences(a: RunData, b: RunData, sel, idx_b, groups) -> dict[str, np.ndarray]:
    """B - A per channel on the common grid, in trace units (``*_quat``: angle in deg)."""
    tg = a.trace["t_s"][sel]

    def on_grid(col_b: np.ndarray) -> np.ndarray:
        return col_b[idx_b] if idx_b is not None else np.interp(tg, b.trace["t_s"], col_b)

    diffs = {}
    for g in groups:
        for c in g.channels:
            if c.endswith("_quat"):
                qa = np.column_stack([_column(a, f"{c}_{k}") for k in _WXYZ])[sel]
                qa = qa / np.linalg.norm(qa, axis=1, keepdims=True)
                qb = _continuous_quat(np.column_stack([_column(b, f"{c}_{k}") for k in _WXYZ]))
                qb = np.column_stack([on_grid(qb[:, i]) for i in range(4)])
                qb /= np.linalg.norm(qb, axis=1, keepdims=True)
                diffs[c] = quat_angle_deg(qa, qb)  # atan2 form: exactly 0 for equal rows
            else:
                diffs[c] = on_grid(_column(b, c)) - _column(a, c)[sel]
    return diffs


def _stats(x: np.ndarray) -> tuple[float, float]:
    ax = np.abs(x)
    return float(ax.max()), float(np.sqrt(np.mean(ax * ax)))


def compare_runs(a: RunData, b: RunData, tolerances: dict[str, float] | None = None) -> Comparison:
    """Differences B - A on A's grid within the overlap, checked against the tolerances."""
    tolerances = tolerances or {}
    sel, idx_b = _common_grid(a, b)
    groups, missing = _present(a, b)
    diffs = _differences(a, b, sel, idx_b, groups)
    rows = []
    for g in groups:
        group_tol = tolerances.get(g.name, g.tolerance)
        scaled = [g.scale * diffs[c] for c in g.channels]
        for c, d in zip(g.channels, scaled):
            rows.append(Row(g.name, c, g.unit, *_stats(d), tolerances.get(c, group_tol)))
        if len(scaled) > 1:
            rows.append(Row(g.name, NORM, g.unit, *_stats(np.linalg.norm(np.column_stack(scaled), axis=1)),
                            group_tol))
    tg = a.trace["t_s"][sel]
    return Comparison(str(a.path), str(b.path), a.label, b.label, float(tg[0]), float(tg[-1]), int(len(tg)),
                      "A's samples (exact B rows)" if idx_b is not None else "A's samples (B linearly interpolated)",
                      tuple(rows), tuple(missing))


def _num(x: float) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.3g}"


def format_table(cmp: Comparison) -> str:
    """A readable table: group, channel, max, RMS, tolerance, PASS/FAIL."""
    head = ("group", "channel", "max |B-A|", "RMS", "tolerance", "unit", "")
    body = [(r.group, r.channel, _num(r.max_abs), _num(r.rms), f"{r.tolerance:g}", r.unit,
             "PASS" if r.passed else "FAIL") for r in cmp.rows]
    widths = [max(len(x[i]) for x in [head, *body]) for i in range(len(head))]
    right = {2, 3, 4}

    def line(cells):
        return "  ".join(c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(cells, widths)))

    lines = [f"A: {cmp.run_a}  [{cmp.label_a}]", f"B: {cmp.run_b}  [{cmp.label_b}]",
             f"grid: {cmp.samples} samples, {cmp.t_start_s:g}-{cmp.t_end_s:g} s, {cmp.grid}", "",
             line(head).rstrip(), line(["-" * w for w in widths]).rstrip()]
    previous = None
    for cells in body:
        lines.append(line(cells if cells[0] != previous else ("", *cells[1:])).rstrip())
        previous = cells[0]
    n_fail = len(cmp.failures)
    for n in cmp.not_compared:
        run = cmp.run_a if n.missing_in == "A" else cmp.run_b
        lines.append(f"not compared: {n.group}: {run} ({n.missing_in}) has no "
                     f"{', '.join(n.columns[:3])}{' ...' if len(n.columns) > 3 else ''}")
    lines += ["", "PASS: every difference within its tolerance" if not n_fail else
              f"FAIL: {n_fail} of {len(cmp.rows)} rows exceed their tolerance: "
              + ", ".join(r.channel if r.channel != NORM else f"{r.group} norm" for r in cmp.failures)]
    return "\n".join(lines)


def write_json(cmp: Comparison, path: Path) -> Path:
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(cmp.to_dict(), indent=2) + "\n", encoding="utf-8")
    except OSError as exc:
        raise RunDirError(f"{path}: cannot write ({exc.strerror or exc})") from None
    return path
