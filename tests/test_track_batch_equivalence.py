"""The batched tracker against the track-by-track one it replaced: identical output.

``ReferenceTracker`` is ``Tracker.update`` and ``Tracker._report`` as of commit 9425140, verbatim
apart from names; its roles are hidden behind :class:`_OneByOne`, so the associator too takes
its one-track-at-a-time path. Both trackers follow crowds of up to 120 walkers with misses,
false alarms, fast jumps (speed clipping), uneven and repeated frame times; every frame's
reported states, every track's mean and covariance, the associations and the tracklet events
must be identical, bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from track_fakes import Walkers, noisy_detections

from rgbw_service.track.base import GaussianState, Track, TrackStatus
from rgbw_service.track.predictor import ConstantVelocityPredictor
from rgbw_service.track.tracker import CHI2_2DOF_95, Tracker, TrackState
from rgbw_service.track.updater import PositionUpdater


class _OneByOne:
    """A role seen through its one-state methods only (no ``*_many``)."""

    def __init__(self, role: ConstantVelocityPredictor | PositionUpdater) -> None:
        self._role = role

    def predict(self, state: GaussianState, t: int) -> GaussianState:
        assert isinstance(self._role, ConstantVelocityPredictor)
        return self._role.predict(state, t)

    def update(self, predicted: GaussianState, z: np.ndarray) -> GaussianState:
        assert isinstance(self._role, PositionUpdater)
        return self._role.update(predicted, z)

    def innovation(self, predicted: GaussianState) -> tuple[np.ndarray, np.ndarray]:
        assert isinstance(self._role, PositionUpdater)
        return self._role.innovation(predicted)


class ReferenceTracker(Tracker):
    """The tracker loop before batching (commit 9425140), track by track."""

    def __init__(self) -> None:
        from rgbw_service.track.associator import GatedHungarianAssociator

        updater = _OneByOne(PositionUpdater())
        super().__init__(
            predictor=_OneByOne(ConstantVelocityPredictor()),
            updater=updater,
            associator=GatedHungarianAssociator(updater, confirmed_first=True),
        )

    def update(self, t: int, detections: np.ndarray) -> list[TrackState]:
        det = np.asarray(detections, dtype=float)
        if det.size == 0:
            det = det.reshape(0, 2)
        self._t = t
        for tr in self.tracks:
            tr.state = self.predictor.predict(tr.state, t)
        assoc = self.associator.associate(self.tracks, det)
        self.last_association = assoc
        hit = set()
        a = self.quality_decay
        for i, j in assoc.pairs:
            tr = self.tracks[i]
            tr.state = self.updater.update(tr.state, det[j])
            tr.hits += 1
            tr.consecutive_misses = 0
            tr.last_hit = t
            tr.quality = a * tr.quality + (1 - a)
            hit.add(i)
        for i in assoc.unassigned_tracks:
            tr = self.tracks[i]
            tr.misses += 1
            tr.consecutive_misses += 1
            tr.quality = a * tr.quality
        for tr in self.tracks:
            if not tr.confirmed and self.initiator.confirm(tr):
                tr.status = TrackStatus.CONFIRMED
        deleted = [tr.id for tr in self.tracks if self.deleter.delete(tr, t)]
        self.events = self.segmenter.step(t, self.tracks, assoc, deleted)
        gone = set(deleted)
        hit_ids = {self.tracks[i].id for i in hit}
        self.tracks = [tr for tr in self.tracks if tr.id not in gone]
        unassigned = det[list(assoc.unassigned_detections)]
        for state in self.initiator.initiate(t, unassigned):
            self.tracks.append(Track(id=self._next_id, state=state, last_hit=t, born=t))
            self._next_id += 1
        for tr in self.tracks:
            tl = self.segmenter.current(tr.id)
            tr.tracklet = -1 if tl is None else tl
        return [self._report_one(tr, tr.id in hit_ids) for tr in self.tracks if tr.confirmed]

    def _report_one(self, tr: Track, detected: bool) -> TrackState:
        cov = tr.state.cov[:2, :2].copy()
        lam = float(np.linalg.eigvalsh(cov)[-1])
        return TrackState(
            t=tr.state.t,
            track=tr.id,
            tracklet=tr.tracklet,
            xy=tr.state.mean[:2].copy(),
            velocity=tr.state.mean[2:].copy(),
            cov=cov,
            detected=detected,
            confidence=float(tr.quality),
            error_m=float(np.sqrt(CHI2_2DOF_95 * max(lam, 0.0))),
        )


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def _assert_same(new: list[TrackState], ref: list[TrackState]) -> None:
    assert [s.track for s in new] == [s.track for s in ref]
    for a, b in zip(new, ref, strict=True):
        assert (a.t, a.tracklet, a.detected) == (b.t, b.tracklet, b.detected)
        assert a.confidence == b.confidence and a.error_m == b.error_m
        assert _same_bits(a.xy, b.xy) and _same_bits(a.velocity, b.velocity)
        assert _same_bits(a.cov, b.cov)


def _frames(people: int, seed: int, n: int) -> list[tuple[int, np.ndarray]]:
    """Frame times (uneven, some repeated) and detections: misses, false alarms, jumps."""
    walkers = Walkers(people, seed=seed, lo=0.5, hi=14.0)
    rng = np.random.default_rng(seed + 100)
    t = 1_750_000_000_000
    out = []
    for k in range(n):
        xy = walkers.step()
        det = noisy_detections(xy, rng, sd=0.15, miss=0.1, false_alarms=2.0)
        if k % 37 == 5 and len(det):
            det[: len(det) // 3] += rng.normal(0.0, 0.7, (len(det) // 3, 2))  # jumps: clipping
        if 60 <= k < 75:
            det = det[: len(det) // 2]  # half the crowd unseen: coasting, deaths
        out.append((t, det))
        t += 0 if k % 53 == 7 else int(rng.integers(40, 110))  # a repeated time now and then
    return out


@pytest.mark.parametrize(("people", "seed"), [(5, 0), (30, 1), (120, 2)])
def test_batched_tracker_equals_track_by_track(people: int, seed: int) -> None:
    new, ref = Tracker(), ReferenceTracker()
    reported = clipped = 0
    for t, det in _frames(people, seed, 160):
        a, b = new.update(t, det), ref.update(t, det)
        _assert_same(a, b)
        assert new.events == ref.events
        assert [tr.id for tr in new.tracks] == [tr.id for tr in ref.tracks]
        for x, y in zip(new.tracks, ref.tracks, strict=True):
            assert x.state.t == y.state.t and x.quality == y.quality and x.status == y.status
            assert _same_bits(x.state.mean, y.state.mean) and _same_bits(x.state.cov, y.state.cov)
            clipped += bool(np.hypot(*x.state.mean[2:]) >= 2.5 - 1e-12)
        reported += len(a)
    assert reported > people * 50
    assert clipped > 0


def test_batched_roles_equal_one_state_roles() -> None:
    """The ``*_many`` methods on random states of mixed times, bit for bit."""
    rng = np.random.default_rng(4)
    pred, up = ConstantVelocityPredictor(), PositionUpdater()
    for n in (1, 2, 7, 64):
        states = []
        for i in range(n):
            A = rng.normal(size=(4, 4))
            mean = rng.normal(0.0, 2.0, 4)
            states.append(GaussianState(1000 * (i % 3), mean, A @ A.T + 0.1 * np.eye(4)))
        many = pred.predict_many(states, 3000)
        for s, m in zip(states, many, strict=True):
            one = pred.predict(s, 3000)
            assert _same_bits(one.mean, m.mean) and _same_bits(one.cov, m.cov) and one.t == m.t
        z = rng.normal(0.0, 2.0, (n, 2))
        for s, m, zi in zip(many, up.update_many(many, z), z, strict=True):
            one = up.update(s, zi)
            assert _same_bits(one.mean, m.mean) and _same_bits(one.cov, m.cov)
        zhat, S = up.innovation_many(many)
        for i, s in enumerate(many):
            z1, s1 = up.innovation(s)
            assert _same_bits(z1, zhat[i]) and _same_bits(s1, S[i])
    assert pred.predict_many([], 0) == [] and up.update_many([], np.zeros((0, 2))) == []
