"""Hand-computed cases for the metric code (localization, identity, MOTA / IDF1 / MOTP)."""

from __future__ import annotations

import numpy as np
import pytest

from rgbw_service.evaluation.identity import (
    AnchorAssignment,
    assignment_accuracy,
    confidence_calibration,
)
from rgbw_service.evaluation.localization import LocalizationTally, match_frame
from rgbw_service.recording.reader import TruthFrame
from rgbw_service.track.metrics import mot_scores
from rgbw_service.track.output import PersonRecord


def _rec(t: int, x: float, track: int) -> PersonRecord:
    return PersonRecord(
        t=t, x=x, y=0.0, track=track, device=None, devices=(), confidence=1.0,
        device_confidence=0.0, error_m=0.5,
    )  # fmt: skip


def _truth(t: int, person: list[int], x: list[float], device: tuple[str | None, ...]) -> TruthFrame:
    xy = np.column_stack([x, np.zeros(len(x))]).reshape(-1, 2)
    return TruthFrame(t=t, person=np.array(person, dtype=np.int64), xy=xy, device=device)


def test_person_with_two_devices_is_one_object() -> None:
    # truth.csv lists a person once per device carried; one track exactly on them: MOTA 1, IDF1 1
    frames = [(_truth(t, [1, 1], [0.0, 0.0], ("a", "b")), [_rec(t, 0.0, 7)]) for t in (0, 66, 133)]
    s = mot_scores(frames)
    assert s["mota"] == pytest.approx(1.0)
    assert s["idf1"] == pytest.approx(1.0)
    assert s["num_unique_objects"] == 1


def test_motp_is_the_mean_distance_and_1m_is_a_match() -> None:
    # distances 0.3, 0.4 (track 7), then 0.5 on track 8 (a switch): MOTP = 0.4 m, not the RMS
    frames = [
        (_truth(0, [1], [0.0], (None,)), [_rec(0, 0.3, 7)]),
        (_truth(66, [1], [0.0], (None,)), [_rec(66, 0.4, 7)]),
        (_truth(133, [1], [0.0], (None,)), [_rec(133, 0.5, 8)]),
    ]
    s = mot_scores(frames)
    assert s["motp"] == pytest.approx(0.4)
    assert s["num_switches"] == 1
    at_1m = mot_scores([(_truth(0, [1], [0.0], (None,)), [_rec(0, 1.0, 7)])])
    assert at_1m["mota"] == pytest.approx(1.0)  # "at most max_distance": 1 m matches


def test_localization_hand_case() -> None:
    # exactly 1 m is not a TP ("less than 1 m"); Hungarian keeps both TPs where greedy keeps one
    assert match_frame(np.array([[1.0, 0.0]]), np.array([[0.0, 0.0]])).tp == 0
    m = match_frame(np.array([[0.0, 0.0], [0.9, 0.0]]), np.array([[0.5, 0.0], [1.7, 0.0]]))
    assert m.tp == 2 and m.errors.tolist() == pytest.approx([0.5, 0.8])
    t = LocalizationTally()
    t.add(np.array([[0.0, 0.0], [0.9, 0.0]]), np.array([[0.5, 0.0], [1.7, 0.0]]))
    t.add(np.array([[5.0, 5.0]]), np.zeros((0, 2)))
    t.add(np.zeros((0, 2)), np.array([[3.0, 3.0]]))
    s = t.summary()
    assert (s["recall"], s["precision"]) == pytest.approx((2 / 3, 2 / 3))
    assert s["mean_error_m"] == pytest.approx(0.65)


def test_identity_hand_case() -> None:
    a = AnchorAssignment
    anchors = [
        a(0, ("a",), {"a": 1}),
        a(9_999, ("a",), {"a": 1}),
        a(10_000, ("a",), {"a": 2}),  # exactly 10 s after first heard: counted
        a(10_001, ("a", "b"), {"a": 1}),  # b unassigned: a wrong pair
    ]
    carrier = {"a": 1, "b": 2}
    assert assignment_accuracy(anchors, carrier) == (pytest.approx(3 / 5), 5)
    after = assignment_accuracy(
        anchors, carrier, first_heard={"a": 0, "b": 10_001}, after_ms=10_000
    )
    assert after == (pytest.approx(1 / 2), 2)
    conf = {"a": 0.05, "b": 0.1, "c": 1.0, "d": 0.95}
    one = a(0, ("a", "b", "c", "d"), {"a": 1, "b": 1, "c": 1, "d": None}, conf)
    mean, ece, n = confidence_calibration([one], {"a": 1, "b": 2, "c": 1, "d": 1})
    # bins [0, .1): |1 − .05|, [.1, .2): |0 − .1|, [.9, 1]: |.5 − .975|, weighted 1/4, 1/4, 2/4
    assert (mean, ece, n) == (pytest.approx(0.525), pytest.approx(0.5), 4)
