"""Per-frame person records: position, track id, device, confidence and error radius.

:class:`DeviceRelinker` is the re-identification by device: when a track is born and a device
whose previous track died, or only coasts, is assigned to it, the new track takes the old
track's public id, so a person keeps one id across an occlusion or a walk out of view.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rgbw_service.track.checks import integer, probability
from rgbw_service.track.identity.base import DeviceAssignment
from rgbw_service.track.tracker import TrackState


@dataclass(frozen=True)
class PersonRecord:
    """One person at one frame.

    Attributes
    ----------
    t : UNIX ms
    x, y : position, metres
    track : public track id (stable across re-identification by device)
    device : the assigned device with the highest confidence, or None
    devices : every device assigned to this person (a person may carry two), most probable first
    device_confidences : the posterior probability of each of ``devices``
    confidence : track confidence in [0, 1] (share of recent frames with a detection)
    device_confidence : posterior probability of ``device`` (0 without a device)
    error_m : 95 % position error radius, metres
    """

    t: int
    x: float
    y: float
    track: int
    device: str | None
    devices: tuple[str, ...]
    confidence: float
    device_confidence: float
    error_m: float
    device_confidences: tuple[float, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        return {
            "t": self.t,
            "x": round(self.x, 3),
            "y": round(self.y, 3),
            "track": self.track,
            "device": self.device,
            "devices": list(self.devices),
            "confidence": round(self.confidence, 3),
            "device_confidence": round(self.device_confidence, 3),
            "error_m": round(self.error_m, 3),
        }


class DeviceRelinker:
    """Maps tracker track ids to public ids, re-linking tracks through their devices.

    Parameters
    ----------
    min_confidence : a device re-links a new track only with at least this posterior
    forget_ms : a device not confidently assigned for this long no longer re-links, and is
        forgotten (the state stays bounded when phones change their addresses), ms

    A track takes a public id once, the first time a device is confidently assigned to it:
    the device's previous public id when no live track holds it, or when the track holding
    it is coasting (not detected at this frame: the person's old track, which the tracker has
    not deleted yet, while the person goes on under a new one). The coasting track then goes
    on under the new track's tracker id. Otherwise the track keeps its own tracker id. Only
    the live tracks' ids are kept (tracker ids are never reused, so public ids stay unique).
    """

    def __init__(self, *, min_confidence: float = 0.8, forget_ms: int = 600_000) -> None:
        self.min_confidence = probability("min_confidence", min_confidence)
        self.forget_ms = integer("forget_ms", forget_ms, minimum=0, unit=" (ms)")
        self._public: dict[int, int] = {}  # live tracker id → public id
        self._device_owner: dict[str, int] = {}  # device → public id it was last seen with
        self._device_t: dict[str, int] = {}  # device → when it was last confidently assigned
        self._swept = 0

    def public(self, track: int) -> int:
        return self._public.get(track, track)

    def step(
        self,
        tracks: Sequence[TrackState],
        assigned: Mapping[str, DeviceAssignment],
        *,
        t: int | None = None,
    ) -> None:
        """Re-link the frame's tracks; ``t`` (UNIX ms, default: the tracks' time) ages the
        devices."""
        alive = {s.track for s in tracks}
        if not alive.issuperset(self._public):
            self._public = {k: v for k, v in self._public.items() if k in alive}
        now = t if t is not None else max((s.t for s in tracks), default=None)
        holder = {self._public[tid]: tid for tid in alive if tid in self._public}
        detected = {s.track for s in tracks if s.detected}
        for dev, a in sorted(assigned.items()):
            if a.track is None or a.confidence < self.min_confidence:
                continue
            owner = self._device_owner.get(dev)
            if a.track not in self._public:
                old = holder.get(owner) if owner is not None else None
                if owner is not None and (old is None or old not in detected):
                    # the device's person is on this new track: it takes the id; a coasting
                    # track that still holds it (the person's old track, not yet deleted)
                    # goes on under the new track's tracker id, which nobody holds
                    if old is not None:
                        self._public[old] = a.track
                        holder[a.track] = old
                    self._public[a.track] = owner
                else:
                    self._public[a.track] = a.track
                holder[self._public[a.track]] = a.track
            self._device_owner[dev] = self.public(a.track)
            if now is not None:
                self._device_t[dev] = now
        if now is not None and now - self._swept >= 10_000:
            self._swept = now
            for dev in [d for d, seen in self._device_t.items() if now - seen > self.forget_ms]:
                del self._device_t[dev]
                self._device_owner.pop(dev, None)


def person_records(
    tracks: Sequence[TrackState],
    assigned: Mapping[str, DeviceAssignment],
    relinker: DeviceRelinker | None = None,
) -> list[PersonRecord]:
    """The records of one frame from the tracks and a device assignment."""
    by_track: dict[int, list[tuple[float, str]]] = {}
    for dev, a in assigned.items():
        if a.track is not None:
            by_track.setdefault(a.track, []).append((a.confidence, dev))
    out = []
    for s in tracks:
        devs = sorted(by_track.get(s.track, []), key=lambda cd: (-cd[0], cd[1]))
        out.append(
            PersonRecord(
                t=s.t,
                x=float(s.xy[0]),
                y=float(s.xy[1]),
                track=relinker.public(s.track) if relinker is not None else s.track,
                device=devs[0][1] if devs else None,
                devices=tuple(d for _, d in devs),
                confidence=s.confidence,
                device_confidence=devs[0][0] if devs else 0.0,
                error_m=s.error_m,
                device_confidences=tuple(c for c, _ in devs),
            )
        )
    return out
