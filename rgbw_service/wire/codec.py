"""The one module that owns rgbw's wire payloads (msgpack maps; ``docs/recording.md``).

- ``rgbw/<site>/cam/<camera>/fg`` → ``{"t", "camera", "width", "height", "mask"}``, the mask
  being ``numpy.packbits`` of the row-major boolean mask, big bit order.
- ``rgbw/<site>/rss/<device>`` → ``{"t", "device", "rss": {antenna: dBm}}``.
- the outputs of ``rgbw-serve`` (occupancy, identity, radio): :mod:`.outputs`, re-exported
  here; the field checks both use: :mod:`.fields`.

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

import numpy as np

from rgbw_service.errors import PayloadError
from rgbw_service.wire.fields import T_MAX, as_map, int_field, pack, str_field, t_of, unpack
from rgbw_service.wire.keys import check_chunk, shown
from rgbw_service.wire.outputs import (
    PersonOut,
    RadioOut,
    decode_identity,
    decode_occupancy,
    decode_radio,
    identity_payload,
    occupancy_payload,
    radio_payload,
)

__all__ = [
    "MAX_MASK_SIDE",
    "RSS_MAX_DBM",
    "RSS_MIN_DBM",
    "T_MAX",
    "FgFrame",
    "Message",
    "PersonOut",
    "RadioOut",
    "RssSample",
    "decode",
    "decode_fg",
    "decode_identity",
    "decode_occupancy",
    "decode_radio",
    "decode_rss",
    "encode",
    "fg_payload",
    "identity_payload",
    "occupancy_payload",
    "pack",
    "payload_of",
    "radio_payload",
    "reading_reason_code",
    "rss_payload",
    "split_rss_values",
    "unpack",
]

RSS_MIN_DBM = -120.0
RSS_MAX_DBM = 0.0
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
        "t": t_of(frame.t),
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
        "t": t_of(sample.t),
        "device": check_chunk(sample.device, "device"),
        "rss": {str(k): _dbm_of(str(k), v) for k, v in sample.rss.items()},
    }


def payload_of(msg: Message) -> dict[str, Any]:
    return fg_payload(msg) if isinstance(msg, FgFrame) else rss_payload(msg)


def encode(msg: Message) -> bytes:
    """Wire bytes of a message."""
    return pack(payload_of(msg))


# -- decoding ---------------------------------------------------------------------------------
def decode_fg(payload: Any) -> FgFrame:
    """Decode a foreground payload (bytes or an already-unpacked map)."""
    p = as_map(payload)
    t = int_field(p, "t")
    camera = str_field(p, "camera")
    # each side its own check, so that the error (and rgbw-serve's invalid:<field>) names it
    width = int_field(p, "width", lo=1, hi=MAX_MASK_SIDE)
    height = int_field(p, "height", lo=1, hi=MAX_MASK_SIDE)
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
    p = as_map(payload)
    t = int_field(p, "t")
    device = str_field(p, "device")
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
