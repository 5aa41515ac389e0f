"""The issue's edge cases with a real localizer's error profile and the parameters used for it.

Detections: 0.3 m noise, 25 % misses, one false alarm per frame on average (about the
cascade's at 12 people; the re-entry test also at its 2-person error, ``CASCADE_AT_2``);
W-only positions 1 m off; the tracker and ``temporal`` run with ``LOCALIZER_TRACKING`` /
``LOCALIZER_IDENTITY`` (the W-position term on). Four people in the 8 × 8 m site: sparse
enough for the tracker to follow them (in the dense simulated crowds it cannot, see
``docs/tracking.md``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest
from track_fakes import ANTENNAS, FPS, Walkers, noisy_detections, observation

from rgbw_service.recording.reader import TruthFrame
from rgbw_service.track.evaluate import identity_for, tracking_for
from rgbw_service.track.identity import Observation, TemporalIdentity
from rgbw_service.track.identity.base import DeviceAssignment
from rgbw_service.track.identity.temporal import TemporalParams
from rgbw_service.track.metrics import mot_scores
from rgbw_service.track.output import DeviceRelinker, person_records
from rgbw_service.track.pipeline import (
    CLEAN_IDENTITY,
    CLEAN_TRACKING,
    LOCALIZER_IDENTITY,
    LOCALIZER_TRACKING,
    RGBW_COMPLETE_IDENTITY,
    TrackerConfig,
)
from rgbw_service.track.tracker import TrackState


@pytest.mark.parametrize(
    ("detector", "tracking", "identity"),
    [
        ("noisy-truth", CLEAN_TRACKING, CLEAN_IDENTITY),
        ("noisy-truth:0.3:0.2", CLEAN_TRACKING, CLEAN_IDENTITY),
        ("cascade", LOCALIZER_TRACKING, LOCALIZER_IDENTITY),
        ("rgbw-complete", LOCALIZER_TRACKING, RGBW_COMPLETE_IDENTITY),
    ],
)
def test_parameters_follow_the_detector(
    detector: str, tracking: TrackerConfig, identity: TemporalParams
) -> None:
    assert tracking_for(detector) == tracking
    assert identity_for(detector) == identity
    assert LOCALIZER_IDENTITY.position_weight > 0 and CLEAN_IDENTITY.position_weight == 0
    # rgbw-complete differs from the cascade's parameters only in its confidence map
    assert (
        dataclasses.replace(
            LOCALIZER_IDENTITY, confidence_calibration=RGBW_COMPLETE_IDENTITY.confidence_calibration
        )
        == RGBW_COMPLETE_IDENTITY
    )
    assert (
        RGBW_COMPLETE_IDENTITY.confidence_calibration != LOCALIZER_IDENTITY.confidence_calibration
    )


CROWD_NOISE = (0.3, 0.25, 1.0)
"""(sd m, miss share, false alarms per frame): about the cascade's at 12 people."""
CASCADE_AT_2 = (0.23, 0.17, 0.23)
"""The cascade's at 2 people, measured on the tuning scenes 500–503 (detections matched to the
truth within 1 m: error sd 0.23 / 0.25 m per axis, 17.3 % misses, 0.23 false alarms per
frame; here the false alarms fall anywhere, the cascade's near people)."""


