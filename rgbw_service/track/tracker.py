"""The online tracker: a loop that only calls its roles (see :mod:`.base`).

Per frame at time t with detections Z of shape (k, 2):

1. predict every track to t (predictor);
2. associate tracks with Z (associator: gating + optimal assignment);
3. update assigned tracks (updater), count misses of the others;
4. confirm tentative tracks (initiator) and end tracks (deleter);
5. start tentative tracks at the unassigned detections (initiator);
6. cut tracklets at sensitive moments (segmenter).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.track.associator import GatedHungarianAssociator
from rgbw_service.track.base import (
    Associator,
    Deleter,
    GaussianState,
    Initiator,
    Predictor,
    Track,
    TrackStatus,
    Updater,
)
from rgbw_service.track.checks import integer, non_negative
from rgbw_service.track.deleter import CoastingDeleter
from rgbw_service.track.initiator import MOfNInitiator
from rgbw_service.track.predictor import ConstantVelocityPredictor
from rgbw_service.track.tracklets import TrackletEvents, TrackletSegmenter
from rgbw_service.track.updater import PositionUpdater

CHI2_2DOF_95 = 5.991
"""95 % quantile of χ² with 2 degrees of freedom (the error radius' coverage)."""


@dataclass(frozen=True)
class TrackState:
    """A confirmed track at one frame, as the tracker reports it.

    Attributes
    ----------
    t : UNIX ms
    track : track id
    tracklet : id of its current tracklet
    xy : position, ndarray of shape (2,), metres
    velocity : ndarray of shape (2,), m/s
    cov : position covariance, ndarray of shape (2, 2), m²
    detected : whether a detection was assigned at this frame (else the track coasts)
    confidence : a score in [0, 1] that the track follows a real, visible person: the
        exponentially weighted share of recent frames with a detection
    error_m : radius of the circle that holds the person with 95 % probability while the
        track follows one: √(χ²₂,₀.₉₅ · (λ_max(cov) + f²)), f the tracker's ``error_floor``
        (``docs/tracking.md``, "Error radius"), metres
    """

    t: int
    track: int
    tracklet: int
    xy: np.ndarray
    velocity: np.ndarray
    cov: np.ndarray
    detected: bool
    confidence: float
    error_m: float


class Tracker:
    """Online multi-person tracker on ground-plane detections.

    Parameters
    ----------
    predictor, updater, associator, initiator, deleter : the roles (defaults: constant
        velocity Kalman, position update, gated Hungarian, 3-hit confirmation, 1.5 s coasting)
    segmenter : the tracklet segmenter (default :class:`TrackletSegmenter`)
    quality_decay : weight of the past in the confidence's running mean, in [0, 1)
    error_floor : sd per axis of the position error that ``cov`` does not hold, metres (≥ 0):
        a localizer's error is correlated from frame to frame and tracks take a neighbour's
        detections, which the filter's white-noise model does not hold. Added as f² I to
        ``cov`` for ``error_m`` only: positions, ids and ``cov`` are the same for every value
    """

    def __init__(
        self,
        *,
        predictor: Predictor | None = None,
        updater: Updater | None = None,
        associator: Associator | None = None,
        initiator: Initiator | None = None,
        deleter: Deleter | None = None,
        segmenter: TrackletSegmenter | None = None,
        quality_decay: float = 0.9,
        error_floor: float = 0.0,
    ) -> None:
        if not 0.0 <= quality_decay < 1.0:
            raise InputError(f"quality_decay: expected a value in [0, 1), got {quality_decay}")
        self.predictor: Predictor = predictor or ConstantVelocityPredictor()
        self.updater: Updater = updater or PositionUpdater()
        self.associator: Associator = associator or GatedHungarianAssociator(
            self.updater, confirmed_first=True
        )
        self.initiator: Initiator = initiator or MOfNInitiator()
        self.deleter: Deleter = deleter or CoastingDeleter()
        self.segmenter = segmenter or TrackletSegmenter()
        self.quality_decay = float(quality_decay)
        self.error_floor = non_negative("error_floor", error_floor, unit=" (an sd in metres)")
        self.tracks: list[Track] = []
        self.events = TrackletEvents()
        self._t: int | None = None
        self._next_id = 0

    def continue_ids(self, other: Tracker) -> None:
        """Number this tracker's new tracks after ``other``'s, so that ids stay unique when
        this tracker replaces it (a restart after the camera's clock stepped back)."""
        self._next_id = max(self._next_id, other._next_id)

    def update(self, t: int, detections: np.ndarray) -> list[TrackState]:
        """Advance to frame time ``t`` (UNIX ms) with this frame's detections.

        Parameters
        ----------
        t : frame time, UNIX ms (an integer), not before the previous call's
        detections : ndarray of shape (k, 2), metres (k may be 0)

        Returns the confirmed tracks at ``t``; :attr:`events` holds the tracklets started and
        ended at this frame.
        """
        try:
            det = np.asarray(detections, dtype=float)
        except (TypeError, ValueError):
            raise InputError(
                "detections: expected numbers, an ndarray of shape (k, 2) in metres, got "
                f"{type(detections).__name__} {str(detections)[:40]}"
            ) from None
        if det.shape == (0,):  # [] or np.array([])
            det = det.reshape(0, 2)
        if det.ndim != 2 or det.shape[1] != 2:
            raise InputError(
                f"detections: expected a finite ndarray of shape (k, 2) in metres, got shape "
                f"{det.shape}; pass np.zeros((0, 2)) for a frame without detections"
            )
        if not np.all(np.isfinite(det)):
            bad = np.flatnonzero(~np.all(np.isfinite(det), axis=1)).tolist()
            raise InputError(
                f"detections: expected finite positions in metres, got NaN or inf in rows {bad}"
            )
        t = integer("t", t, minimum=0, unit=" (the frame time in UNIX ms)")
        if self._t is not None and t < self._t:
            raise InputError(f"t={t} is before the previous frame's t={self._t} (time order)")
        self._t = t
        predicted = _predict_all(self.predictor, [tr.state for tr in self.tracks], t)
        for tr, state in zip(self.tracks, predicted, strict=True):
            tr.state = state
        assoc = self.associator.associate(self.tracks, det)
        hit = set()
        a = self.quality_decay
        updated = _update_all(
            self.updater,
            [self.tracks[i].state for i, _ in assoc.pairs],
            det[[j for _, j in assoc.pairs]],
        )
        for (i, _), state in zip(assoc.pairs, updated, strict=True):
            tr = self.tracks[i]
            tr.state = state
            tr.hits += 1
            tr.consecutive_misses = 0
            tr.last_hit = t
            tr.quality = a * tr.quality + (1 - a)
            hit.add(i)
        for i in assoc.unassigned_tracks:
            tr = self.tracks[i]
            tr.misses += 1
            tr.consecutive_misses += 1
            tr.quality = a * tr.quality
        for tr in self.tracks:
            if not tr.confirmed and self.initiator.confirm(tr):
                tr.status = TrackStatus.CONFIRMED
        deleted = [tr.id for tr in self.tracks if self.deleter.delete(tr, t)]
        self.events = self.segmenter.step(t, self.tracks, assoc, deleted)
        gone = set(deleted)
        hit_ids = {self.tracks[i].id for i in hit}
        self.tracks = [tr for tr in self.tracks if tr.id not in gone]
        unassigned = det[list(assoc.unassigned_detections)]
        for state in self.initiator.initiate(t, unassigned):
            self.tracks.append(Track(id=self._next_id, state=state, last_hit=t, born=t))
            self._next_id += 1
        for tr in self.tracks:
            tl = self.segmenter.current(tr.id)
            tr.tracklet = -1 if tl is None else tl
        return self._report([tr for tr in self.tracks if tr.confirmed], hit_ids)

    def _report(self, tracks: list[Track], hit: set[int]) -> list[TrackState]:
        """The reported states of ``tracks`` (``hit``: ids detected at this frame)."""
        if not tracks:
            return []
        mean = np.array([tr.state.mean for tr in tracks])
        cov = np.array([tr.state.cov[:2, :2] for tr in tracks])
        # one stacked eigen-decomposition (the same bits as one by one)
        lam = np.linalg.eigvalsh(cov)[:, -1].tolist()
        floor = self.error_floor**2
        return [
            TrackState(
                t=tr.state.t,
                track=tr.id,
                tracklet=tr.tracklet,
                xy=mean[i, :2],
                velocity=mean[i, 2:],
                cov=cov[i],
                detected=tr.id in hit,
                confidence=float(tr.quality),
                error_m=float(np.sqrt(CHI2_2DOF_95 * (max(lam[i], 0.0) + floor))),
            )
            for i, tr in enumerate(tracks)
        ]


def _predict_all(predictor: Predictor, states: list[GaussianState], t: int) -> list[GaussianState]:
    """Every state predicted to ``t``: in one batch when the predictor offers ``predict_many``."""
    many = getattr(predictor, "predict_many", None)
    if many is not None:
        out: list[GaussianState] = many(states, t)
        return out
    return [predictor.predict(s, t) for s in states]


def _update_all(
    updater: Updater, states: list[GaussianState], z: np.ndarray
) -> list[GaussianState]:
    """State i updated with detection ``z[i]``: in one batch when the updater offers
    ``update_many``."""
    many = getattr(updater, "update_many", None)
    if many is not None:
        out: list[GaussianState] = many(states, z)
        return out
    return [updater.update(s, zi) for s, zi in zip(states, z, strict=True)]
