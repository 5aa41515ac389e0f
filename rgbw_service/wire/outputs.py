"""The output payloads of ``rgbw-serve`` (docs/protocol.md, "Outputs"): occupancy and identity
maps and the people in them, and the devices' W-only positions (radio). Re-exported by
:mod:`.codec`, the module that owns the wire payloads; decoders raise :class:`PayloadError`
naming the field."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from rgbw_service.errors import PayloadError
from rgbw_service.wire.fields import as_map, int_field, number, share
from rgbw_service.wire.keys import check_chunk, shown


@dataclass(frozen=True)
class PersonOut:
    """One located person in an occupancy or identity payload.

    ``x``, ``y`` in metres; ``track`` the track id (None before one is given); ``device`` the
    assigned device id with the highest posterior (None when none is); ``confidence`` in
    [0, 1], how sure rgbw is that a person is there; ``error_m`` an error radius in metres;
    ``device_confidence`` in [0, 1], the posterior probability of ``device`` (None without a
    device); ``more_devices`` the person's other assigned devices, ``(id, posterior)``, most
    probable first (a person may carry a phone and a watch).
    """

    x: float
    y: float
    track: int | None = None
    device: str | None = None
    confidence: float = 0.0
    error_m: float = 1.0
    device_confidence: float | None = None
    more_devices: tuple[tuple[str, float], ...] = ()

    @property
    def devices(self) -> tuple[tuple[str, float], ...]:
        """Every assigned device, ``(id, posterior)``: ``device`` first, then ``more_devices``
        (a missing ``device_confidence`` reads as 0)."""
        if self.device is None:
            return ()
        return ((self.device, self.device_confidence or 0.0), *self.more_devices)

    def as_map(self) -> dict[str, Any]:
        if self.more_devices and self.device is None:
            raise PayloadError("device: more_devices need a first device")
        out: dict[str, Any] = {
            "x": float(self.x),
            "y": float(self.y),
            "track": None if self.track is None else int(self.track),
            "device": self.device,
            "confidence": share(self.confidence),
            "error_m": float(self.error_m),
        }
        if self.device_confidence is not None:
            out["device_confidence"] = share(self.device_confidence)
        if self.device is not None:
            out["devices"] = [{"device": d, "confidence": share(c)} for d, c in self.devices]
        return out


def occupancy_payload(t: int, published: int, people: Iterable[PersonOut]) -> dict[str, Any]:
    """``rgbw/<site>/occupancy``: ``{"t", "published", "people": [...]}``."""
    return {"t": int(t), "published": int(published), "people": [p.as_map() for p in people]}


def identity_payload(
    t: int, published: int, person: PersonOut, device: str | None = None
) -> dict[str, Any]:
    """``rgbw/<site>/identity/<device>``: ``{"t", "published", "device", "x", "y", "track",
    "confidence", "error_m", "device_confidence", "devices"}`` for one of the person's devices
    (``device``, default the most probable): its id and posterior at top level, and the
    person's whole ``devices`` list as in the occupancy."""
    if person.device is None:
        raise PayloadError("device: an identity payload needs an assigned device")
    m = person.as_map()
    dev = person.device if device is None else device
    conf = dict(person.devices)
    if dev not in conf:
        raise PayloadError(f"device: expected one of the person's devices, got {shown(dev)}")
    out = {
        "t": int(t),
        "published": int(published),
        "device": dev,
        "x": m["x"],
        "y": m["y"],
        "track": m["track"],
        "confidence": m["confidence"],
        "error_m": m["error_m"],
    }
    if dev != person.device or person.device_confidence is not None:
        out["device_confidence"] = share(conf[dev])
    out["devices"] = m["devices"]
    return out


