"""Checks of the tunables the sparse methods share (InputError naming the argument)."""

from __future__ import annotations

import math

from rgbw_service.errors import InputError


def check_noise(noise: float) -> float:
    """``noise`` (ε² as a share of ‖F‖²) in [0, 1): at 1 or more x = 0 explains every frame."""
    if not 0.0 <= noise < 1.0:
        raise InputError(f"noise: expected a share in [0, 1), got {noise}")
    return float(noise)


def check_min_support(min_support: float) -> float:
    """``min_support`` (least foreground share of a candidate rectangle) in [0, 1]."""
    if not (isinstance(min_support, int | float) and math.isfinite(min_support)) or not (
        0.0 <= min_support <= 1.0
    ):
        raise InputError(f"min_support: expected a share in [0, 1], got {min_support}")
    return float(min_support)
