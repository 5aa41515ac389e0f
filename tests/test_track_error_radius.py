"""The 95 % error radius with a localizer's detections (``docs/tracking.md``, "Error radius").

A localizer's error is correlated from frame to frame, so the Kalman filter does not average it
out as its white-noise model says, and its covariance alone under-covers. ``error_floor`` widens
``error_m`` only.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from track_fakes import FPS, Walkers

from rgbw_service.errors import InputError
from rgbw_service.track import Tracker
from rgbw_service.track.pipeline import LOCALIZER_TRACKING, TrackerConfig
from rgbw_service.track.tracker import TrackState


def _walk(cfg: TrackerConfig, *, frames: int = 600) -> tuple[list[TrackState], list[np.ndarray]]:
    """One walker for 40 s, detected every frame with an AR(1) error (sd 0.25 m per axis,
    lag-1 correlation 0.5 at 15 fps, as the cascade's): the reports and the truth at each."""
    walk = Walkers(1, seed=0)
    rng = np.random.default_rng(0)
    sd, rho = 0.25, 0.5
    e = rng.normal(0.0, sd, 2)
    tracker = cfg.build()
    states, truth = [], []
    for k in range(frames):
        xy = walk.step()[0]
        e = rho * e + np.sqrt(1 - rho**2) * rng.normal(0.0, sd, 2)
        for s in tracker.update(round(k * 1000 / FPS), (xy + e)[None]):
            states.append(s)
            truth.append(xy)
    return states, truth


def _coverage(states: list[TrackState], truth: list[np.ndarray]) -> float:
    return float(
        np.mean([np.linalg.norm(s.xy - p) <= s.error_m for s, p in zip(states, truth, strict=True)])
    )


def test_localizer_radius_covers_95_percent_of_correlated_errors() -> None:
    states, truth = _walk(LOCALIZER_TRACKING)
    assert len(states) > 500
    assert _coverage(states, truth) >= 0.9
    raw = _coverage(*_walk(replace(LOCALIZER_TRACKING, error_floor=0.0)))
    assert raw < 0.85  # the filter's covariance alone (the defect: 79 % here)


def test_error_floor_changes_only_the_radius() -> None:
    floor, _ = _walk(LOCALIZER_TRACKING, frames=150)
    raw, _ = _walk(replace(LOCALIZER_TRACKING, error_floor=0.0), frames=150)
    assert len(floor) == len(raw) > 100
    for a, b in zip(floor, raw, strict=True):
        assert (a.t, a.track, a.tracklet, a.detected, a.confidence) == (
            b.t, b.track, b.tracklet, b.detected, b.confidence,
        )  # fmt: skip
        assert a.xy.tobytes() == b.xy.tobytes() and a.cov.tobytes() == b.cov.tobytes()
        assert a.error_m == pytest.approx(np.sqrt(b.error_m**2 + 5.991 * 0.3**2), rel=1e-12)


@pytest.mark.parametrize("value", [-0.1, float("nan"), float("inf"), "0.3", True])
def test_error_floor_refuses_impossible_values(value: object) -> None:
    with pytest.raises(InputError, match=r"^error_floor: expected a finite value ≥ 0"):
        Tracker(error_floor=value)  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"^error_floor: "):
        TrackerConfig(error_floor=value)  # type: ignore[arg-type]