class LocalizerScene:
    """Walkers seen through a localizer-like detector; devices report at about 3.5 Hz. The
    relinker is the pipeline's for a localizer (``LOCALIZER_IDENTITY.relink_confidence``)."""

    def __init__(
        self,
        n: int,
        seed: int,
        tracking: TrackerConfig = LOCALIZER_TRACKING,
        noise: tuple[float, float, float] = CROWD_NOISE,
    ) -> None:
        self.w = Walkers(n, seed=seed)
        self.rng = np.random.default_rng(seed + 100)
        self.tracker = tracking.build()
        self.model = TemporalIdentity(ANTENNAS, 5.66, LOCALIZER_IDENTITY)
        self.relink = DeviceRelinker(min_confidence=LOCALIZER_IDENTITY.relink_confidence)
        self.noise = noise
        self.k = 0
        self.xy = self.w.xy
        self.tracks: list[TrackState] = []

    def _observation(self, dev: str, xy: np.ndarray) -> Observation:
        o = observation(dev, xy, self.rng)
        w = xy + self.rng.normal(0.0, 1.0, 2)  # the W-only position, 1 m off
        return Observation(o.device, o.rings, (float(w[0]), float(w[1])))

    def step(
        self, carried: dict[str, int], visible: Callable[[int], bool] = lambda i: True
    ) -> dict[str, DeviceAssignment]:
        self.xy = self.w.step()
        show = np.array([visible(i) for i in range(len(self.xy))], dtype=bool)
        t = round(self.k * 1000 / FPS)
        sd, miss, fa = self.noise
        det = noisy_detections(self.xy[show], self.rng, sd=sd, miss=miss, false_alarms=fa)
        self.tracks = self.tracker.update(t, det)
        self.model.on_tracklets(self.tracker.events)
        obs = [
            self._observation(dev, self.xy[i])
            for dev, i in sorted(carried.items())
            if self.rng.random() < 3.5 / FPS
        ]
        self.model.observe(t, obs, self.tracks)
        self.k += 1
        a = self.model.assign(t, self.tracks)
        self.relink.step(self.tracks, a)
        return a

    def run(
        self,
        carried: dict[str, int],
        seconds: float,
        visible: Callable[[int], bool] = lambda i: True,
    ) -> list[dict[str, DeviceAssignment]]:
        return [self.step(carried, visible) for _ in range(int(seconds * FPS))]

    def person_of(self, track: int | None) -> int | None:
        """The person within 1 m of the track (None: no track or nobody near it)."""
        for s in self.tracks:
            if s.track == track:
                d = np.linalg.norm(self.xy - s.xy, axis=1)
                return int(d.argmin()) if d.min() <= 1.0 else None
        return None


def _share_right(
    sc: LocalizerScene,
    carried: dict[str, int],
    seconds: float,
    visible: Callable[[int], bool] = lambda i: True,
) -> float:
    """Share of (device, frame) pairs whose device is on a track within 1 m of its carrier."""
    good = total = 0
    for _ in range(int(seconds * FPS)):
        a = sc.step(carried, visible)
        for d, i in carried.items():
            total += 1
            good += int(d in a and sc.person_of(a[d].track) == i)
    return good / total


def _shares(tracking: TrackerConfig) -> dict[str, float]:
    """Mean share right over seeds 11–13 (4 people, 10 s in, the next 10 s scored) with the
    clean and the localizer parameters of ``temporal``."""
    carried = {f"d{i}": i for i in range(4)}
    shares: dict[str, list[float]] = {"clean": [], "localizer": []}
    for seed in (11, 12, 13):
        for name, params in (("clean", CLEAN_IDENTITY), ("localizer", LOCALIZER_IDENTITY)):
            sc = LocalizerScene(4, seed=seed, tracking=tracking)
            sc.model = TemporalIdentity(ANTENNAS, 5.66, params)
            sc.run(carried, 10.0)
            shares[name].append(_share_right(sc, carried, 10.0))
    return {k: float(np.mean(v)) for k, v in shares.items()}


JOINT = LOCALIZER_TRACKING
"""One joint assignment: the tracks break and swap under this noise, as they do on the
cascade's detections in the dense simulated crowd."""


def test_w_position_term_helps_when_tracks_fragment() -> None:
    # measured: clean 0.58, localizer 0.67; on the cascade's tracks, tuning seeds 500–503,
    # β = 3 gives 17.3 % after 10 s against 10.8 % with β = 0, measured with confirmed-first
    # tracks
    assert not LOCALIZER_TRACKING.confirmed_first
    s = _shares(JOINT)
    assert s["localizer"] >= 0.6
    assert s["localizer"] >= s["clean"] + 0.05


