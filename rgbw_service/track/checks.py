"""Checks of the numbers the tracking roles and the identity models are built with.

Each raises :class:`~rgbw_service.errors.InputError` naming the parameter, what it expects and
what it got; NaN never passes (every comparison with NaN is false).
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Any

from rgbw_service.errors import InputError


def positive(name: str, value: Any, *, finite: bool = True, unit: str = "") -> float:
    """``value`` as a float > 0 (and finite unless ``finite`` is False)."""
    what = f"a positive{' finite' if finite else ''} value{unit}"
    if not is_real(value) or not value > 0 or (finite and not math.isfinite(value)):
        raise InputError(f"{name}: expected {what}, got {value!r}")
    return float(value)


def non_negative(name: str, value: Any, *, finite: bool = True, unit: str = "") -> float:
    """``value`` as a float ≥ 0 (and finite unless ``finite`` is False)."""
    what = f"a{' finite' if finite else ''} value ≥ 0{unit}"
    if not is_real(value) or not value >= 0 or (finite and not math.isfinite(value)):
        raise InputError(f"{name}: expected {what}, got {value!r}")
    return float(value)


def finite(name: str, value: Any, *, unit: str = "") -> float:
    """``value`` as a finite float."""
    if not is_real(value) or not math.isfinite(value):
        raise InputError(f"{name}: expected a finite number{unit}, got {value!r}")
    return float(value)


def integer(name: str, value: Any, *, minimum: int, unit: str = "") -> int:
    """``value`` as an int ≥ ``minimum`` (a float, even 3.0, is refused: counts and ms are
    integers, and truncating 2.5 would be a silent change)."""
    if not isinstance(value, Integral) or isinstance(value, bool) or value < minimum:
        raise InputError(f"{name}: expected an integer ≥ {minimum}{unit}, got {value!r}")
    return int(value)


def probability(name: str, value: Any) -> float:
    """``value`` as a float in [0, 1]."""
    if not is_real(value) or not 0 <= value <= 1:
        raise InputError(f"{name}: expected a probability in [0, 1], got {value!r}")
    return float(value)


def is_real(value: Any) -> bool:
    """Whether ``value`` is a real number (bool is not)."""
    return isinstance(value, Real) and not isinstance(value, bool)
