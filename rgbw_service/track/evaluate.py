"""Scoring the identity methods on a recording (``rgbw eval --task identity``, experiments).

Detections come from a registered localization method (``--detector``, default ``cascade``).
``noisy-truth`` is *not* a localizer: it perturbs the recording's truth (Gaussian noise, misses)
and exists to isolate tracking and identity from localization errors; results obtained with it
are labelled as such.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.evaluation.identity import AnchorAssignment, assignment_accuracy
from rgbw_service.recording.reader import Recording, TruthFrame
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.track.identity.temporal import TemporalParams
from rgbw_service.track.pipeline import (
    IdentityPipeline,
    IdentityRun,
    Method,
    recording_frames,
    run_identity,
)

NOISY_TRUTH = "noisy-truth"
AFTER_MS = 10_000
CURVE_EDGES_S = (0.0, 2.0, 5.0, 10.0, 20.0, 40.0, float("inf"))
"""Bins of the time since a device was first heard, s (the accuracy-vs-time curve)."""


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


def run_recording(
    recording: Recording,
    *,
    model: Path,
    detector: str = "cascade",
    methods: Sequence[Method] = ("greedy", "hungarian", "temporal"),
    params: TemporalParams | None = None,
    seed: int = 0,
) -> IdentityRun:
    """Run the identity methods on a recording with the given detector and radio model."""
    from rgbw_service.radio.model import load_model
    from rgbw_service.radio.pipeline import WPipeline

    site = recording.site
    if not recording.has_truth:
        raise InputError(f"{recording.directory}: the identity task needs truth.csv")
    radio = load_model(model, site)
    if detector == NOISY_TRUTH:
        detect: Any = NoisyTruthDetector(seed=seed)
    else:
        from rgbw_service.methods import registry

        loc = registry.build(detector, site, model)

        def detect(frame: FrameBundle, truth: TruthFrame) -> np.ndarray:
            return np.asarray(loc.localize(frame), dtype=float).reshape(-1, 2)

    pipe = IdentityPipeline(site, WPipeline(site, radio), methods=methods, params=params)
    return run_identity(recording_frames(recording), detect, pipe)


def accuracy_curve(
    anchors: Sequence[AnchorAssignment], run: IdentityRun
) -> list[tuple[float, float, float, int]]:
    """Accuracy by time since first heard: rows (lo s, hi s, accuracy, pairs)."""
    rows = []
    for lo, hi in pairwise(CURVE_EDGES_S):
        good = total = 0
        for a in anchors:
            for dev in a.devices:
                if dev not in run.carrier or dev not in run.first_heard:
                    continue
                age = (a.t - run.first_heard[dev]) / 1000.0
                if lo <= age < hi:
                    total += 1
                    good += int(a.assigned.get(dev) == run.carrier[dev])
        rows.append((lo, hi, good / total if total else float("nan"), total))
    return rows


def identity_summary(run: IdentityRun, method: str) -> dict[str, Any]:
    """What ``rgbw eval --task identity --json`` prints for one method."""
    anchors = run.anchors[method]
    acc, pairs = assignment_accuracy(anchors, run.carrier)
    acc10, _ = assignment_accuracy(
        anchors, run.carrier, first_heard=run.first_heard, after_ms=AFTER_MS
    )
    return {
        "method": method,
        "devices": len(run.first_heard),
        "anchors": pairs,
        "accuracy": acc,
        "accuracy_after_10s": acc10,
    }
