"""The cases of an error budget: the scenario as configured, each effect removed, all removed, orbit.

A budget is a sweep whose cases are built here instead of from a sweep file: every case
is the base scenario plus dotted-path overrides (``facility.budget.effects``), run by
``facility.sweep.run_sweep`` into ``cases/<row>/`` and resumed like a sweep (a finished
case with the same overrides and resolved scenario is reused).

Rows, in order:

* ``as_configured``: the scenario as it is (with ``--set``);
* ``no_<effect>``: one effect removed, for each effect present in the scenario (an effect
  whose removal does not change the resolved scenario is reported as absent, not run);
* ``ideal_facility``: every present effect removed;
* ``reference``: the same, on the reference plant (``plant: reference``, the orbit's truth).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from pathlib import Path

from facility.budget.effects import EFFECT_NAMES, EFFECTS, Effect
from facility.errors import ScenarioError
from facility.scenario import Scenario, load_scenario
from facility.sweep.case import scenario_sha256
from facility.sweep.sampling import Case
from facility.sweep.spec import Sweep, SweepError, SweepSpec

__all__ = ["BudgetError", "BudgetPlan", "plan_budget", "BASELINE", "IDEAL", "REFERENCE"]

BASELINE, IDEAL, REFERENCE = "as_configured", "ideal_facility", "reference"


class BudgetError(SweepError):
    """Bad input to ``facility budget`` (exit 2): the scenario is not a facility one, an unknown effect."""


@dataclass(frozen=True)
class BudgetPlan:
    """What a budget runs.

    Attributes:
        sweep: the sweep object the cases run under (its base is the scenario with ``--set``).
        cases: one Case per row; ``varied`` holds ``{"row": name}``.
        removed: row -> the effect names removed in it.
        present: effect name -> True if the scenario has it (False: absent, not run).
        effects: the effects considered (all, or those of ``--effects``), in table order.
    """

    sweep: Sweep
    cases: tuple[Case, ...]
    removed: dict
    present: dict
    effects: tuple[Effect, ...]


def _plant_location(path: Path) -> str:
    """``file:line`` of the scenario's ``plant:`` (through ``extends``), else ``file:1``."""
    from facility.scenario.loader import resolve_text
    from facility.scenario.yaml_file import read_text

    try:
        _, lines = resolve_text(read_text(path), str(path), path.parent, (path.resolve(),))
    except ScenarioError:
        return f"{path}:1"
    src, line = lines.get(("plant",), (str(path), 1))
    return f"{src}:{line}" if line else src


def _select(effect_names: list[str] | None) -> tuple[Effect, ...]:
    if not effect_names:
        return EFFECTS
    unknown = [n for n in effect_names if n not in EFFECT_NAMES]
    if unknown:
        raise BudgetError(f"--effects {','.join(effect_names)}: unknown effect {unknown[0]!r}; "
                          f"choose from {', '.join(EFFECT_NAMES)}")
    return tuple(e for e in EFFECTS if e.name in effect_names)


def plan_budget(scenario_path: str | Path, overrides: dict | None = None,
                effect_names: list[str] | None = None) -> BudgetPlan:
    """The budget's cases for a facility scenario.

    Args:
        scenario_path: the scenario file (``plant: facility``).
        overrides: ``--set`` overrides, applied to every case first.
        effect_names: the effects to remove (default: all of ``EFFECTS``).

    Raises:
        BudgetError: the scenario is not a facility scenario, or an effect name is unknown.
        ScenarioError: the scenario (with ``overrides``) is invalid (file:line: field).
    """
    effects = _select(effect_names)
    path = Path(scenario_path)
    fixed = copy.deepcopy(overrides or {})
    # Its own last row is the orbit (plant: reference, every effect removed): an orbit truth
    # per row (facility/truth) would double the budget's time for figures it already has.
    fixed.setdefault("facility.truth", False)
    base = load_scenario(path, copy.deepcopy(fixed))
    if base.plant != "facility":
        where = "--set plant" if "plant" in fixed else _plant_location(path)
        raise BudgetError(f"{where}: plant: {base.plant}: a budget removes the facility's non-idealities; "
                          "it needs a facility scenario (plant: facility)")
    spec = SweepSpec(scenario=str(path), name=f"budget_{base.name}", set=fixed,
                     description=f"error budget of {base.name}", grid={"row": ["budget"]})
    sweep = Sweep(spec=spec, source=path, scenario_path=path.resolve(), base=base, text=path.read_text())
    base_sha = scenario_sha256(base)

    rows: list[tuple[str, dict, list[str]]] = [(BASELINE, {}, [])]
    present, all_removed, current = {}, {}, base
    for effect in effects:
        ov = effect.overrides(base)
        present[effect.name] = bool(ov) and _changes(sweep, {**fixed, **ov}, base_sha)
        if not present[effect.name]:
            continue
        rows.append((f"no_{effect.name}", ov, [effect.name]))
        # All removed: each effect's overrides computed on the scenario with the previous
        # ones removed (two effects may edit one field, e.g. faults:).
        all_removed.update(effect.overrides(current))
        try:
            current = sweep.case_scenario({**fixed, **all_removed})
        except ScenarioError:
            pass  # the row is recorded as failed (invalid scenario) by the sweep engine
    removed_all = [e.name for e in effects if present[e.name]]
    rows.append((IDEAL, dict(all_removed), removed_all))
    rows.append((REFERENCE, {**all_removed, "plant": "reference"}, removed_all))

    # sweep.json's spec lists the rows as the grid of the pseudo-field "row"
    sweep = dataclasses.replace(sweep, spec=spec.model_copy(update={"grid": {"row": [n for n, _, _ in rows]}}))
    cases = tuple(Case(case_id=name, index=i, varied={"row": name}, overrides=copy.deepcopy({**fixed, **ov}),
                       seed=base.seed) for i, (name, ov, _) in enumerate(rows))
    return BudgetPlan(sweep=sweep, cases=cases, removed={n: r for n, _, r in rows}, present=present,
                      effects=effects)


def _changes(sweep: Sweep, overrides: dict, base_sha: str) -> bool:
    """True if ``overrides`` change the resolved scenario (an invalid result counts as a change:
    the sweep engine records that row as failed, with the loader's message)."""
    try:
        return scenario_sha256(sweep.case_scenario(overrides)) != base_sha
    except ScenarioError:
        return True


def case_scenario(plan: BudgetPlan, row: str) -> Scenario:
    """The resolved scenario of one row (what a plain ``facility run`` with its overrides runs)."""
    case = next(c for c in plan.cases if c.case_id == row)
    return plan.sweep.case_scenario(case.overrides)
