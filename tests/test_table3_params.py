"""``rgbw experiment table3 --param NAME=VALUE``: overrides of the temporal parameters."""

from __future__ import annotations

from typing import Any

import pytest

from rgbw_service.errors import InputError
from rgbw_service.track.evaluate import with_overrides
from rgbw_service.track.pipeline import CLEAN_IDENTITY, LOCALIZER_IDENTITY


def test_overrides_change_only_the_named_fields() -> None:
    p = with_overrides(LOCALIZER_IDENTITY, ["memory_s=5", "active_ms=2000"])
    assert p.memory_s == 5.0 and p.active_ms == 2000 and isinstance(p.active_ms, int)
    assert p.position_weight == LOCALIZER_IDENTITY.position_weight
    assert with_overrides(CLEAN_IDENTITY, []) == CLEAN_IDENTITY
    cal = with_overrides(LOCALIZER_IDENTITY, ["confidence_calibration=none"])
    assert cal.confidence_calibration is None
    cal = with_overrides(CLEAN_IDENTITY, ["confidence_calibration=1,0.5,-1"])
    assert cal.confidence_calibration == (1.0, 0.5, -1.0)


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("memory=5", "NAME one of"),
        ("memory_s", "NAME=VALUE"),
        ("memory_s=five", "expected a number, got 'five'"),
        ("active_ms=1.5", "expected an integer, got '1.5'"),
        ("memory_s=-1", "memory_s: expected a positive value"),
        ("confidence_calibration=1,2", "expected none or three numbers w0,w1,w2, got '1,2'"),
        ("confidence_calibration=a,b,c", "expected none or three numbers"),
        ("confidence_calibration=1,nan,0", "confidence_calibration: expected None or three"),
    ],
)
def test_bad_overrides_name_the_field(item: str, message: str) -> None:
    with pytest.raises(InputError, match=message):
        with_overrides(CLEAN_IDENTITY, [item])


def test_same_track_runs_end_at_a_change_a_gap_and_the_end() -> None:
    from rgbw_service.track.evaluate import same_track_runs, same_track_summary
    from rgbw_service.track.pipeline import IdentityRun

    run = IdentityRun()
    # person 1: track 7 for 0–200 ms, then track 8 (a swap) to the end at 400 ms;
    # person 2: track 9 at 0–100 ms, untracked at 200, track 9 again at 300–400 ms
    run.owners = [
        (0, {1: 7, 2: 9}),
        (100, {1: 7, 2: 9}),
        (200, {1: 8}),
        (300, {1: 8, 2: 9}),
        (400, {1: 8, 2: 9}),
    ]
    assert sorted(same_track_runs(run)) == [0.1, 0.2, 0.2, 0.2]
    s = same_track_summary([1.0, 3.0])
    assert s["same_track_s"] == 2.0 and s["same_track_weighted_s"] == 2.5


def test_confidence_calibration_bins_and_counts() -> None:
    from rgbw_service.evaluation.identity import (
        AnchorAssignment,
        assignment_accuracy,
        confidence_calibration,
    )

    carrier = {"a": 1, "b": 2}
    anchors = [
        AnchorAssignment(0, ("a", "b"), {"a": 1, "b": 1}, {"a": 0.9, "b": 0.9}),
        AnchorAssignment(100, ("a", "b"), {"a": 1, "b": None}, {"a": 0.15, "b": 0.15}),
        AnchorAssignment(200, ("a",), {"a": 1}),  # no confidence: not counted
    ]
    mean, ece, n = confidence_calibration(anchors, carrier)
    assert n == 4 and mean == pytest.approx(0.525)
    # bin 0.9: half right, |0.5 − 0.9|; bin 0.1: half right, |0.5 − 0.15|
    assert ece == pytest.approx(0.5 * 0.4 + 0.5 * 0.35)
    assert confidence_calibration([], carrier)[2] == 0
    # the published answers only: b's unassigned answer (P(∅) 0.15, counted wrong) left out
    mean, ece, n = confidence_calibration(anchors, carrier, assigned_only=True)
    assert n == 3 and mean == pytest.approx((0.9 + 0.9 + 0.15) / 3)
    # bin 0.9: a right, b wrong, |0.5 − 0.9|; bin 0.1: a right, |1 − 0.15|
    assert ece == pytest.approx(2 / 3 * 0.4 + 1 / 3 * 0.85)
    # a, a, b→1, a
    assert assignment_accuracy(anchors, carrier, assigned_only=True) == (pytest.approx(3 / 4), 4)


