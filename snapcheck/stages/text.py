"""Number formatting for the stages' sentences (:func:`snapcheck.units.format_number`) and JSON for summary.json."""

from __future__ import annotations

import math

import numpy as np

from ..units import format_number

__all__ = ["fmt", "fmt_lengths", "finite_or_none", "log_or_none", "jsonable", "overall_source"]


def fmt(x, unit: str | None = None, digits: int = 3) -> str:
    """A number in the stages' sentences: :func:`snapcheck.units.format_number` (the one number format).

    Examples
    --------
    >>> fmt(2.1e9, "Msun"), fmt(1050, "cm^-3"), fmt(77.5), fmt(0.031), fmt(None)
    ('2.10e9 Msun', '1050 cm^-3', '77.5', '0.031', 'n/a')
    """
    return format_number(x, digits, unit)


def fmt_lengths(values_pc, digits: int = 4) -> str:
    """Lengths given in pc, printed together in the unit that suits the largest (pc, kpc or Mpc).

    Examples
    --------
    >>> fmt_lengths((2900.0, 2546.0, 1162.0)), fmt_lengths((1.904e6, 2.1e5, 3.3e4)), fmt_lengths((12.5, 3.0))
    ('(2.9, 2.546, 1.162) kpc', '(1.904, 0.21, 0.033) Mpc', '(12.5, 3) pc')
    """
    values = [float(v) for v in values_pc]
    big = max((abs(v) for v in values), default=0.0)
    scale, unit = (1e6, "Mpc") if big >= 1e6 else (1e3, "kpc") if big >= 1e3 else (1.0, "pc")
    return "(" + ", ".join(format_number(v / scale, digits) for v in values) + f") {unit}"


def finite_or_none(x):
    """float(x), or None for None, NaN, infinity or a non-number (summary.json writes null)."""
    if x is None:
        return None
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def log_or_none(x) -> float | None:
    """log10(x) to 4 decimals, None when x is not positive and finite (as the paper prints zone masses)."""
    return round(math.log10(x), 4) if x and x > 0 and math.isfinite(x) else None


def jsonable(v):
    """A JSON-ready copy of ``v`` (numpy scalars to Python, NaN to None, unyt to numbers, others to str)."""
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return finite_or_none(v)
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if v is None or isinstance(v, (int, str)):
        return v
    if hasattr(v, "to_value"):
        return finite_or_none(v.v) if np.ndim(v) == 0 else [finite_or_none(x) for x in np.ravel(v.v)]
    return getattr(v, "name", None) or str(v)


def overall_source(sources: dict) -> str:
    """One string for the sources of the resolution parameters ("file metadata", or a list)."""
    values = list(dict.fromkeys(str(v) for v in sources.values()))
    return values[0] if len(values) == 1 else ", ".join(values) if values else "unknown"