def test_confirmed_first_keeps_identities_under_localizer_noise() -> None:
    # in this sparse scene confirmed-first matching keeps the tracks on their people; on the
    # cascade's detections it tracks fewer people instead, so LOCALIZER_TRACKING leaves it off
    old = _shares(JOINT)
    new = _shares(dataclasses.replace(LOCALIZER_TRACKING, confirmed_first=True))
    # measured: clean 0.58 → 0.75, localizer 0.67 → 0.75; with tracks that hold, the
    # W-position term neither helps nor hurts here
    assert new["clean"] >= old["clean"] + 0.1
    assert new["localizer"] >= old["localizer"] + 0.04
    assert new["localizer"] >= new["clean"] - 0.03


def test_isolated_first_keeps_most_of_it() -> None:
    # serving first only the confirmed tracks without a confirmed neighbour within
    # max_distance keeps most of confirmed-first's gain in this sparse scene (measured: clean
    # 0.58 → 0.70, localizer 0.67 → 0.73); an option, off in LOCALIZER_TRACKING, where on the
    # simulated crowds it changed nothing beyond noise (docs/tracking.md)
    assert not LOCALIZER_TRACKING.isolated_first
    old = _shares(JOINT)
    new = _shares(dataclasses.replace(LOCALIZER_TRACKING, isolated_first=True))
    assert new["clean"] >= old["clean"] + 0.08
    assert new["localizer"] >= old["localizer"] + 0.04


def test_localizer_device_heard_before_its_person_is_seen() -> None:
    sc = LocalizerScene(3, seed=12)
    carried = {"d0": 0, "d1": 1, "d2": 2}
    a = sc.run(carried, 3.0, visible=lambda i: i != 0)[-1]
    assert sc.model.first_heard("d0") is not None
    assert sc.person_of(a["d0"].track) != 0  # nobody tracks person 0 yet
    sc.run(carried, 10.0)
    assert _share_right(sc, {"d0": 0}, 3.0) >= 0.8


def test_localizer_person_without_w_keeps_no_device() -> None:
    sc = LocalizerScene(4, seed=13)
    carried = {"d0": 0, "d1": 1, "d2": 2}  # person 3 sends nothing
    sc.run(carried, 10.0)
    on_3 = dict.fromkeys(carried, 0)
    frames = int(3 * FPS)
    for _ in range(frames):
        a = sc.step(carried)
        for d, x in a.items():
            on_3[d] += int(sc.person_of(x.track) == 3)
    # person 3 may take a device for a frame or two when passing a carrier (measured: 9 %
    # of the device-frames), but holds none
    assert max(on_3.values()) < 0.5 * frames
    assert _share_right(sc, carried, 3.0) >= 0.6  # measured 0.76


def test_localizer_two_devices_one_person() -> None:
    sc = LocalizerScene(4, seed=14)
    carried = {"phone": 0, "watch": 0, "d1": 1, "d2": 2}
    sc.run(carried, 10.0)
    assert _share_right(sc, {"phone": 0, "watch": 0}, 3.0) >= 0.8


def test_localizer_device_that_goes_silent_is_dropped() -> None:
    sc = LocalizerScene(3, seed=15)
    sc.run({"d0": 0, "d1": 1, "d2": 2}, 6.0)
    a = sc.run({"d1": 1, "d2": 2}, 6.0)[-1]  # active_ms = 5 s
    assert set(a) == {"d1", "d2"}


