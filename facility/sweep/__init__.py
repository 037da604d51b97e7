"""Scenario sweeps: grids and Monte Carlo draws over scenario fields, run in parallel.

``load_sweep`` reads and validates a sweep file, ``make_cases`` expands it into cases,
``run_sweep`` runs them on a local process pool or any concurrent.futures executor
(e.g. a Dask cluster's), ``run_case`` is the per-case worker function. docs/sweeps.md
describes the file format and the outputs.

Names are imported on first use, so ``from facility.sweep import add_sweep_parser``
(the CLI's parser) stays as light as the rest of ``facility.cli``.
"""

from importlib import import_module

_WHERE = {
    "Case": "sampling", "case_seed": "sampling", "draw": "sampling", "make_cases": "sampling",
    "Distribution": "spec", "MonteCarloSpec": "spec", "Sweep": "spec", "SweepError": "spec",
    "SweepSpec": "spec", "load_sweep": "spec",
    "flatten_summary": "case", "run_case": "case",
    "Progress": "progress",
    "SweepResult": "runner", "run_sweep": "runner",
    "add_sweep_parser": "cli", "cmd_sweep": "cli", "dask_executor": "cli",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module 'facility.sweep' has no attribute {name!r}")
    return getattr(import_module(f"facility.sweep.{_WHERE[name]}"), name)


def __dir__():
    return __all__
