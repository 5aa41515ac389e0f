"""Re-identification by device (``DeviceRelinker``): which track takes a device's public id."""

from __future__ import annotations

import numpy as np

from rgbw_service.track.identity.base import DeviceAssignment
from rgbw_service.track.output import DeviceRelinker, person_records
from rgbw_service.track.tracker import TrackState


def _track(tid: int, t: int, *, detected: bool = True) -> TrackState:
    xy = np.array([float(tid), 0.0])
    return TrackState(t, tid, tid, xy, np.zeros(2), np.eye(2) * 0.01, detected, 1.0, 0.2)


def _on(track: int) -> dict[str, DeviceAssignment]:
    return {"d": DeviceAssignment(track, 0.9)}


def _publics(relink: DeviceRelinker, tracks: list[TrackState]) -> dict[int, int]:
    return {s.track: relink.public(s.track) for s in tracks}


def test_a_new_track_takes_the_id_from_the_coasting_track_the_device_left() -> None:
    relink = DeviceRelinker(min_confidence=0.5)
    relink.step([_track(5, 0)], _on(5))
    # the person goes on under track 9 while track 5 still coasts
    tracks = [_track(5, 100, detected=False), _track(9, 100)]
    relink.step(tracks, _on(9))
    assert _publics(relink, tracks) == {5: 9, 9: 5}
    recs = person_records(tracks, _on(9), relink)
    assert [(r.track, r.device) for r in recs] == [(9, None), (5, "d")]
    # the coasting track ends; the person keeps id 5
    relink.step([_track(9, 200)], _on(9))
    assert relink.public(9) == 5


def test_a_new_track_does_not_take_the_id_of_a_detected_track() -> None:
    relink = DeviceRelinker(min_confidence=0.5)
    relink.step([_track(5, 0)], _on(5))
    tracks = [_track(5, 100), _track(9, 100)]  # both detected: two people
    relink.step(tracks, _on(9))
    assert _publics(relink, tracks) == {5: 5, 9: 9}


def test_an_unsure_device_does_not_move_the_id() -> None:
    relink = DeviceRelinker(min_confidence=0.95)
    relink.step([_track(5, 0)], {"d": DeviceAssignment(5, 0.99)})
    tracks = [_track(5, 100, detected=False), _track(9, 100)]
    relink.step(tracks, {"d": DeviceAssignment(9, 0.9)})
    assert _publics(relink, tracks) == {5: 5, 9: 9}


def test_a_track_takes_an_id_once() -> None:
    relink = DeviceRelinker(min_confidence=0.5)
    relink.step([_track(5, 0)], _on(5))
    relink.step([_track(5, 100, detected=False), _track(9, 100)], _on(9))
    # the device flickers back to the coasting track, then to the new one: no id moves again
    for k, on in enumerate((5, 9, 5, 9)):
        tracks = [_track(5, 200 + 100 * k, detected=False), _track(9, 200 + 100 * k)]
        relink.step(tracks, _on(on))
        assert _publics(relink, tracks) == {5: 9, 9: 5}


def test_public_ids_stay_unique() -> None:
    rng = np.random.default_rng(3)
    relink = DeviceRelinker(min_confidence=0.5)
    alive: list[int] = []
    next_id = 0
    for k in range(2000):
        if rng.random() < 0.2 or not alive:
            alive.append(next_id)
            next_id += 1
        if len(alive) > 1 and rng.random() < 0.15:
            alive.pop(int(rng.integers(len(alive))))
        tracks = [_track(tid, 100 * k, detected=bool(rng.random() < 0.7)) for tid in alive]
        assigned = {
            f"d{i}": DeviceAssignment(int(rng.choice(alive)), float(rng.random())) for i in range(4)
        }
        relink.step(tracks, assigned)
        ids = [relink.public(tid) for tid in alive]
        assert len(set(ids)) == len(ids)
