"""Device assignment: the anchor methods and the temporal model, with the issue's edge cases."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from track_fakes import ANTENNAS, FPS, Walkers, noisy_detections, observation

from rgbw_service.errors import InputError
from rgbw_service.track import Tracker, TrackState
from rgbw_service.track.identity import (
    AnchorAssigner,
    Observation,
    TemporalIdentity,
    greedy_match,
    hungarian_match,
)
from rgbw_service.track.identity.temporal import TemporalParams
from rgbw_service.track.output import DeviceRelinker, person_records

CostRows = list[list[float]]


def test_hungarian_beats_greedy_where_greedy_is_myopic() -> None:
    cost = np.array([[1.0, 2.0], [1.1, 10.0]])
    assert greedy_match(cost) == [0, 1]  # total 11
    assert hungarian_match(cost) == [1, 0]  # total 3.1


@pytest.mark.parametrize("match", [greedy_match, hungarian_match])
@pytest.mark.parametrize(
    ("cost", "expected"),
    [
        ([[1.0, 5.0, 9.0]], [0]),  # more tracks than devices
        ([[1.0], [0.5], [3.0]], [None, 0, None]),  # more devices than tracks
    ],
)
def test_matchings_are_exclusive_and_rectangular(
    match: Callable[[np.ndarray], list[int | None]], cost: CostRows, expected: list[int | None]
) -> None:
    assert match(np.array(cost)) == expected


def test_anchor_assigner_skips_devices_without_position() -> None:
    s = TrackState(0, 7, 0, np.array([1.0, 1.0]), np.zeros(2), np.eye(2), True, 1.0, 0.1)
    obs = [Observation("a", (), None), Observation("b", (), (1.2, 1.0))]
    out = AnchorAssigner("hungarian").assign(obs, [s])
    assert out["a"].track is None and out["b"].track == 7
    with pytest.raises(InputError):
        AnchorAssigner("best")  # type: ignore[arg-type]


class Scene:
    """Walkers, a tracker and the temporal model; devices report at about 3.5 Hz."""

    def __init__(self, n: int, seed: int = 0, params: TemporalParams | None = None) -> None:
        self.w = Walkers(n, seed=seed)
        self.rng = np.random.default_rng(seed + 100)
        self.tracker = Tracker()
        self.model = TemporalIdentity(ANTENNAS, 5.66, params)
        self.k = 0
        self.tracks: list[TrackState] = []

    def step(self, carried: dict[str, int], visible: Callable[[int], bool] = lambda i: True):
        xy = self.w.step()
        show = np.array([visible(i) for i in range(len(xy))], dtype=bool)
        t = round(self.k * 1000 / FPS)
        self.tracks = self.tracker.update(t, noisy_detections(xy[show], self.rng, false_alarms=0))
        self.model.on_tracklets(self.tracker.events)
        obs = [
            observation(dev, xy[i], self.rng)
            for dev, i in sorted(carried.items())
            if self.rng.random() < 3.5 / FPS
        ]
        self.model.observe(t, obs, self.tracks)
        self.k += 1
        return t, xy, self.model.assign(t, self.tracks)

    def person_of(self, track: int | None, xy: np.ndarray) -> int | None:
        for s in self.tracks:
            if s.track == track:
                return int(np.linalg.norm(xy - s.xy, axis=1).argmin())
        return None


def _run(scene: Scene, carried: dict[str, int], seconds: float, **kw: object):
    out = None
    for _ in range(int(seconds * FPS)):
        out = scene.step(carried, **kw)  # type: ignore[arg-type]
    assert out is not None
    return out


def test_temporal_assigns_a_crowd_after_ten_seconds() -> None:
    sc = Scene(8, seed=1)
    carried = {f"d{i}": i for i in range(8)}
    _, xy, a = _run(sc, carried, 12.0)
    good = sum(sc.person_of(a[d].track, xy) == i for d, i in carried.items() if d in a)
    assert good >= 7


def test_device_heard_before_its_person_is_seen() -> None:
    sc = Scene(3, seed=2)
    carried = {"d0": 0, "d1": 1, "d2": 2}
    _, _, a = _run(sc, carried, 2.0, visible=lambda i: i != 0)
    assert sc.model.first_heard("d0") is not None
    assert a["d0"].track is None or a["d0"].confidence < 0.9
    _, xy, a = _run(sc, carried, 10.0)
    assert sc.person_of(a["d0"].track, xy) == 0


def test_person_without_w_keeps_no_device() -> None:
    sc = Scene(4, seed=3)
    carried = {"d0": 0, "d1": 1, "d2": 2}  # person 3 sends nothing
    _, xy, a = _run(sc, carried, 12.0)
    assigned_people = {sc.person_of(x.track, xy) for x in a.values()}
    assert 3 not in assigned_people
    assert all(sc.person_of(a[d].track, xy) == i for d, i in carried.items())


def test_two_devices_carried_by_one_person() -> None:
    sc = Scene(4, seed=4)
    carried = {"phone": 0, "watch": 0, "d1": 1, "d2": 2}
    _, xy, a = _run(sc, carried, 12.0)
    assert sc.person_of(a["phone"].track, xy) == 0
    assert sc.person_of(a["watch"].track, xy) == 0
    assert a["phone"].track == a["watch"].track


def test_device_that_goes_silent_is_dropped() -> None:
    p = TemporalParams(active_ms=3000)
    sc = Scene(3, seed=5, params=p)
    _run(sc, {"d0": 0, "d1": 1, "d2": 2}, 6.0)
    _, _, a = _run(sc, {"d1": 1, "d2": 2}, 4.0)
    assert "d0" not in a
    assert set(a) == {"d1", "d2"}


def test_more_devices_than_detections() -> None:
    sc = Scene(4, seed=6)
    carried = {f"d{i}": i for i in range(4)}
    _, xy, a = _run(sc, carried, 12.0, visible=lambda i: i < 2)
    assert len(sc.tracks) == 2
    for d, i in carried.items():
        if i < 2:
            assert sc.person_of(a[d].track, xy) == i
    assigned = [x.track for x in a.values() if x.track is not None]
    assert len(assigned) <= 3  # at most one extra device shares a track (second slot)


def test_person_leaving_and_reentering_is_relinked_by_device() -> None:
    sc = Scene(2, seed=7)
    carried = {"d0": 0, "d1": 1}
    relink = DeviceRelinker(min_confidence=0.5)

    def frame(visible: Callable[[int], bool]) -> list[int]:
        _, _, a = sc.step(carried, visible)
        relink.step(sc.tracks, a)
        return [r.track for r in person_records(sc.tracks, a, relink) if r.device == "d0"]

    ids: list[int] = []
    for _ in range(int(12 * FPS)):
        ids += frame(lambda i: True)
    before = ids[-1]
    for _ in range(int(3 * FPS)):
        frame(lambda i: i != 0)  # person 0 leaves the view
    after: list[int] = []
    for _ in range(int(8 * FPS)):
        after += frame(lambda i: True)
    assert after and after[-1] == before


def test_posterior_is_a_distribution() -> None:
    sc = Scene(3, seed=8)
    _run(sc, {"d0": 0}, 5.0)
    post = sc.model.posterior("d0", sc.tracks)
    assert None in post
    assert sum(post.values()) == pytest.approx(1.0)


def test_bad_params() -> None:
    with pytest.raises(InputError, match="outlier"):
        TemporalParams(outlier=1.5)
