"""The parameters a :class:`~rgbw_service.radio.model.RadioModel` is fitted with (§3), checked
when built: :class:`ModelParams` refuses an impossible value with one ``InputError`` line per
field (``docs/radio.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from rgbw_service.errors import InputError

NOISE_LABEL_M = 1.5  # §3.2: a corrected radius more than 1.5 m from the truth is noise


@dataclass(frozen=True)
class ModelParams:
    """The parameters a model is fitted with (all stored in the model file)."""

    lags: int = 4
    correction_fit: Literal["inverse", "forward"] = "inverse"
    window_ms: int = 3000
    noise_m: float = NOISE_LABEL_M
    quantiles: tuple[float, float] = (0.2, 0.8)
    bound_k: int = 40
    min_half_width_m: float = 0.1
    svc_c: float = 1.0
    svc_gamma: float = 1.0
    svc_balanced: bool = False
    svc_grid: bool = True
    svr_c: float = 10.0
    max_train: int = 3000
    folds: int = 3
    fingerprint_cell_m: float = 0.5
    seed: int = 0
    radius_folds: int = 5
    """K of the K-fold that measures the W-only position radius at fitting time
    (:mod:`.position_radius`); 0: not measured (the fit is then K + 1 times quicker)."""

    def __post_init__(self) -> None:
        problems = _param_problems(self)
        if problems:
            raise InputError("\n".join(f"ModelParams.{p}" for p in problems))

    def lags_of(self, temporal: bool) -> int:
        return self.lags if temporal else 1


def _param_problems(p: ModelParams) -> list[str]:
    """One ``field: expected …, got …`` line per invalid parameter of ``p``."""

    def integer(v: object) -> bool:
        return isinstance(v, int | np.integer) and not isinstance(v, bool)

    def number(v: object) -> bool:
        return (
            isinstance(v, int | float | np.number)
            and not isinstance(v, bool)
            and bool(np.isfinite(v))
        )

    out = []
    for name, least in (("lags", 1), ("window_ms", 1), ("bound_k", 1), ("max_train", 1)):
        v = getattr(p, name)
        if not integer(v) or v < least:
            out.append(f"{name}: expected an integer ≥ {least}, got {v!r}")
    if not integer(p.folds) or p.folds < 2:
        out.append(f"folds: expected an integer ≥ 2, got {p.folds!r}")
    if not integer(p.radius_folds) or p.radius_folds == 1 or p.radius_folds < 0:
        out.append(
            f"radius_folds: expected 0 (not measured) or an integer ≥ 2, got {p.radius_folds!r}"
        )
    if not integer(p.seed) or p.seed < 0:
        out.append(f"seed: expected an integer ≥ 0, got {p.seed!r}")
    if p.correction_fit not in ("inverse", "forward"):
        out.append(f"correction_fit: expected 'inverse' or 'forward', got {p.correction_fit!r}")
    for name in ("noise_m", "svc_c", "svc_gamma", "svr_c", "fingerprint_cell_m"):
        v = getattr(p, name)
        if not number(v) or v <= 0:
            out.append(f"{name}: expected a positive number, got {v!r}")
    if not number(p.min_half_width_m) or p.min_half_width_m < 0:
        out.append(f"min_half_width_m: expected a number ≥ 0, got {p.min_half_width_m!r}")
    q = p.quantiles
    if not (
        isinstance(q, tuple) and len(q) == 2 and all(number(v) for v in q) and 0 < q[0] < q[1] < 1
    ):
        out.append(f"quantiles: expected (lo, hi) with 0 < lo < hi < 1, got {q!r}")
    for name in ("svc_balanced", "svc_grid"):
        if not isinstance(getattr(p, name), bool):
            out.append(f"{name}: expected True or False, got {getattr(p, name)!r}")
    return out
