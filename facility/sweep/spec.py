"""Sweep files: a base scenario and the fields to vary, validated like scenario files.

A sweep file names a base scenario (relative to the sweep file), optional fixed
overrides applied to every case (``set:``, the same dotted paths as ``facility run
--set``) and either a ``grid:`` (cartesian product of value lists) or a
``monte_carlo:`` block (``seed``, ``samples`` and one distribution per field)::

    scenario: ../paper_hil_jt.yaml
    set: {duration_s: 4.0}
    monte_carlo:
      seed: 7
      samples: 8
      fields:
        satellite.mass_kg: {relative_uniform: 0.1}
        facility.kuka_delay_periods: {int_uniform: [0, 3]}

Unknown keys are rejected; every error names file, line and field, all at once.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator

from facility.errors import ScenarioError
from facility.run_folder import SafeName
from facility.scenario import Scenario, load_scenario
from facility.scenario.loader import set_dotted, split_dotted
from facility.scenario.yaml_file import parse_text, read_text

__all__ = ["SweepError", "SweepSpec", "MonteCarloSpec", "Distribution", "Sweep", "load_sweep", "value_at"]

DISTRIBUTIONS = ("uniform", "normal", "choice", "relative_uniform", "scale_uniform", "int_uniform")


class SweepError(ScenarioError):
    """A sweep file or sweep option is invalid (exit code 2, file:line: field in the message)."""


def _num(v):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"expected a number, got {v!r}")
    if not math.isfinite(v):
        raise ValueError(f"expected a finite number, got {v!r}")
    return v


def _int(v):
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError(f"expected an integer, got {v!r}")
    return v


def _bound(v):
    if isinstance(v, (list, tuple)):
        if not v:
            raise ValueError("expected a number or a non-empty list of numbers")
        return [float(_num(x)) for x in v]
    return float(_num(v))


Num = Annotated[float, BeforeValidator(_num)]
Int = Annotated[int, BeforeValidator(_int)]
Bound = Annotated[Any, BeforeValidator(_bound)]  # a number, or a list of numbers for a vector field


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


def _ordered(name: str, lo, hi) -> None:
    lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
    if lo_a.shape != hi_a.shape and lo_a.ndim and hi_a.ndim:
        raise ValueError(f"{name}: lo and hi have different lengths ({lo_a.size} and {hi_a.size})")
    if np.any(lo_a > hi_a):
        raise ValueError(f"{name}: expected [lo, hi] with lo <= hi, got [{lo}, {hi}]")


class NormalSpec(_Strict):
    """A normal distribution: mean and standard deviation, numbers or lists (vector fields)."""

    mean: Bound
    std: Bound

    @model_validator(mode="after")
    def _check(self):
        if np.any(np.asarray(self.std, float) < 0):
            raise ValueError(f"normal: std must be >= 0, got {self.std}")
        if np.ndim(self.mean) and np.ndim(self.std) and np.size(self.mean) != np.size(self.std):
            raise ValueError(f"normal: mean and std have different lengths ({np.size(self.mean)} and {np.size(self.std)})")
        return self


class Distribution(_Strict):
    """How one field is drawn: exactly one of the keys below, plus an optional ``group``.

    ``relative_uniform: r`` draws base * U(1 - r, 1 + r) elementwise (base: the base
    scenario's value); ``scale_uniform: [lo, hi]`` draws one factor per case and
    multiplies the whole base value by it; ``int_uniform: [lo, hi]`` includes both ends.
    Fields with the same ``group`` (and the same distribution) get the same draw.
    """

    uniform: tuple[Bound, Bound] | None = None
    normal: NormalSpec | None = None
    choice: Annotated[list[Any], Field(min_length=1)] | None = None
    relative_uniform: Annotated[Num, Field(gt=0, lt=1)] | None = None
    scale_uniform: tuple[Num, Num] | None = None
    int_uniform: tuple[Int, Int] | None = None
    group: str | None = Field(None, description="fields of one group share their random draw")

    @model_validator(mode="after")
    def _exactly_one(self):
        given = [k for k in DISTRIBUTIONS if getattr(self, k) is not None]
        if len(given) != 1:
            what = "none" if not given else " and ".join(given)
            raise ValueError(f"expected exactly one distribution, got {what}; choose one of {list(DISTRIBUTIONS)}")
        for name in ("uniform", "scale_uniform", "int_uniform"):
            if getattr(self, name) is not None:
                _ordered(name, *getattr(self, name))
        return self

    @property
    def kind(self) -> str:
        return next(k for k in DISTRIBUTIONS if getattr(self, k) is not None)


class MonteCarloSpec(_Strict):
    """``samples`` cases; case i draws from numpy.random.default_rng([seed, i, crc32(field)])."""

    seed: Annotated[Int, Field(ge=0)]
    samples: Annotated[Int, Field(ge=1)]
    fields: Annotated[dict[str, Distribution], Field(min_length=1)]


class SweepSpec(_Strict):
    """The sweep file's schema."""

    scenario: str = Field(description="base scenario file, relative to the sweep file")
    name: SafeName | None = Field(None, description="sweep name (default: the file's stem); names the default --out")
    description: str = ""
    fixed: dict[str, Any] = Field(default_factory=dict, alias="set",
                                  description="dotted.path: value applied to every case")
    grid: Annotated[dict[str, Annotated[list[Any], Field(min_length=1)]], Field(min_length=1)] | None = None
    monte_carlo: MonteCarloSpec | None = None

    @model_validator(mode="after")
    def _one_kind(self):
        if (self.grid is None) == (self.monte_carlo is None):
            raise ValueError("expected exactly one of grid or monte_carlo")
        return self

    @property
    def varied(self) -> dict:
        """dotted path -> value list (grid) or Distribution (Monte Carlo), in file order."""
        return dict(self.grid) if self.grid is not None else dict(self.monte_carlo.fields)


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file with its base scenario (``set:`` applied)."""

    spec: SweepSpec
    source: Path         # the sweep file
    scenario_path: Path  # the base scenario file, absolute
    base: Scenario       # the base scenario with ``set:`` applied
    text: str            # the sweep file's text

    @property
    def name(self) -> str:
        return self.spec.name or self.source.stem

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()

    @functools.cached_property
    def _base_data(self) -> dict:
        from facility.scenario.record import scenario_data

        return scenario_data(self.base)  # the run record's dump: it reads back to the same Scenario

    def case_scenario(self, overrides: dict) -> Scenario:
        """The scenario of a case: what ``load_scenario(scenario_path, overrides)`` returns.

        Applies the overrides to a copy of the validated base instead of parsing the
        YAML files again (~0.5 ms a case instead of ~10 ms). If that copy is invalid,
        load_scenario itself validates the case, so the error names file, line and field.
        """
        data = copy.deepcopy(self._base_data)
        try:
            for dotted, value in overrides.items():
                set_dotted(data, dotted, copy.deepcopy(value))
            scn = Scenario.model_validate(data)
            if scn.controller.type == "plugin":  # its params are the plug-in's to check (a PluginError is a ScenarioError)
                from facility.plugins import check_plugin

                check_plugin(scn)
            return scn
        except (ScenarioError, ValidationError):
            return load_scenario(self.scenario_path, copy.deepcopy(overrides))


def value_at(model: Any, dotted: str) -> Any:
    """The value of a scenario at a dotted path (``controller.kp.0`` indexes a vector)."""
    node = model
    for part in split_dotted(dotted):
        if isinstance(part, int) and isinstance(node, (tuple, list)) and part < len(node):
            node = node[part]
        elif isinstance(part, str) and isinstance(node, BaseModel) and part in type(node).model_fields:
            node = getattr(node, part)
        elif isinstance(part, str) and isinstance(node, dict) and part in node:  # a plug-in's controller.params
            node = node[part]
        else:
            raise KeyError(part)
    return node


def _field_name(loc: tuple) -> str:
    out = ""
    for p in loc:
        if isinstance(p, int):
            out += f"[{p}]"
        elif "." in p:
            out += f"[{p}]"
        else:
            out += f".{p}" if out else p
    return out or "(top level)"


def _format(exc: ValidationError, source: str, lines: dict) -> str:
    out = []
    for err in exc.errors():
        loc = tuple(err["loc"])
        key = loc
        while key and key not in lines:
            key = key[:-1]
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown field"
        elif err["type"] == "missing":
            msg = "missing required field"
        out.append(f"{source}:{lines.get(key, 1)}: {_field_name(loc)}: {msg}")
    return "\n".join(out)


def _check_fields(spec: SweepSpec, base: Scenario, where) -> None:
    """Reject varied paths the base scenario lacks and distributions that cannot fit it."""
    block = "grid" if spec.grid is not None else "monte_carlo"
    groups: dict[str, Distribution] = {}
    for path, how in spec.varied.items():
        loc = (block, path) if block == "grid" else (block, "fields", path)
        if path in spec.fixed:
            raise SweepError(f"{where(loc)}: {path} is also in set:; vary it or fix it, not both")
        if block == "monte_carlo" and path == "seed":
            raise SweepError(f"{where(loc)}: seed is set per case from monte_carlo.seed; do not draw it")
        try:
            base_value = value_at(base, path)
        except KeyError as exc:
            raise SweepError(f"{where(loc)}: {path}: {exc.args[0]!r} is not a field of the base scenario") from None
        if isinstance(how, Distribution):
            _check_distribution(path, how, base_value, where(loc))
            if how.group is not None:
                first = groups.setdefault(how.group, how)
                if first.model_dump(exclude={"group"}) != how.model_dump(exclude={"group"}):
                    raise SweepError(f"{where(loc)}: {path}: group {how.group!r} needs the same distribution in every field")


def _check_distribution(path: str, dist: Distribution, base_value: Any, where: str) -> None:
    kind = dist.kind
    numeric = base_value is not None and not isinstance(base_value, (bool, str, BaseModel))
    if kind in ("relative_uniform", "scale_uniform"):
        if not numeric or not np.issubdtype(np.asarray(base_value).dtype, np.number):
            raise SweepError(f"{where}: {path}: {kind} needs a numeric base value, the base scenario has {base_value!r}")
    if kind in ("uniform", "normal") and numeric and base_value is not None:
        params = dist.uniform if kind == "uniform" else (dist.normal.mean, dist.normal.std)
        n_base = np.size(base_value) if np.ndim(base_value) else 0
        for p in params:
            if np.ndim(p) and np.size(p) != n_base:
                raise SweepError(f"{where}: {path}: {kind}: expected {n_base or 'scalar'} values to match the field, got {np.size(p)}")
        if n_base and not any(np.ndim(p) for p in params):
            raise SweepError(f"{where}: {path}: {kind}: the field holds {n_base} values; give lists of {n_base} for lo/hi or mean/std")


def load_sweep(path: str | Path) -> Sweep:
    """Load and validate a sweep file and its base scenario; raise SweepError naming file:line: field."""
    path = Path(path)
    source = str(path)
    try:
        text = read_text(path)
    except ScenarioError as exc:
        raise SweepError(str(exc).replace("a scenario YAML file", "a sweep YAML file")) from None
    if not any(ln.strip() and not ln.lstrip().startswith("#") for ln in text.splitlines()):
        raise SweepError(f"{source}:1: the file is empty; a sweep needs scenario and grid or monte_carlo")
    data, lines = parse_text(text, source)
    try:
        spec = SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise SweepError(_format(exc, source, lines)) from None

    def where(loc: tuple) -> str:
        return f"{source}:{lines.get(loc, 1)}"

    scenario_path = (path.parent / spec.scenario).resolve()
    if not scenario_path.is_file():
        raise SweepError(f"{where(('scenario',))}: scenario: {spec.scenario}: no such file (looked for {scenario_path})")
    try:
        base = load_scenario(scenario_path, copy.deepcopy(spec.fixed))
    except ScenarioError as exc:
        loc = ("set",) if spec.fixed else ("scenario",)
        raise SweepError(f"{where(loc)}: the base scenario with set: applied is invalid: "
                         + "; ".join(str(exc).splitlines())) from None
    _check_fields(spec, base, where)
    return Sweep(spec=spec, source=path, scenario_path=scenario_path, base=base, text=text)
