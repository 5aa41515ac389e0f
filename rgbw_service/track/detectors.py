"""The detectors of the identity evaluation: the noisy-truth detector and ``--detector`` names.

``--detector`` names a registered localization method (default ``cascade``) or ``noisy-truth``,
which is *not* a localizer: it perturbs the recording's truth (Gaussian noise, misses) and
exists to isolate tracking and identity from localization errors; results obtained with it are
labelled as such. The tracker and ``temporal`` parameters follow the detector's error profile.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.recording.reader import TruthFrame
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.track.identity.params import TemporalParams
from rgbw_service.track.pipeline import (
    CLEAN_IDENTITY,
    CLEAN_TRACKING,
    LOCALIZER_IDENTITY,
    LOCALIZER_TRACKING,
    RGBW_COMPLETE_IDENTITY,
    TrackerConfig,
)

NOISY_TRUTH = "noisy-truth"


@dataclass
class NoisyTruthDetector:
    """Truth positions with N(0, sd²) noise per axis and a miss probability (not a localizer)."""

    sd: float = 0.1
    miss: float = 0.05
    seed: int = 0

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def __call__(self, frame: FrameBundle, truth: TruthFrame) -> np.ndarray:
        keep = self._rng.random(len(truth.xy)) >= self.miss
        xy = truth.xy[keep]
        return np.asarray(xy + self._rng.normal(0.0, self.sd, xy.shape))


def is_noisy_truth(detector: str) -> bool:
    return detector == NOISY_TRUTH or detector.startswith(NOISY_TRUTH + ":")


def noisy_truth(detector: str, *, seed: int = 0) -> NoisyTruthDetector:
    """``noisy-truth`` (sd 0.1 m, 5 % misses) or ``noisy-truth:SD:MISS`` (metres, share)."""
    parts = detector.split(":")[1:]
    try:
        values = [float(x) for x in parts]
    except ValueError:
        values = []
    if len(parts) not in (0, 2) or len(values) != len(parts):
        raise InputError(
            f"--detector: expected {NOISY_TRUTH} or {NOISY_TRUTH}:SD:MISS, got {detector!r}"
        )
    if not values:
        return NoisyTruthDetector(seed=seed)
    sd, miss = values
    problems = []  # one line per bad value
    if not (np.isfinite(sd) and sd >= 0):
        problems.append(
            f"--detector {detector}: SD: expected a finite noise sd ≥ 0 in metres, got {parts[0]}"
        )
    if not 0 <= miss <= 1:  # also refuses NaN
        problems.append(
            f"--detector {detector}: MISS: expected a miss share in [0, 1], got {parts[1]}"
        )
    if problems:
        raise InputError("\n".join(problems))
    return NoisyTruthDetector(sd=sd, miss=miss, seed=seed)


def check_detector(detector: str) -> None:
    """Refuse a bad ``--detector`` before any work: an unknown method, or noisy truth with a
    bad SD or MISS (InputError naming the flag)."""
    from rgbw_service.methods import registry

    if is_noisy_truth(detector):
        noisy_truth(detector)
    elif detector not in registry.available():
        if registry.failed_plugins():  # its error names the plugin that may have provided it
            registry.get(detector, flag="--detector")
        known = ", ".join(registry.available())
        raise InputError(
            f"--detector: unknown method {detector!r} (known: {known}, {NOISY_TRUTH}[:SD:MISS])"
        )


def tracking_for(detector: str) -> TrackerConfig:
    """The tracker parameters for a detector's error profile."""
    return CLEAN_TRACKING if is_noisy_truth(detector) else LOCALIZER_TRACKING


def identity_for(detector: str) -> TemporalParams:
    """The ``temporal`` parameters for a detector's error profile (rgbw-complete has its own
    confidence map, ``RGBW_COMPLETE_IDENTITY``)."""
    if is_noisy_truth(detector):
        return CLEAN_IDENTITY
    return RGBW_COMPLETE_IDENTITY if detector == "rgbw-complete" else LOCALIZER_IDENTITY
