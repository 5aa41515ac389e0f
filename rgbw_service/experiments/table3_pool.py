"""Pooling of table3's per-seed results into one row per crowd size (sums over the seeds'
pairs, so each pair weighs the same)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from rgbw_service.evaluation.identity import share_within
from rgbw_service.track.pipeline import METHODS, IdentityRun
from rgbw_service.track.summaries import AFTER_MS

W_ONLY = "w_only"
"""The devices' W-only positions, scored like a method's answers by ``within_1m``."""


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
