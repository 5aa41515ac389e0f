"""Device identity: assigning phones (devices) to tracks.

- :mod:`.anchor`: the paper's per-anchor-point assignment (``hungarian``) and ``greedy``;
- :mod:`.temporal`: our per-device posterior over track chains from the ring likelihoods,
  with its parameters (:mod:`.params`), the per-(device, antenna) θ filter and ring likelihood
  (:mod:`.ring_filter`) and the W-position evidence (:mod:`.position`).
"""

from rgbw_service.track.identity.anchor import AnchorAssigner, greedy_match, hungarian_match
from rgbw_service.track.identity.base import DeviceAssignment, Observation, WObservation
from rgbw_service.track.identity.temporal import TemporalIdentity

__all__ = [
    "AnchorAssigner",
    "DeviceAssignment",
    "Observation",
    "TemporalIdentity",
    "WObservation",
    "greedy_match",
    "hungarian_match",
]
