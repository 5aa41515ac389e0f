"""Pooling of table3's per-seed results into one row per crowd size (sums over the seeds'
pairs, so each pair weighs the same).

Each share is pooled over the pairs it counts: ``accuracy`` and ``carrier_tracked`` over all
(device, anchor) pairs, the after-10 s figures over the pairs at least 10 s after the device
was first heard (``anchors_after_10s``). Until session 13 the after-10 s figures were weighted
by all pairs, which over-weighted a seed whose devices were heard late."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from rgbw_service.evaluation.identity import share_within
from rgbw_service.track.pipeline import METHODS, IdentityRun
from rgbw_service.track.summaries import AFTER_MS

W_ONLY = "w_only"
"""The devices' W-only positions, scored like a method's answers by ``within_1m``."""


_ALL = ("accuracy", "carrier_tracked")
_AFTER = ("accuracy_after_10s", "mean_confidence_after_10s", "calibration_error_after_10s")
_ASSIGNED = (
    "accuracy_assigned_after_10s",
    "mean_confidence_assigned_after_10s",
    "calibration_error_assigned_after_10s",
)
"""Over the assigned pairs after 10 s (``assigned_after_10s``): the published answers."""
_ROW = (
    "accuracy",
    "accuracy_after_10s",
    "carrier_tracked",
    *_AFTER[1:],
    "uncarried_on_person",
    *_ASSIGNED,
)
"""The row's shares in table3's order (the JSON keys as they were)."""


def add_summary(agg: dict[str, list[float]], method: str, summary: dict[str, Any]) -> None:
    """Add one seed's ``identity_summary`` of ``method`` to the pooled sums ``agg``:
    key → [Σ share × pairs, Σ pairs] (a share without pairs, NaN, adds nothing)."""
    for keys, weight in (
        (_ALL, summary["anchors"]),
        (_AFTER, summary["anchors_after_10s"]),
        (_ASSIGNED, summary["assigned_after_10s"]),
    ):
        for k in keys:
            if weight and math.isfinite(summary[k]):
                acc = agg.setdefault(f"{method}.{k}", [0.0, 0.0])
                acc[0] += summary[k] * weight
                acc[1] += weight
    if summary["uncarried_anchors"]:
        acc = agg.setdefault(f"{method}.uncarried_on_person", [0.0, 0.0])
        acc[0] += summary["uncarried_on_person"] * summary["uncarried_anchors"]
        acc[1] += summary["uncarried_anchors"]


def method_row(agg: dict[str, list[float]], method: str) -> dict[str, float]:
    """The row's ``{method}_{share}`` from the pooled sums (NaN without pairs)."""
    out = {}
    for k in _ROW:
        total, pairs = agg.get(f"{method}.{k}", (0.0, 0.0))
        out[f"{method}_{k}"] = total / pairs if pairs else math.nan
    return out


def pool_curve(
    by_n: dict[int, list[list[float]]], n: int, curve: Sequence[tuple[float, float, float, int]]
) -> None:
    """Add one run's accuracy curve (:func:`accuracy_curve`'s rows) to the pooled sums of
    ``n`` people: per bin [Σ accuracy × pairs, Σ pairs]."""
    acc = by_n.setdefault(n, [[0.0, 0.0] for _ in curve])
    for i, (_, _, a, cnt) in enumerate(curve):
        if cnt:
            acc[i][0] += a * cnt
            acc[i][1] += cnt


def add_within(sums: dict[str, list[float]], run: IdentityRun) -> None:
    """Add one run's pairs within 1 m of the carrier after 10 s (every method, and the W-only
    positions) to ``sums``: name → [Σ pairs within, Σ pairs]."""
    answers = {m: run.anchors[m] for m in METHODS} | {W_ONLY: run.w_only}
    for name, anchors in answers.items():
        share, pairs = share_within(
            anchors, run.carrier, first_heard=run.first_heard, after_ms=AFTER_MS
        )
        acc = sums.setdefault(name, [0.0, 0.0])
        if pairs:
            acc[0] += share * pairs
            acc[1] += pairs


def within_row(sums: dict[str, list[float]]) -> dict[str, float]:
    """The row's ``{name}_within_1m_after_10s`` from the pooled sums (NaN without pairs)."""
    return {
        f"{name}_within_1m_after_10s": (acc[0] / acc[1] if acc[1] else math.nan)
        for name, acc in sums.items()
    }