def test_temperature_scales_the_confidence_but_not_the_answer() -> None:
    import numpy as np
    from track_fakes import ANTENNAS, observation

    from rgbw_service.track.identity import TemporalIdentity
    from rgbw_service.track.identity.temporal import TemporalParams
    from rgbw_service.track.tracker import TrackState

    def track(tid: int, xy: tuple[float, float]) -> TrackState:
        return TrackState(0, tid, tid, np.array(xy), np.zeros(2), np.eye(2) * 0.01, True, 1, 0.2)

    tracks = [track(0, (2.0, 2.0)), track(1, (6.0, 6.0))]
    out = {}
    for temp in (0.25, 1.0, 4.0):
        rng = np.random.default_rng(0)
        model = TemporalIdentity(ANTENNAS, 5.66, TemporalParams(confidence_temperature=temp))
        for k in range(20):
            model.observe(200 * k, [observation("d", np.array([6.0, 6.0]), rng)], tracks)
        out[temp] = model.assign(3800, tracks)["d"]
    assert {a.track for a in out.values()} == {1}
    assert out[0.25].confidence > out[1.0].confidence > out[4.0].confidence > 0
    with pytest.raises(InputError, match="confidence_temperature"):
        TemporalParams(confidence_temperature=0)


def test_platt_calibration_maps_an_assigned_answer_s_posterior_and_track_count() -> None:
    """``confidence_calibration`` (w₀, w₁, w₂): an assigned answer reports
    σ(w₀ + w₁ logit P + w₂ ln J); the answers themselves and an unassigned answer's P(∅) are
    those of the posterior."""
    import math

    import numpy as np
    from track_fakes import ANTENNAS, observation

    from rgbw_service.track.identity import TemporalIdentity
    from rgbw_service.track.identity.temporal import TemporalParams
    from rgbw_service.track.pipeline import LOCALIZER_IDENTITY
    from rgbw_service.track.tracker import TrackState

    def track(tid: int, xy: tuple[float, float]) -> TrackState:
        return TrackState(0, tid, tid, np.array(xy), np.zeros(2), np.eye(2) * 0.01, True, 1, 0.2)

    def run(cal: tuple[float, float, float] | None, n_tracks: int) -> dict[str, Any]:
        tracks = [track(k, (1.0 + 1.5 * k, 6.0 - 1.2 * k)) for k in range(n_tracks)]
        rng = np.random.default_rng(0)
        model = TemporalIdentity(ANTENNAS, 5.66, TemporalParams(confidence_calibration=cal))
        for k in range(20):
            model.observe(200 * k, [observation("d", np.array(tracks[1].xy), rng)], tracks)
        return {"a": model.assign(3800, tracks)["d"], "post": model.posterior("d", tracks)}

    cal = (1.39, 0.49, -0.81)
    for n_tracks in (2, 5):
        raw, platt = run(None, n_tracks), run(cal, n_tracks)
        assert raw["a"].track == platt["a"].track == 1  # the same answer
        p = raw["post"][1]
        assert raw["a"].confidence == pytest.approx(p)
        z = cal[0] + cal[1] * math.log(p / (1 - p)) + cal[2] * math.log(n_tracks)
        assert platt["a"].confidence == pytest.approx(1 / (1 + math.exp(-z)))
    assert run((0.0, 1.0, 0.0), 3)["a"].confidence == pytest.approx(run(None, 3)["post"][1])
    assert LOCALIZER_IDENTITY.confidence_calibration == cal
    for bad in ((1.0, 2.0), (1.0, float("nan"), 0.0), ("1", 0.0, 0.0), [1.0, 1.0, 0.0]):
        with pytest.raises(InputError, match="confidence_calibration: expected None or three"):
            TemporalParams(confidence_calibration=bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("method", ["ring-only", "rgbw-complete"])
def test_rgbw_serve_s_engine_takes_the_localizer_s_identity_parameters(method: str) -> None:
    from pathlib import Path

    from rgbw_service.recording.reader import Recording
    from rgbw_service.serve.engine import TrackingEngine, build_engine
    from rgbw_service.track.evaluate import identity_for

    golden = Path(__file__).parent / "data" / "golden_scene"
    site = Recording(golden / "recording").site
    engine = build_engine(site, method=method, model=golden / "model.json")
    assert isinstance(engine, TrackingEngine)
    assert engine.params == identity_for(method) == engine.pipeline.temporal.params
