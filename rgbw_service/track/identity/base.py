"""What the identity models read: a device's W observation at one frame.

:class:`WObservation` is structural, so that the radio pipeline's ``DeviceW`` (device id, the
clean antennas' rings, the ring-intersection centre of mass) is accepted as it is, and tests can
pass small stand-ins.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.radio.rings import Ring
from rgbw_service.track.tracker import TrackState


class WObservation(Protocol):
    """One device's W data at a frame."""

    @property
    def device(self) -> str: ...

    @property
    def rings(self) -> tuple[Ring, ...]:
        """Rings of the clean antennas (paper §3)."""
        ...

    @property
    def position(self) -> tuple[float, float] | None:
        """Centre of mass of the intersecting rings, metres (None: fewer than 2 rings)."""
        ...


@dataclass(frozen=True)
class Observation:
    """A plain :class:`WObservation` (tests, replay)."""

    device: str
    rings: tuple[Ring, ...]
    position: tuple[float, float] | None = None


@dataclass(frozen=True)
class DeviceAssignment:
    """A method's answer for one device at one frame: its ``track`` (None: unassigned) and the
    posterior probability of that answer (``confidence``, 1.0 for the anchor methods)."""

    track: int | None
    confidence: float


Assignments = Mapping[str, DeviceAssignment]


def track_positions(tracks: Sequence[TrackState]) -> np.ndarray:
    """The tracks' positions, ndarray of shape (len(tracks), 2), metres, after checking that
    the track ids are distinct (an answer names a track by its id) and the positions finite
    (a NaN would be written into the models' state); InputError otherwise."""
    ids = [s.track for s in tracks]
    if len(set(ids)) != len(ids):
        dup = sorted({k for k in ids if ids.count(k) > 1})
        raise InputError(f"tracks: expected distinct track ids, got ids {dup} more than once")
    xy = np.array([s.xy for s in tracks], dtype=float).reshape(len(tracks), 2)
    if not np.all(np.isfinite(xy)):
        bad = [ids[i] for i in np.flatnonzero(~np.all(np.isfinite(xy), axis=1)).tolist()]
        raise InputError(f"tracks: expected finite positions in metres, got NaN or inf on {bad}")
    return xy


def w_position(o: WObservation) -> tuple[float, float] | None:
    """``o.position``, checked finite (InputError naming the device otherwise)."""
    pos = o.position
    if pos is not None and not np.all(np.isfinite(pos)):
        raise InputError(f"device {o.device}: expected a finite position in metres, got {pos}")
    return pos
