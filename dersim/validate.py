"""Checks of user input: each returns the clean value or raises ``ValueError`` naming the parameter
and its valid range. The bottom layer of the package: it imports nothing from dersim."""

from __future__ import annotations

import math

__all__ = ["LOAD_MAX", "INT32_MAX", "TOL_MAX", "check_finite", "check_positive", "check_vec3", "check_int", "check_in", "check_tol", "check_choice"]


def check_finite(name: str, value) -> float:
    """``value`` as a float, or ``ValueError`` naming ``name`` if it is not a finite number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return v


def check_positive(name: str, value) -> float:
    v = check_finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def check_in(name: str, value, low: float, high: float, *, closed_low: bool = True, closed_high: bool = False) -> float:
    """A finite number in the interval from ``low`` to ``high`` (closed or open at each end)."""
    v = check_finite(name, value)
    ok_low = v >= low if closed_low else v > low
    ok_high = v <= high if closed_high else v < high
    if not (ok_low and ok_high):
        span = ("[" if closed_low else "(") + f"{low:g}, {high:g}" + ("]" if closed_high else ")")
        raise ValueError(f"{name} must be in {span}, got {value!r}")
    return v


# The loosest residual tolerance a solve takes: the residual is a moment imbalance over the load
# scale, and at 1e-2 a solve has moved well off its start (at 0.5 the undeformed rod itself passed
# as converged, after no step).
TOL_MAX = 1e-2


def check_tol(name: str, value) -> float:
    """A residual tolerance: in (0, ``TOL_MAX``]."""
    return check_in(name, value, 0.0, TOL_MAX, closed_low=False, closed_high=True)


def check_int(name: str, value, low: int, high: int | None = None) -> int:
    """An integer ``>= low`` (and ``<= high`` when given)."""
    try:
        ok = int(value) == value
    except (TypeError, ValueError, OverflowError):
        ok = False
    span = f">= {low}" if high is None else f"in [{low}, {high}]"
    if not ok or value < low or (high is not None and value > high):
        raise ValueError(f"{name} must be an integer {span}, got {value!r}")
    return int(value)


# The largest magnitude of a dimensionless load (a weight, a force, a moment, a Cauchy number): the
# paper's plants have |W| and C_Y of tens to a thousand, and a load near 1e154 overflows the square
# the rod's load scale is built from (its residual then reads 0, a false convergence).
LOAD_MAX = 1e8
INT32_MAX = 2**31 - 1  # the largest count a Warp kernel's int holds (an iteration cap)


def check_vec3(name: str, value, bound: float | None = None) -> tuple[float, float, float]:
    """Three finite numbers (each of magnitude at most ``bound`` when given)."""
    try:
        vals = tuple(value)
    except TypeError:
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}") from None
    if len(vals) != 3:
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    out = tuple(check_finite(f"{name}[{i}]", v) for i, v in enumerate(vals))
    if bound is not None:
        for i, v in enumerate(out):
            if abs(v) > bound:
                raise ValueError(f"{name}[{i}] must be in [-{bound:g}, {bound:g}], got {vals[i]!r}")
    return out


def check_choice(name: str, value, choices) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
    return value
