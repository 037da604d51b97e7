"""The cases of a sweep: grid products and Monte Carlo draws, both deterministic.

Every value is decided here, in the process that reads the sweep file, so a case's
values never depend on which worker runs it or when. Monte Carlo case i draws field f
from ``numpy.random.default_rng([seed, i, crc32(f)])`` (crc32 of the field's ``group``
if it has one): a case's values depend only on the seed, its index and its own field,
so adding samples or fields leaves the existing draws unchanged.
"""

from __future__ import annotations

import copy
import itertools
import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from facility.sweep.spec import Distribution, Sweep, value_at

__all__ = ["Case", "make_cases", "draw", "case_seed"]


@dataclass(frozen=True)
class Case:
    """One run of a sweep.

    Attributes:
        case_id: folder name under ``cases/`` (``case_0007``).
        index: position in the sweep, from 0.
        varied: dotted path -> value of the varied fields, in sweep file order.
        overrides: everything passed to ``load_scenario``: ``set:``, the varied values
            and (Monte Carlo) ``seed``.
        seed: the scenario's ``seed`` for this case.
        factors: dotted path -> the factor a ``scale_uniform`` field drew.
    """

    case_id: str
    index: int
    varied: dict
    overrides: dict
    seed: int
    factors: dict = field(default_factory=dict)


def case_id(index: int, count: int) -> str:
    return f"case_{index:0{max(4, len(str(count - 1)))}d}"


def case_seed(seed: int, index: int) -> int:
    """The scenario seed of Monte Carlo case ``index``: a 32-bit word of SeedSequence([seed, index])."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def _py(x) -> Any:
    """numpy scalars and arrays -> Python floats and lists (JSON- and YAML-clean)."""
    return np.asarray(x, dtype=float).tolist()


def draw(dist: Distribution, base_value: Any, rng: np.random.Generator) -> tuple[Any, float | None]:
    """One value of ``dist``; returns (value, scale factor or None).

    Args:
        dist: the field's distribution.
        base_value: the base scenario's value of the field (relative distributions).
        rng: the case's and field's generator.
    """
    kind = dist.kind
    if kind == "uniform":
        lo, hi = dist.uniform
        return _py(rng.uniform(lo, hi)), None
    if kind == "normal":
        return _py(rng.normal(dist.normal.mean, dist.normal.std)), None
    if kind == "choice":
        return dist.choice[int(rng.integers(len(dist.choice)))], None
    if kind == "int_uniform":
        lo, hi = dist.int_uniform
        return int(rng.integers(lo, hi, endpoint=True)), None
    base = np.asarray(base_value, dtype=float)
    if kind == "relative_uniform":
        r = dist.relative_uniform
        return _py(base * rng.uniform(1.0 - r, 1.0 + r, size=base.shape)), None
    lo, hi = dist.scale_uniform
    factor = float(rng.uniform(lo, hi))
    return _py(base * factor), factor


def _grid_cases(sweep: Sweep) -> list[Case]:
    grid = sweep.spec.grid
    combos = list(itertools.product(*grid.values()))
    cases = []
    for i, values in enumerate(combos):
        varied = dict(zip(grid, values))
        overrides = copy.deepcopy({**sweep.spec.fixed, **varied})
        seed = varied.get("seed", sweep.base.seed)
        cases.append(Case(case_id(i, len(combos)), i, varied, overrides, seed))
    return cases


def _monte_carlo_cases(sweep: Sweep) -> list[Case]:
    mc = sweep.spec.monte_carlo
    cases = []
    for i in range(mc.samples):
        varied, factors = {}, {}
        for path, dist in mc.fields.items():
            stream = zlib.crc32((dist.group or path).encode())
            rng = np.random.default_rng([mc.seed, i, stream])
            value, factor = draw(dist, value_at(sweep.base, path), rng)
            varied[path] = value
            if factor is not None:
                factors[path] = factor
        seed = case_seed(mc.seed, i)
        overrides = copy.deepcopy({**sweep.spec.fixed, **varied, "seed": seed})
        cases.append(Case(case_id(i, mc.samples), i, varied, overrides, seed, factors))
    return cases


def make_cases(sweep: Sweep) -> list[Case]:
    """All cases of ``sweep``, in order (grid: last field varies fastest)."""
    return _grid_cases(sweep) if sweep.spec.grid is not None else _monte_carlo_cases(sweep)
