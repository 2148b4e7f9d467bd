"""Small validation helpers shared by the parameter and input classes.

Every error names the offending field, its value and the allowed range, so that a
user who mistypes a parameter learns what is wrong without reading the source.
"""

from __future__ import annotations

import math
from numbers import Real


def _is_number(value: object) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool)


def require_number(owner: str, name: str, value: object) -> float:
    """Return ``value`` as float or raise ``TypeError`` naming the field."""
    if not _is_number(value):
        raise TypeError(f"{owner}.{name} must be a real number, got {value!r}")
    value = float(value)
    if math.isnan(value):
        raise ValueError(f"{owner}.{name} is NaN; a finite value is required")
    return value


def require_positive(owner: str, name: str, value: object, *, allow_inf: bool = False) -> float:
    """Strictly positive (and finite unless ``allow_inf``)."""
    value = require_number(owner, name, value)
    if math.isinf(value) and not (allow_inf and value > 0):
        allowed = "a positive number or math.inf" if allow_inf else "a finite positive number"
        raise ValueError(f"{owner}.{name} = {value!r} is not allowed; expected {allowed}")
    if value <= 0.0:
        extra = " (use math.inf for a rigid carcass)" if allow_inf else ""
        raise ValueError(f"{owner}.{name} = {value!r} must be > 0{extra}")
    return value


def require_nonnegative(owner: str, name: str, value: object) -> float:
    """Non-negative and finite."""
    value = require_number(owner, name, value)
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"{owner}.{name} = {value!r} must be finite and >= 0")
    return value


def require_finite(owner: str, name: str, value: object) -> float:
    """Any finite real number."""
    value = require_number(owner, name, value)
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{name} = {value!r} must be finite")
    return value