def _person(p: Any, where: str, *, device_required: bool = False) -> PersonOut:
    """One person of an output payload, with the documented types: ``x``, ``y``, ``confidence``,
    ``error_m``, ``device_confidence`` numbers (ints accepted), ``track`` an int or nil,
    ``device`` an id or nil, ``devices`` (optional) an array of ``{"device", "confidence"}``
    maps that holds ``device``; anything else is refused (``"1.5"`` is no ``x``, 1.7 no
    track)."""
    if not isinstance(p, Mapping):
        raise PayloadError(f"{where}: expected a map")
    track = p.get("track")
    if track is not None and (isinstance(track, bool) or not isinstance(track, int)):
        raise PayloadError(
            f"{where}.track: expected an integer or nil, got {type(track).__name__} {shown(track)}"
        )
    device = p.get("device")
    if device is None and device_required:
        raise PayloadError(f"{where}.device: expected a device id, got {shown(device)}")
    if device is not None:
        check_chunk(device, f"{where}.device")
    dc = p.get("device_confidence")
    return PersonOut(
        x=number(p, "x", where),
        y=number(p, "y", where),
        track=track,
        device=device,
        confidence=number(p, "confidence", where, 0.0),
        error_m=number(p, "error_m", where, float("nan")),
        device_confidence=None if dc is None else number(p, "device_confidence", where),
        more_devices=_more_devices(p, device, where),
    )


def _more_devices(
    p: Mapping[str, Any], device: str | None, where: str
) -> tuple[tuple[str, float], ...]:
    """The ``devices`` entries other than ``device``, checked (optional: older payloads)."""
    if "devices" not in p:
        return ()
    items, at = p["devices"], f"{where}.devices"
    if not isinstance(items, list):
        raise PayloadError(f"{at}: expected an array, got {type(items).__name__} {shown(items)}")
    seen: list[str] = []
    out = []
    for k, item in enumerate(items):
        if not isinstance(item, Mapping):
            raise PayloadError(f"{at}.{k}: expected a map, got {type(item).__name__}")
        raw: Any = item.get("device")
        dev = check_chunk(raw, f"{at}.{k}.device")
        if dev in seen:
            raise PayloadError(f"{at}.{k}.device: {shown(dev)} is listed twice")
        seen.append(dev)
        if dev != device:
            out.append((dev, number(item, "confidence", f"{at}.{k}")))
    if seen and device not in seen:
        raise PayloadError(f"{at}: expected the device {shown(device)} among them, got {seen}")
    return tuple(out)


def decode_occupancy(payload: Any) -> tuple[int, int, list[PersonOut]]:
    """Decode an occupancy payload into ``(t, published, people)``."""
    p = as_map(payload)
    t = int_field(p, "t")
    published = int_field(p, "published")
    people = p.get("people")
    if not isinstance(people, list):
        raise PayloadError("people: expected an array")
    return t, published, [_person(x, f"people.{i}") for i, x in enumerate(people)]


def decode_identity(payload: Any) -> tuple[int, int, PersonOut]:
    """Decode an identity payload into ``(t, published, person)``."""
    p = as_map(payload)
    return (
        int_field(p, "t"),
        int_field(p, "published"),
        _person(p, "identity", device_required=True),
    )


@dataclass(frozen=True)
class RadioOut:
    """A device's W-only position, from its rings alone (no camera): the centre of mass of the
    intersection of its ``rings`` clean antennas' rings (the paper's wᵢ, §5.1), ``x``, ``y`` in
    metres, and ``error_m`` the radius in metres that holds the device with 95 % probability."""

    device: str
    x: float
    y: float
    error_m: float
    rings: int


def radio_payload(t: int, published: int, r: RadioOut) -> dict[str, Any]:
    """``rgbw/<site>/radio/<device>``: ``{"t", "published", "device", "x", "y", "error_m",
    "rings"}``."""
    return {
        "t": int(t),
        "published": int(published),
        "device": check_chunk(r.device, "device"),
        "x": float(r.x),
        "y": float(r.y),
        "error_m": float(r.error_m),
        "rings": int(r.rings),
    }


def decode_radio(payload: Any) -> tuple[int, int, RadioOut]:
    """Decode a radio payload into ``(t, published, radio)``."""
    p = as_map(payload)
    t, published = int_field(p, "t"), int_field(p, "published")
    if "device" not in p:
        raise PayloadError("radio.device: field required")
    try:
        rings = int_field(p, "rings", lo=2, hi=1 << 16)
    except PayloadError as exc:
        raise PayloadError(f"radio.{exc}") from None
    out = RadioOut(
        device=check_chunk(p["device"], "radio.device"),
        x=number(p, "x", "radio"),
        y=number(p, "y", "radio"),
        error_m=number(p, "error_m", "radio"),
        rings=rings,
    )
    return t, published, out
