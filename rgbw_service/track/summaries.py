"""Summaries of an identity run: accuracy, calibration, tracker coverage, same-track runs.

The scores ``rgbw eval --task identity`` and the tracking experiments print for an
:class:`~rgbw_service.track.pipeline.IdentityRun`.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise
from typing import Any

import numpy as np

from rgbw_service.evaluation.identity import (
    AnchorAssignment,
    assignment_accuracy,
    confidence_calibration,
    share_within,
    uncarried_on_person,
)
from rgbw_service.track.pipeline import IdentityRun

AFTER_MS = 10_000
CURVE_EDGES_S = (0.0, 2.0, 5.0, 10.0, 20.0, 40.0, float("inf"))
"""Bins of the time since a device was first heard, s (the accuracy-vs-time curve)."""


def accuracy_curve(
    anchors: Sequence[AnchorAssignment], run: IdentityRun
) -> list[tuple[float, float, float, int]]:
    """Accuracy by time since first heard: rows (lo s, hi s, accuracy, pairs)."""
    rows = []
    for lo, hi in pairwise(CURVE_EDGES_S):
        good = total = 0
        for a in anchors:
            for dev in a.devices:
                if dev not in run.carrier or dev not in run.first_heard:
                    continue
                age = (a.t - run.first_heard[dev]) / 1000.0
                if lo <= age < hi:
                    total += 1
                    good += int(a.assigned.get(dev) == run.carrier[dev])
        rows.append((lo, hi, good / total if total else float("nan"), total))
    return rows


def identity_summary(run: IdentityRun, method: str) -> dict[str, Any]:
    """What ``rgbw eval --task identity --json`` prints for one method."""
    anchors = run.anchors[method]
    acc, pairs = assignment_accuracy(anchors, run.carrier)
    acc10, pairs10 = assignment_accuracy(
        anchors, run.carrier, first_heard=run.first_heard, after_ms=AFTER_MS
    )
    conf10, ece10, _ = confidence_calibration(
        anchors, run.carrier, first_heard=run.first_heard, after_ms=AFTER_MS
    )
    acc_a, _ = assignment_accuracy(
        anchors, run.carrier, first_heard=run.first_heard, after_ms=AFTER_MS, assigned_only=True
    )
    conf_a, ece_a, pairs_a = confidence_calibration(
        anchors, run.carrier, first_heard=run.first_heard, after_ms=AFTER_MS, assigned_only=True
    )
    phantom, uncarried = uncarried_on_person(anchors, run.carrier)
    near10, _ = share_within(anchors, run.carrier, first_heard=run.first_heard, after_ms=AFTER_MS)
    w_near10, _ = share_within(
        run.w_only, run.carrier, first_heard=run.first_heard, after_ms=AFTER_MS
    )
    return {
        "method": method,
        "devices": len(run.first_heard),
        "anchors": pairs,
        "accuracy": acc,
        "accuracy_after_10s": acc10,
        "anchors_after_10s": pairs10,
        "within_1m_after_10s": near10,
        "w_only_within_1m_after_10s": w_near10,
        **tracked_summary(run, method),
        "mean_confidence_after_10s": conf10,
        "calibration_error_after_10s": ece10,
        "assigned_after_10s": pairs_a,
        "accuracy_assigned_after_10s": acc_a,
        "mean_confidence_assigned_after_10s": conf_a,
        "calibration_error_assigned_after_10s": ece_a,
        "uncarried_anchors": uncarried,
        "uncarried_on_person": phantom,
    }


def tracked_summary(run: IdentityRun, method: str) -> dict[str, float]:
    """How much of the error is the tracker's: the pairs whose carrier has a track at all.

    ``carrier_tracked`` is the share of scored (device, anchor) pairs at which some confirmed
    track is matched (within 1 m) to the device's carrier: no method can be right on the
    others, which still count as wrong in ``accuracy``. ``accuracy_when_tracked`` is the
    accuracy over the tracked pairs only (a diagnostic, not the issue's metric).
    """
    good = covered = total = 0
    for a, people in zip(run.anchors[method], run.tracked, strict=True):
        for dev in a.devices:
            if dev not in run.carrier:
                continue
            total += 1
            if run.carrier[dev] in people:
                covered += 1
                good += int(a.assigned.get(dev) == run.carrier[dev])
    nan = float("nan")
    return {
        "carrier_tracked": covered / total if total else nan,
        "accuracy_when_tracked": good / covered if covered else nan,
    }


def same_track_runs(run: IdentityRun) -> list[float]:
    """How long each person keeps one track: the durations (s) of the runs of consecutive
    frames in which the same track is matched (within 1 m) to a person. A run ends when the
    person's track changes or no track is matched (an unmatched stretch is not a run), or at
    the recording's end."""
    open_runs: dict[int, tuple[int, int]] = {}  # person → (track, start ms)
    out: list[float] = []
    last_t = 0
    for t, by_person in run.owners:
        for person, (track, start) in list(open_runs.items()):
            if by_person.get(person) != track:
                out.append((t - start) / 1000.0)
                del open_runs[person]
        for person, track in by_person.items():
            open_runs.setdefault(person, (track, t))
        last_t = t
    out += [(last_t - start) / 1000.0 for _, start in open_runs.values()]
    return out


def same_track_summary(runs: Sequence[float]) -> dict[str, float]:
    """The mean of :func:`same_track_runs` and its duration-weighted mean (Σ d² / Σ d: how long
    the run lasts that an average tracked moment belongs to), s."""
    d = np.asarray(runs, dtype=float)
    total = float(d.sum())
    nan = float("nan")
    return {
        "same_track_s": float(d.mean()) if d.size else nan,
        "same_track_weighted_s": float(np.sum(d**2) / total) if total > 0 else nan,
    }
