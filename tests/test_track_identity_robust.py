"""Identity with a real localizer's errors: gated rebirth links and the W-position evidence."""

from __future__ import annotations

import numpy as np
import pytest
from track_fakes import ANTENNAS, FPS

from rgbw_service.track import Tracker
from rgbw_service.track.identity import Observation, TemporalIdentity
from rgbw_service.track.identity.temporal import TemporalParams
from rgbw_service.track.tracker import TrackState
from rgbw_service.track.tracklets import TrackletSegmenter


def _t(k: int) -> int:
    return round(k * 1000 / FPS)


def _rebirth_links(new_xy: list[float], segmenter: TrackletSegmenter) -> list[str]:
    """A track at (2, 2) dies; a track appears at ``new_xy``: the kinds of its links."""
    tr = Tracker(segmenter=segmenter)
    k = 0
    for _ in range(20):
        tr.update(_t(k), np.array([[2.0, 2.0]]))
        k += 1
    for _ in range(25):  # lost just beyond the 1.5 s coasting time
        tr.update(_t(k), np.zeros((0, 2)))
        k += 1
    started = []
    for _ in range(5):
        tr.update(_t(k), np.array([new_xy]))
        started += list(tr.events.started)
        k += 1
    assert started
    return [link.kind for link in started[0].links]


def test_rebirth_links_only_reachable_tracklets() -> None:
    # 1.7 s after the last detection the reach is 1 m + 2 m/s · 1.7 s ≈ 4.4 m
    assert _rebirth_links([3.0, 2.5], TrackletSegmenter()) == ["rebirth"]
    assert _rebirth_links([7.5, 7.5], TrackletSegmenter()) == []
    ungated = TrackletSegmenter(rebirth_speed=float("inf"))
    assert _rebirth_links([7.5, 7.5], ungated) == ["rebirth"]


def _track(tid: int, xy: tuple[float, float]) -> TrackState:
    return TrackState(0, tid, tid, np.array(xy), np.zeros(2), np.eye(2) * 0.01, True, 1.0, 0.2)


def test_position_evidence_assigns_a_device_without_chain_evidence() -> None:
    tracks = [_track(0, (2.0, 2.0)), _track(1, (6.0, 6.0))]
    obs = [Observation("d", (), (5.6, 6.2))]  # no rings: no chain evidence at all
    plain = TemporalIdentity(ANTENNAS, 5.66)
    plain.observe(0, obs, tracks)
    assert plain.scores(["d"], tracks).tolist() == [[0.0, 0.0]]
    near = TemporalIdentity(ANTENNAS, 5.66, TemporalParams(position_weight=1.0))
    near.observe(0, obs, tracks)
    a = near.assign(0, tracks)
    assert a["d"].track == 1
    post = near.posterior("d", tracks)
    assert post[1] > post[0]
    assert abs(sum(post.values()) - 1.0) < 1e-12
    # a W position older than position_ms no longer counts
    stale = near.assign(5000, tracks)
    assert stale == {} or stale["d"].confidence < a["d"].confidence


def test_position_evidence_matches_the_formula_per_device() -> None:
    """β [log N(t_j; w_i, σ²) − log mean_j′ N(t_j′; w_i, σ²)] per device; 0 for a stale wᵢ."""
    p = TemporalParams(position_weight=3.0, position_sd=1.0, position_ms=1500)
    tracks = [_track(j, (1.0 + 2.0 * j, 2.0 + j)) for j in range(4)]
    model = TemporalIdentity(ANTENNAS, 5.66, p)
    model.observe(0, [Observation("old", (), (3.0, 3.0))], tracks)
    w = {"a": (1.2, 2.1), "b": (6.5, 5.0)}
    model.observe(2000, [Observation(d, (), xy) for d, xy in w.items()], tracks)
    M = model.scores(["a", "old", "b"], tracks)
    assert M.tolist() == [[0.0] * 4] * 3  # no rings: the chain scores stay 0
    post = {d: model.posterior(d, tracks) for d in ("a", "old", "b")}
    txy = np.array([tr.xy for tr in tracks])
    for d, xy in w.items():
        ll = -0.5 * np.sum((txy - np.array(xy)) ** 2, axis=1)
        ev = 3.0 * (ll - np.log(np.mean(np.exp(ll))))
        logits = np.append(ev + np.log(0.9 / 4), np.log(0.1))
        want = np.exp(logits - np.log(np.sum(np.exp(logits))))
        got = [post[d][j] for j in range(4)] + [post[d][None]]
        np.testing.assert_allclose(got, want, rtol=1e-12)
    assert post["old"][None] == pytest.approx(0.1 / (0.9 + 0.1))  # 1.5 s stale: no evidence


@pytest.mark.parametrize(("min_score", "second"), [(0.0, None), (-2.0, 1)])
def test_min_score_decides_when_a_below_average_track_beats_no_answer(
    min_score: float, second: int | None
) -> None:
    """Two devices near track 0, one free track 3 m away. Position evidence (β = 3, σ_w = 1 m):
    d1 at track 0: M = (2.05, −11.4); d2 1.3 m from track 0 and 1.7 m from track 1:
    M = (0.77, −1.03). Σ M of the answers: d2 on track 1, 2.05 − 1.03 = 1.02; d2 sharing track 0,
    2.05 + 0.77 − c₂ (3) = −0.18; d2 unassigned, 2.05 + m₀. So m₀ = 0 leaves d2 without an
    answer, and ``LOCALIZER_IDENTITY``'s m₀ = −2 puts it on the below-average track."""
    p = TemporalParams(position_weight=3.0, position_sd=1.0, min_score=min_score)
    tracks = [_track(0, (2.0, 2.0)), _track(1, (5.0, 2.0))]
    model = TemporalIdentity(ANTENNAS, 5.66, p)
    model.observe(0, [Observation("d1", (), (2.0, 2.0)), Observation("d2", (), (3.3, 2.0))], tracks)
    M = model.scores(["d1", "d2"], tracks) + model._position_evidence(0, ["d1", "d2"], tracks)
    np.testing.assert_allclose(M, [[2.047, -11.45], [0.767, -1.033]], atol=0.01)
    a = model.assign(0, tracks)
    assert a["d1"].track == 0
    assert a["d2"].track == second