def test_localizer_more_devices_than_detections() -> None:
    sc = LocalizerScene(4, seed=16)
    carried = {f"d{i}": i for i in range(4)}
    sc.run(carried, 10.0, visible=lambda i: i < 2)
    a = sc.step(carried, visible=lambda i: i < 2)
    per_track: dict[int, int] = {}
    for x in a.values():
        if x.track is not None:
            per_track[x.track] = per_track.get(x.track, 0) + 1
    assert max(per_track.values(), default=0) <= 2  # a track takes at most two devices
    assert _share_right(sc, {"d0": 0, "d1": 1}, 3.0, visible=lambda i: i < 2) >= 0.8


def _reentry(
    seed: int, noise: tuple[float, float, float], relink: float | None
) -> tuple[bool, float]:
    """Person 0 (device d0) is seen 12 s, out of view 3 s, seen 8 s again: (is d0's last public
    id after re-entering its last one before, the IDF1 of the published records over the 23 s:
    public ids against the truth people). ``relink``: another relinker threshold than the
    pipeline's."""
    sc = LocalizerScene(2, seed=seed, noise=noise)
    if relink is not None:
        sc.relink = DeviceRelinker(min_confidence=relink)
    carried = {"d0": 0, "d1": 1}
    frames = []

    def public_of_d0(visible: Callable[[int], bool]) -> int | None:
        a = sc.step(carried, visible)
        recs = person_records(sc.tracks, a, sc.relink)  # this frame's tracks
        seen = np.array([i for i in range(2) if visible(i)], dtype=int)
        devices = tuple(f"d{i}" for i in seen)
        frames.append(
            (TruthFrame(round((sc.k - 1) * 1000 / FPS), seen, sc.xy[seen], devices), recs)
        )
        return next((r.track for r in recs if r.device == "d0"), None)

    before = [public_of_d0(lambda i: True) for _ in range(int(12.0 * FPS))]
    for _ in range(int(3.0 * FPS)):
        public_of_d0(lambda i: i != 0)  # person 0 leaves the view
    after = [public_of_d0(lambda i: True) for _ in range(int(8.0 * FPS))]
    last_before = next((x for x in reversed(before) if x is not None), None)
    last_after = next((x for x in reversed(after) if x is not None), None)
    return last_before is not None and last_after == last_before, mot_scores(frames)["idf1"]


def _reentries(
    seeds: range, noise: tuple[float, float, float], relink: float | None = None
) -> tuple[int, float]:
    """:func:`_reentry` over ``seeds``: (scenes that kept the id, mean IDF1)."""
    runs = [_reentry(seed, noise, relink) for seed in seeds]
    return sum(k for k, _ in runs), float(np.mean([f for _, f in runs]))


def test_localizer_reentry_at_the_cascade_s_two_person_error() -> None:
    """With the cascade's error at 2 people the pipeline's relinker keeps the id through leaving
    and re-entering in about 40 % of the scenes (0.99, the former threshold: ~2 %) and raises
    the public ids' IDF1. Seeds 100–119: the threshold was chosen on seeds 17–46."""
    kept, idf1 = _reentries(range(100, 120), CASCADE_AT_2)
    kept_99, idf1_99 = _reentries(range(100, 120), CASCADE_AT_2, relink=0.99)
    # measured: 10 of 20 and IDF1 0.70; at 0.99, 0 of 20 and 0.54
    assert kept >= 6 and kept_99 <= 2 and idf1 >= idf1_99 + 0.08


@pytest.mark.xfail(
    strict=True,
    reason="known limitation: under localizer noise the tracks fragment every few seconds "
    "even in this sparse scene, the device is often unassigned or below the relinker's "
    "confidence when its person's new track is born, and the public id is not kept (kept in "
    "2 of these 12 scenes; noisy truth: tests/test_track_identity.py)",
)
def test_localizer_leave_and_reenter_keeps_the_public_id() -> None:
    # at the crowd's noise, in a sparse scene; relinker 0.8 (LOCALIZER_IDENTITY): kept in 2 of
    # 12 (0.99, before session 15: 0; 0.5: 2)
    kept, _ = _reentries(range(17, 29), CROWD_NOISE)
    assert kept >= 8
