"""Devices that stop being heard are forgotten: the identity state stays bounded when phones
change their addresses (every device heard once, then never again)."""

from __future__ import annotations

import numpy as np
import pytest
from track_fakes import ANTENNAS, FPS, observation

from rgbw_service.errors import InputError
from rgbw_service.track.identity import TemporalIdentity
from rgbw_service.track.identity.base import DeviceAssignment
from rgbw_service.track.identity.temporal import TemporalParams
from rgbw_service.track.output import DeviceRelinker
from rgbw_service.track.tracker import TrackState


def _track(tid: int, xy: tuple[float, float], t: int = 0) -> TrackState:
    return TrackState(t, tid, tid, np.array(xy), np.zeros(2), np.eye(2) * 0.01, True, 1.0, 0.2)


def test_rows_of_silent_devices_are_reused() -> None:
    rng = np.random.default_rng(0)
    params = TemporalParams(active_ms=1000, forget_ms=20_000)
    model = TemporalIdentity(ANTENNAS, 5.66, params)
    tracks = [_track(0, (2.0, 2.0)), _track(1, (6.0, 6.0))]
    for k in range(int(300.5 * FPS)):  # 5 min; a new address every 2 s, heard for 1 s
        t = round(k * 1000 / FPS)
        dev = f"mac-{t // 2000}"
        obs = [observation(dev, np.array([2.0, 2.0]), rng)] if t % 2000 < 1000 else []
        model.observe(t, obs, tracks)
        model.assign(t, tracks)
    # 150 addresses were heard; about forget_ms / 2 s + the 10 s sweep interval of them are kept
    assert len(model._row) <= 20_000 // 2000 + 10_000 // 2000 + 1
    assert model._has.shape[0] <= 32 and model.first_heard("mac-0") is None
    # a reused row starts clean: the newest device is assigned on its own evidence
    assert model.assign(t, tracks)[dev].track == 0


def test_a_device_heard_again_within_the_horizon_keeps_its_state() -> None:
    rng = np.random.default_rng(1)
    model = TemporalIdentity(ANTENNAS, 5.66, TemporalParams(forget_ms=60_000))
    tracks = [_track(0, (2.0, 2.0)), _track(1, (6.0, 6.0))]
    for k in range(30):
        model.observe(k * 200, [observation("d", np.array([6.0, 6.0]), rng)], tracks)
    before = model.scores(["d"], tracks)
    model.observe(50_000, [], tracks)  # 44 s of silence: swept, but not forgotten
    assert model.first_heard("d") == 0
    assert np.array_equal(model.scores(["d"], tracks), before)


def test_forget_ms_below_active_ms_is_refused() -> None:
    with pytest.raises(InputError, match="forget_ms: expected ≥ active_ms"):
        TemporalParams(active_ms=5000, forget_ms=1000)


def test_relinker_forgets_dead_tracks_and_silent_devices() -> None:
    relink = DeviceRelinker(min_confidence=0.5, forget_ms=10_000)
    for k in range(1000):  # 100 s, a new track every frame, each with its own device
        t = k * 100
        relink.step([_track(k, (1.0, 1.0), t)], {f"d{k}": DeviceAssignment(k, 0.9)}, t=t)
    assert set(relink._public) == {999}
    # kept: the devices of the last forget_ms + the 10 s between sweeps
    assert len(relink._device_owner) <= (10_000 + 10_000) // 100 + 1
    assert "d0" not in relink._device_owner and "d999" in relink._device_owner
    # a device whose track died and who is seen on a new track still passes its id on
    late = [_track(5000, (1.0, 1.0), 100_000)]
    relink.step(late, {"d999": DeviceAssignment(5000, 0.9)}, t=100_000)
    assert relink.public(5000) == 999
