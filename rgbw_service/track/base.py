"""Role contracts of the tracker (Stone-Soup style): state, track and the five roles.

The tracker loop (:mod:`.tracker`) only calls these roles; each is a small class with one job:

- :class:`Predictor` moves a state forward in time (motion model);
- :class:`Updater` corrects a predicted state with a detection;
- :class:`Associator` pairs tracks with detections (gating + optimal assignment) and reports
  the gate candidates that the tracklet segmenter needs;
- :class:`Initiator` starts tentative tracks from unassigned detections and confirms them;
- :class:`Deleter` decides which tracks end.

All positions are metres in the site's world frame; times are UNIX ms in the tracker's API and
seconds inside the motion model.

A predictor or updater may also offer batched methods (``predict_many(states, t)``,
``update_many(states, z)``, ``innovation_many(states)``) that give each state exactly what the
one-state method gives it; the tracker and the associator then call them once per frame
instead of once per track (a crowd of ~100 tracks costs a few stacked products, not ~100 small
ones). Roles without them are called one state at a time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class GaussianState:
    """A Gaussian over the constant-velocity state ``(x, y, vx, vy)``.

    Attributes
    ----------
    t : UNIX ms the state refers to
    mean : ndarray of shape (4,), metres and metres/second
    cov : ndarray of shape (4, 4)
    """

    t: int
    mean: np.ndarray
    cov: np.ndarray

    @property
    def xy(self) -> np.ndarray:
        """Position, ndarray of shape (2,)."""
        return self.mean[:2]


class TrackStatus(Enum):
    TENTATIVE = "tentative"
    CONFIRMED = "confirmed"


@dataclass
class Track:
    """A track as the tracker keeps it. Only the tracker writes to it.

    Attributes
    ----------
    id : unique id, increasing in order of birth
    state : the current (predicted or updated) state
    status : tentative until the initiator confirms it
    hits, misses : number of frames with / without an assigned detection
    consecutive_misses : misses since the last hit
    last_hit : UNIX ms of the last assigned detection
    born : UNIX ms of the first detection
    tracklet : id of the tracklet the track is in now (see :mod:`.tracklets`)
    """

    id: int
    state: GaussianState
    status: TrackStatus = TrackStatus.TENTATIVE
    hits: int = 1
    misses: int = 0
    consecutive_misses: int = 0
    last_hit: int = 0
    born: int = 0
    tracklet: int = -1
    quality: float = field(default=0.5)

    @property
    def confirmed(self) -> bool:
        return self.status is TrackStatus.CONFIRMED


@dataclass(frozen=True)
class Association:
    """The result of associating tracks with one frame's detections.

    Attributes
    ----------
    pairs : (track index, detection index) of the assignment
    unassigned_tracks : track indices with no detection
    unassigned_detections : detection indices with no track
    gated : bool ndarray of shape (n_tracks, n_detections), detection j inside track i's gate
    """

    pairs: tuple[tuple[int, int], ...]
    unassigned_tracks: tuple[int, ...]
    unassigned_detections: tuple[int, ...]
    gated: np.ndarray


class Predictor(Protocol):
    def predict(self, state: GaussianState, t: int) -> GaussianState:
        """The state moved to time ``t`` (UNIX ms, ≥ ``state.t``)."""
        ...


class Updater(Protocol):
    def update(self, predicted: GaussianState, z: np.ndarray) -> GaussianState:
        """The posterior given detection ``z`` of shape (2,)."""
        ...

    def innovation(self, predicted: GaussianState) -> tuple[np.ndarray, np.ndarray]:
        """Predicted measurement, shape (2,), and its covariance S, shape (2, 2)."""
        ...


class Associator(Protocol):
    def associate(self, tracks: list[Track], detections: np.ndarray) -> Association:
        """Assign detections of shape (k, 2) to tracks (already predicted to this frame)."""
        ...


class Initiator(Protocol):
    def initiate(self, t: int, detections: np.ndarray) -> list[GaussianState]:
        """Initial states of new tracks from unassigned detections of shape (k, 2)."""
        ...

    def confirm(self, track: Track) -> bool:
        """Whether a tentative track has become confirmed."""
        ...


class Deleter(Protocol):
    def delete(self, track: Track, t: int) -> bool:
        """Whether ``track`` ends at time ``t`` (UNIX ms)."""
        ...
