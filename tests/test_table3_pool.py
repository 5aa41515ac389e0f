"""table3's pooling over seeds: each share over the pairs it counts."""

from __future__ import annotations

import math
from typing import Any

import pytest

from rgbw_service.experiments.table3_pool import add_summary, method_row


def _summary(anchors: int, acc: float, after: int, acc10: float) -> dict[str, Any]:
    return {
        "anchors": anchors,
        "accuracy": acc,
        "carrier_tracked": 0.9,
        "anchors_after_10s": after,
        "accuracy_after_10s": acc10,
        "mean_confidence_after_10s": acc10,
        "calibration_error_after_10s": 0.0 if after else math.nan,
        "uncarried_anchors": 0,
        "uncarried_on_person": math.nan,
        "assigned_after_10s": after // 2,
        "accuracy_assigned_after_10s": acc10 if after // 2 else math.nan,
        "mean_confidence_assigned_after_10s": acc10 if after // 2 else math.nan,
        "calibration_error_assigned_after_10s": 0.1 if after // 2 else math.nan,
    }


def test_after_10s_shares_are_pooled_over_the_pairs_after_10s() -> None:
    """Seed A: 100 pairs, 90 after 10 s, 60 % of them right; seed B: 100 pairs, only 10 after
    10 s, all right. Pooled over the after-10 s pairs: (54 + 10) / 100 = 64 %. Weighting the
    seeds by all their pairs, as table3 did before session 13, said (60 + 100) / 2 = 80 %."""
    agg: dict[str, list[float]] = {}
    add_summary(agg, "temporal", _summary(100, 0.5, 90, 0.6))
    add_summary(agg, "temporal", _summary(100, 0.3, 10, 1.0))
    row = method_row(agg, "temporal")
    assert row["temporal_accuracy_after_10s"] == pytest.approx(0.64)
    assert row["temporal_mean_confidence_after_10s"] == pytest.approx(0.64)
    assert row["temporal_accuracy"] == pytest.approx(0.4)  # over all 200 pairs
    assert row["temporal_carrier_tracked"] == pytest.approx(0.9)
    assert math.isnan(row["temporal_uncarried_on_person"])  # no phone nobody carries


def test_a_seed_without_pairs_after_10s_adds_nothing() -> None:
    agg: dict[str, list[float]] = {}
    add_summary(agg, "greedy", _summary(20, 0.5, 0, math.nan))
    row = method_row(agg, "greedy")
    assert math.isnan(row["greedy_accuracy_after_10s"])
    assert math.isnan(row["greedy_calibration_error_after_10s"])
    assert row["greedy_accuracy"] == pytest.approx(0.5)
    add_summary(agg, "greedy", _summary(20, 0.5, 10, 0.7))
    assert method_row(agg, "greedy")["greedy_accuracy_after_10s"] == pytest.approx(0.7)


def test_uncarried_share_is_pooled_over_the_uncarried_anchors() -> None:
    agg: dict[str, list[float]] = {}
    for n, share in ((30, 0.5), (10, 0.1)):
        s = _summary(50, 0.5, 40, 0.5) | {"uncarried_anchors": n, "uncarried_on_person": share}
        add_summary(agg, "hungarian", s)
    assert method_row(agg, "hungarian")["hungarian_uncarried_on_person"] == pytest.approx(0.4)


def test_the_published_answers_calibration_is_pooled_over_the_assigned_pairs() -> None:
    agg: dict[str, list[float]] = {}
    add_summary(agg, "temporal", _summary(100, 0.5, 90, 0.6) | {"assigned_after_10s": 30})
    add_summary(agg, "temporal", _summary(100, 0.3, 10, 1.0) | {"assigned_after_10s": 10})
    add_summary(agg, "temporal", _summary(20, 0.3, 1, math.nan))  # no assigned pair: nothing
    row = method_row(agg, "temporal")
    assert row["temporal_mean_confidence_assigned_after_10s"] == pytest.approx(
        (0.6 * 30 + 1.0 * 10) / 40
    )
    assert row["temporal_calibration_error_assigned_after_10s"] == pytest.approx(0.1)
