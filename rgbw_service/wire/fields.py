"""Field-level helpers of rgbw's wire payloads, shared by the input codec (:mod:`.codec`) and
the output payloads (:mod:`.outputs`): msgpack bytes, and checks that raise
:class:`PayloadError` naming the field."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

import msgpack

from rgbw_service.errors import PayloadError
from rgbw_service.wire.keys import check_chunk, shown

T_MAX = 2**63 - 1
"""The largest ``t``, UNIX ms: what an int64 holds (rgbw computes times in numpy int64; msgpack
could carry up to 2⁶⁴ − 1, but such a time overflowed there and failed every frame after it)."""


def t_of(t: int) -> int:
    # refuse what the decoder would refuse, rather than write it (or fail inside msgpack): a
    # float (1.5 was written as 1; NaN raised ValueError), a string, a bool; numpy ints are ints
    if isinstance(t, bool) or not isinstance(t, numbers.Integral) or not 0 <= int(t) <= T_MAX:
        raise PayloadError(f"t: expected UNIX ms, an integer in [0, 2**63 - 1], got {shown(t)}")
    return int(t)


def pack(payload: Mapping[str, Any]) -> bytes:
    """msgpack bytes of a payload map (bin type for bytes, float64 for floats)."""
    out: bytes = msgpack.packb(payload, use_bin_type=True)
    return out


def unpack(data: bytes) -> Any:
    """Decode msgpack bytes, raising PayloadError for anything that is not one msgpack object."""
    try:
        return msgpack.unpackb(data, raw=False, strict_map_key=False)
    except (ValueError, TypeError, OverflowError, msgpack.UnpackException) as exc:
        # TypeError: a map key that is itself a map or an array ("unhashable type")
        why = str(exc) or type(exc).__name__  # msgpack's nesting-limit error has no text
        raise PayloadError(f"payload: not a msgpack object ({why})") from None


def int_field(p: Mapping[str, Any], name: str, *, lo: int = 0, hi: int = T_MAX) -> int:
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


def str_field(p: Mapping[str, Any], name: str) -> str:
    if name not in p:
        raise PayloadError(f"{name}: field required")
    return check_chunk(p[name], name)


def as_map(payload: Any) -> Mapping[str, Any]:
    if isinstance(payload, bytes | bytearray | memoryview):
        payload = unpack(bytes(payload))
    if not isinstance(payload, Mapping):
        raise PayloadError(f"payload: expected a msgpack map, got {type(payload).__name__}")
    return payload


def number(p: Mapping[str, Any], name: str, where: str, default: float | None = None) -> float:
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


def share(v: float) -> float:
    """A probability as published: clamped to [0, 1], and NaN (which the clamp lets through,
    and the documented range excludes) as 0, no confidence."""
    v = float(v)
    return 0.0 if math.isnan(v) else min(max(v, 0.0), 1.0)
