"""Engines: what the compute thread runs on each synchronised frame.

- :class:`LocalizerEngine` — localization only: people without tracks or devices.
- The tracking engine (localizer → tracker → identity) is in :mod:`rgbw_service.track`'s
  online pipeline and plugs in through the same :class:`~rgbw_service.serve.service.Engine`
  protocol.
"""

from __future__ import annotations

import numpy as np

from rgbw_service.methods.base import Localizer
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire.codec import PersonOut


class LocalizerEngine:
    """People straight from a localizer's detections.

    Parameters
    ----------
    localizer : any registered localization method
    error_m : the error radius reported for every detection, metres (the evaluation's
        true-positive distance is a sensible value)
    confidence : the confidence reported for every detection
    """

    def __init__(self, localizer: Localizer, *, error_m: float = 1.0, confidence: float = 0.5):
        self.localizer = localizer
        self.error_m = error_m
        self.confidence = confidence

    def process(self, frame: FrameBundle) -> list[PersonOut]:
        det = np.asarray(self.localizer.localize(frame), dtype=float).reshape(-1, 2)
        return [
            PersonOut(x=float(x), y=float(y), confidence=self.confidence, error_m=self.error_m)
            for x, y in det
        ]
