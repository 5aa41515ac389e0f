"""The one module that owns rgbw's wire payloads (msgpack maps; ``docs/recording.md``).

- ``rgbw/<site>/cam/<camera>/fg`` → ``{"t", "camera", "width", "height", "mask"}``, the mask
  being ``numpy.packbits`` of the row-major boolean mask, big bit order.
- ``rgbw/<site>/rss/<device>`` → ``{"t", "device", "rss": {antenna: dBm}}``.

Decoders check the layout and raise :class:`PayloadError` naming the field; readers ignore map
fields they do not know (payloads may grow new fields; a change of meaning gets a new key).
Range checks of RSS values (NaN, outside [−120, 0] dBm, unknown antennas) are not layout
errors: see :func:`split_rss_values`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

from rgbw_service.errors import PayloadError
from rgbw_service.wire.keys import check_chunk, shown

RSS_MIN_DBM = -120.0
RSS_MAX_DBM = 0.0
T_MAX = 2**63 - 1
"""The largest ``t``, UNIX ms: what an int64 holds (rgbw computes times in numpy int64; msgpack
could carry up to 2⁶⁴ − 1, but such a time overflowed there and failed every frame after it)."""
MAX_MASK_SIDE = 8192
"""The largest ``width`` or ``height`` of a mask payload, pixels."""


@dataclass(frozen=True)
class FgFrame:
    """A foreground mask. ``mask`` is a bool ndarray of shape (height, width)."""

    t: int
    camera: str
    mask: np.ndarray

    @property
    def width(self) -> int:
        return int(self.mask.shape[1])

    @property
    def height(self) -> int:
        return int(self.mask.shape[0])


@dataclass(frozen=True)
class RssSample:
    """One ``<RSS, device>`` sample: the RSS (dBm) of every antenna that heard it at ``t``."""

    t: int
    device: str
    rss: Mapping[str, float]


Message = FgFrame | RssSample


# -- encoding ---------------------------------------------------------------------------------
def _t_of(t: int) -> int:
    # refuse what the decoder would refuse, rather than write it (or fail inside msgpack): a
    # float (1.5 was written as 1; NaN raised ValueError), a string, a bool; numpy ints are ints
    if isinstance(t, bool) or not isinstance(t, numbers.Integral) or not 0 <= int(t) <= T_MAX:
        raise PayloadError(f"t: expected UNIX ms, an integer in [0, 2**63 - 1], got {shown(t)}")
    return int(t)


def _dbm_of(antenna: str, v: float) -> float:
    # a bool or a string is refused as decode_rss refuses it (float("x") raised ValueError)
    if isinstance(v, bool | np.bool_) or not isinstance(v, numbers.Real):
        raise PayloadError(f"rss.{antenna}: expected a number (dBm), got {type(v).__name__}")
    return float(v)


def fg_payload(frame: FgFrame) -> dict[str, Any]:
    """The msgpack map of a foreground frame; PayloadError for what :func:`decode_fg` refuses."""
    m = np.asarray(frame.mask, dtype=bool)
    if m.ndim != 2:
        raise PayloadError(f"mask: expected a 2-D boolean array, got shape {m.shape}")
    if not (1 <= m.shape[0] <= MAX_MASK_SIDE and 1 <= m.shape[1] <= MAX_MASK_SIDE):
        raise PayloadError(
            f"mask: expected 1 to {MAX_MASK_SIDE} pixels on each side, "
            f"got {m.shape[1]}×{m.shape[0]}"
        )
    return {
        "t": _t_of(frame.t),
        "camera": check_chunk(frame.camera, "camera"),
        "width": int(m.shape[1]),
        "height": int(m.shape[0]),
        "mask": np.packbits(m.ravel(), bitorder="big").tobytes(),
    }


def rss_payload(sample: RssSample) -> dict[str, Any]:
    """The msgpack map of an RSS sample; PayloadError for what :func:`decode_rss` refuses."""
    if not sample.rss:
        raise PayloadError("rss: expected at least one antenna, got an empty map")
    return {
        "t": _t_of(sample.t),
        "device": check_chunk(sample.device, "device"),
        "rss": {str(k): _dbm_of(str(k), v) for k, v in sample.rss.items()},
    }


def payload_of(msg: Message) -> dict[str, Any]:
    return fg_payload(msg) if isinstance(msg, FgFrame) else rss_payload(msg)


def pack(payload: Mapping[str, Any]) -> bytes:
    """msgpack bytes of a payload map (bin type for bytes, float64 for floats)."""
    out: bytes = msgpack.packb(payload, use_bin_type=True)
    return out


def encode(msg: Message) -> bytes:
    """Wire bytes of a message."""
    return pack(payload_of(msg))


# -- decoding ---------------------------------------------------------------------------------
def unpack(data: bytes) -> Any:
    """Decode msgpack bytes, raising PayloadError for anything that is not one msgpack object."""
    try:
        return msgpack.unpackb(data, raw=False, strict_map_key=False)
    except (ValueError, TypeError, OverflowError, msgpack.UnpackException) as exc:
        # TypeError: a map key that is itself a map or an array ("unhashable type")
        why = str(exc) or type(exc).__name__  # msgpack's nesting-limit error has no text
        raise PayloadError(f"payload: not a msgpack object ({why})") from None


def _int_field(p: Mapping[str, Any], name: str, *, lo: int = 0, hi: int = T_MAX) -> int:
    if name not in p:
        raise PayloadError(f"{name}: field required")
    v = p[name]
    if isinstance(v, bool) or not isinstance(v, int):
        raise PayloadError(f"{name}: expected an integer, got {type(v).__name__} {shown(v)}")
    if v < lo:
        raise PayloadError(f"{name}: expected an integer ≥ {lo}, got {shown(v)}")
    if v > hi:
        raise PayloadError(f"{name}: expected an integer ≤ {hi}, got {shown(v)}")
    return v


def _str_field(p: Mapping[str, Any], name: str) -> str:
    if name not in p:
        raise PayloadError(f"{name}: field required")
    return check_chunk(p[name], name)


def _as_map(payload: Any) -> Mapping[str, Any]:
    if isinstance(payload, bytes | bytearray | memoryview):
        payload = unpack(bytes(payload))
    if not isinstance(payload, Mapping):
        raise PayloadError(f"payload: expected a msgpack map, got {type(payload).__name__}")
    return payload


def decode_fg(payload: Any) -> FgFrame:
    """Decode a foreground payload (bytes or an already-unpacked map)."""
    p = _as_map(payload)
    t = _int_field(p, "t")
    camera = _str_field(p, "camera")
    # each side its own check, so that the error (and rgbw-serve's invalid:<field>) names it
    width = _int_field(p, "width", lo=1, hi=MAX_MASK_SIDE)
    height = _int_field(p, "height", lo=1, hi=MAX_MASK_SIDE)
    if "mask" not in p:
        raise PayloadError("mask: field required")
    raw = p["mask"]
    if not isinstance(raw, bytes | bytearray):
        raise PayloadError(f"mask: expected bin (packed bits), got {type(raw).__name__}")
    need = (width * height + 7) // 8
    if len(raw) != need:
        raise PayloadError(
            f"mask: expected {need} bytes for a {width}×{height} mask, got {len(raw)}"
        )
    bits = np.unpackbits(np.frombuffer(raw, dtype=np.uint8), count=width * height, bitorder="big")
    return FgFrame(t=t, camera=camera, mask=bits.reshape(height, width).astype(bool))


def decode_rss(payload: Any) -> RssSample:
    """Decode an RSS payload (bytes or an already-unpacked map).

    Values must be numbers; whether they are plausible is :func:`split_rss_values`' business.
    """
    p = _as_map(payload)
    t = _int_field(p, "t")
    device = _str_field(p, "device")
    if "rss" not in p:
        raise PayloadError("rss: field required")
    r = p["rss"]
    if not isinstance(r, Mapping):
        raise PayloadError(f"rss: expected a map of antenna id to dBm, got {type(r).__name__}")
    if not r:
        raise PayloadError("rss: expected at least one antenna, got an empty map")
    out: dict[str, float] = {}
    for k, v in r.items():
        if not isinstance(k, str):
            raise PayloadError(f"rss: antenna ids must be strings, got {shown(k)}")
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise PayloadError(f"rss.{k}: expected a number (dBm), got {type(v).__name__}")
        try:
            out[k] = float(v)
        except OverflowError:  # an int beyond float64 in an already-unpacked map (10**400)
            raise PayloadError(f"rss.{k}: expected a number (dBm), got {shown(v)}") from None
    return RssSample(t=t, device=device, rss=out)


def decode(kind: str, payload: Any) -> Message:
    """Decode by kind, ``"fg"`` or ``"rss"`` (see :func:`rgbw_service.wire.keys.parse_input`)."""
    if kind == "fg":
        return decode_fg(payload)
    if kind == "rss":
        return decode_rss(payload)
    raise PayloadError(f"kind: expected 'fg' or 'rss', got {shown(kind)}")


def reading_reason_code(reason: str) -> str:
    """A short counter name for a reason given by :func:`split_rss_values`."""
    if reason == "unknown antenna":
        return "unknown_antenna"
    if "finite" in reason:
        return "not_finite"
    return "out_of_range"


def split_rss_values(
    sample: RssSample, antennas: Iterable[str] | None = None
) -> tuple[RssSample | None, list[tuple[str, str]]]:
    """Keep the plausible readings of a sample and give a reason for each one left out.

    A reading is left out when its value is NaN or infinite, outside [−120, 0] dBm, or its
    antenna is not in ``antennas`` (when given). Returns the cleaned sample (None when nothing
    is left) and a list of ``(antenna, reason)``.
    """
    known = None if antennas is None else set(antennas)
    keep: dict[str, float] = {}
    bad: list[tuple[str, str]] = []
    for a, v in sample.rss.items():
        if known is not None and a not in known:
            bad.append((a, "unknown antenna"))
        elif not math.isfinite(v):
            bad.append((a, f"RSS is {v}, not a finite number"))
        elif not RSS_MIN_DBM <= v <= RSS_MAX_DBM:
            bad.append((a, f"RSS {v:g} dBm outside [{RSS_MIN_DBM:g}, {RSS_MAX_DBM:g}]"))
        else:
            keep[a] = v
    if not keep:
        return None, bad
    return RssSample(t=sample.t, device=sample.device, rss=keep), bad


# -- outputs of rgbw-serve (docs/protocol.md) -------------------------------------------------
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
            "confidence": _share(self.confidence),
            "error_m": float(self.error_m),
        }
        if self.device_confidence is not None:
            out["device_confidence"] = _share(self.device_confidence)
        if self.device is not None:
            out["devices"] = [{"device": d, "confidence": _share(c)} for d, c in self.devices]
        return out


def _share(v: float) -> float:
    """A probability as published: clamped to [0, 1], and NaN (which the clamp lets through,
    and the documented range excludes) as 0, no confidence."""
    v = float(v)
    return 0.0 if math.isnan(v) else min(max(v, 0.0), 1.0)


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
        out["device_confidence"] = _share(conf[dev])
    out["devices"] = m["devices"]
    return out


def _number(p: Mapping[str, Any], name: str, where: str, default: float | None = None) -> float:
    if name not in p and default is not None:
        return default
    if name not in p:
        raise PayloadError(f"{where}.{name}: field required")
    v = p[name]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise PayloadError(f"{where}.{name}: expected a number, got {type(v).__name__} {shown(v)}")
    try:
        return float(v)
    except OverflowError:  # an int beyond float64 in an already-unpacked map
        raise PayloadError(f"{where}.{name}: expected a number, got {shown(v)}") from None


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
        x=_number(p, "x", where),
        y=_number(p, "y", where),
        track=track,
        device=device,
        confidence=_number(p, "confidence", where, 0.0),
        error_m=_number(p, "error_m", where, float("nan")),
        device_confidence=None if dc is None else _number(p, "device_confidence", where),
        more_devices=_more_devices(p, device, where),
    )


def _more_devices(p: Mapping[str, Any], device: str | None, where: str) -> tuple[Any, ...]:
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
            out.append((dev, _number(item, "confidence", f"{at}.{k}")))
    if seen and device not in seen:
        raise PayloadError(f"{at}: expected the device {shown(device)} among them, got {seen}")
    return tuple(out)


def decode_occupancy(payload: Any) -> tuple[int, int, list[PersonOut]]:
    """Decode an occupancy payload into ``(t, published, people)``."""
    p = _as_map(payload)
    t = _int_field(p, "t")
    published = _int_field(p, "published")
    people = p.get("people")
    if not isinstance(people, list):
        raise PayloadError("people: expected an array")
    return t, published, [_person(x, f"people.{i}") for i, x in enumerate(people)]


def decode_identity(payload: Any) -> tuple[int, int, PersonOut]:
    """Decode an identity payload into ``(t, published, person)``."""
    p = _as_map(payload)
    return (
        _int_field(p, "t"),
        _int_field(p, "published"),
        _person(p, "identity", device_required=True),
    )
