"""Pieces every scenario schema block shares (facility/scenario/, safety/, faults/)."""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict

__all__ = ["Strict", "finite_numbers", "vector", "is_rigid_body_inertia"]


class Strict(BaseModel):
    """A schema block: unknown keys are errors, values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def finite_numbers(v, n: int | None, positive: bool = False, nonneg: bool = False,
                   at_most: float | None = None, at_least: float | None = None) -> tuple[float, ...]:
    """A list of ``n`` (any number if None) finite numbers, as floats; ValueError otherwise.

    Booleans are not numbers here, and a Python int too large for a float is refused
    rather than overflowing. Optionally each value must be > 0, >= 0, |x| <= at_most, or
    >= at_least.
    """
    if not isinstance(v, (list, tuple)):
        raise ValueError(f"expected a list of {n} numbers" if n is not None else "expected a list of numbers")
    if n is not None and len(v) != n:
        raise ValueError(f"expected {n} values, got {len(v)}")
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise ValueError(f"expected numbers, got {x!r}")
        try:
            x = float(x)
        except OverflowError:
            raise ValueError("expected finite numbers, got an integer too large for a float") from None
        if not math.isfinite(x):
            raise ValueError(f"expected finite numbers, got {x!r}")
        if at_most is not None and abs(x) > at_most:
            raise ValueError(f"expected values within +-{at_most:g}, got {x!r}")
        if positive and x <= 0:
            raise ValueError(f"expected positive values, got {x!r}")
        if nonneg and x < 0:
            raise ValueError(f"expected non-negative values, got {x!r}")
        if at_least is not None and x < at_least:
            raise ValueError(f"expected values >= {at_least:g}, got {x!r}")
        out.append(x)
    return tuple(out)


def vector(n: int, positive: bool = False, nonneg: bool = False, at_most: float | None = None,
         at_least: float | None = None):
    """A before-validator: n finite numbers (optionally > 0, >= 0, |x| <= at_most, >= at_least); None passes."""

    def check(v):
        return v if v is None else finite_numbers(v, n, positive=positive, nonneg=nonneg, at_most=at_most,
                                                  at_least=at_least)

    return check


def unit_quaternion(v):
    """An after-validator: a quaternion of norm 1 (to 1e-6), else the one-line reason."""
    norm = math.hypot(*v)  # no overflow warning for huge components
    if abs(norm - 1.0) > 1e-6:
        raise ValueError(f"expected a unit quaternion, norm is {norm:.6g}")
    return v


def is_rigid_body_inertia(principal) -> bool:
    """Whether three principal moments of inertia can belong to a rigid body: each at most
    the sum of the other two (the triangle inequality)."""
    a, b, c = principal
    return a + b >= c and a + c >= b and b + c >= a
