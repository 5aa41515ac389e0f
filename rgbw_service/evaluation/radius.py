"""Radius-error statistics (paper Fig. 2): error = estimated radius − true radius, metres.

The true radius is the ground distance from the person's ground point to the antenna's
(x, y): ring images live on the ground plane, so that is the distance they must estimate.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from rgbw_service.errors import InputError

DEFAULT_BINS_M: tuple[float, ...] = (0.0, 2.0, 4.0, 6.0, 8.0, 12.0)
OUTLIER_M = 1.5  # the paper's noise label: more than 1.5 m from the truth (§3.2)


@dataclass(frozen=True)
class ErrorStats:
    """Summary of a set of radius errors (metres)."""

    n: int
    mean: float
    median: float
    std: float
    q25: float
    q75: float
    outlier_share: float  # share with |error| > OUTLIER_M

    def as_dict(self) -> dict[str, float | int]:
        return dict(self.__dict__)


def error_stats(errors: np.ndarray) -> ErrorStats:
    """Statistics of an error array of shape (n,); NaN fields when n = 0."""
    e = np.asarray(errors, dtype=float).ravel()
    if e.size == 0:
        nan = float("nan")
        return ErrorStats(0, nan, nan, nan, nan, nan, nan)
    if not np.all(np.isfinite(e)):
        raise InputError("errors: contains NaN or infinite values")
    q25, med, q75 = np.percentile(e, [25, 50, 75])
    return ErrorStats(
        n=int(e.size),
        mean=float(e.mean()),
        median=float(med),
        std=float(e.std()),
        q25=float(q25),
        q75=float(q75),
        outlier_share=float(np.mean(np.abs(e) > OUTLIER_M)),
    )


def binned_error_stats(
    estimated: np.ndarray, true: np.ndarray, bins: tuple[float, ...] = DEFAULT_BINS_M
) -> list[tuple[float, float, ErrorStats]]:
    """Error statistics per true-distance bin (Fig. 2b): ``[(lo, hi, stats), ...]``.

    ``estimated`` and ``true`` are radii of shape (n,); bins are edges in metres, increasing.
    """
    est = np.asarray(estimated, dtype=float).ravel()
    tru = np.asarray(true, dtype=float).ravel()
    if est.shape != tru.shape:
        raise InputError(f"estimated, true: shapes differ ({est.shape} vs {tru.shape})")
    edges = np.asarray(bins, dtype=float)
    if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0):
        raise InputError(f"bins: expected increasing edges, got {bins}")
    out = []
    for lo, hi in itertools.pairwise(edges):
        sel = (tru >= lo) & (tru < hi)
        out.append((float(lo), float(hi), error_stats(est[sel] - tru[sel])))
    return out
