"""Value parsers of ``rgbw site``: a flag's or an answer's text → a checked value.

Each parser raises :class:`~rgbw_service.errors.InputError` naming its flag, the expected value
and what was received; ``site init`` uses them for flags and answers alike
(:mod:`rgbw_service.cli.site_questions`), ``site calibrate-camera`` for its flags.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from rgbw_service.errors import InputError
from rgbw_service.site.calibrate import Intrinsics
from rgbw_service.site.model import KEY_CHUNK_RULE, is_key_chunk
from rgbw_service.site.setup import AntennaSpec


# -- value parsers (flag or answer text → value; errors name the flag) ------------------------
def _floats(text: str, n: int, flag: str, what: str | None = None) -> tuple[float, ...]:
    expected = what or f"{n} comma-separated numbers"
    parts = [p.strip() for p in text.split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        raise InputError(f"{flag}: expected {expected}, got {text!r}") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise InputError(f"{flag}: expected {expected}, got {text!r}")
    return vals


def _number(flag: str, expected: str, ok: Callable[[float], bool]) -> Callable[[str], float]:
    """A parser of one finite number for ``flag``; ``ok`` is its range, ``expected`` in words."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise InputError(f"{flag}: expected {expected}, got {text!r}") from None
        if not (math.isfinite(v) and ok(v)):
            raise InputError(f"{flag}: expected {expected}, got {text!r}")
        return v

    return parse


# The ranges of the site model (docs/site.md) and of pinhole_P, checked when a value is given
parse_step = _number("--step", "a grid step in metres, 0 < step ≤ 5", lambda v: 0.0 < v <= 5.0)
parse_height = _number(
    "--camera-height", "a height above the ground in metres, > 0", lambda v: v > 0.0
)
parse_tilt = _number(
    "--camera-tilt", "degrees below the horizon, in (-90, 90)", lambda v: -90.0 < v < 90.0
)
parse_hfov = _number(
    "--camera-hfov", "a field of view in degrees, in (0, 180)", lambda v: 0.0 < v < 180.0
)
parse_rss0 = _number("--rss0", "an RSS at 1 m in dBm, from -120 to 0", lambda v: -120.0 <= v <= 0.0)
parse_beta = _number("--beta", "a path-loss exponent in (1, 6]", lambda v: 1.0 < v <= 6.0)
_parse_yaw_deg = _number(
    "--camera-yaw", "a heading in degrees from +x, or 'centre'", lambda v: True
)


def parse_site_id(text: str) -> str:
    if not is_key_chunk(text):
        raise InputError(f"--site: expected {KEY_CHUNK_RULE}, got {text!r}")
    return text


def parse_area(text: str) -> tuple[float, float, float, float]:
    x0, y0, x1, y1 = _floats(text, 4, "--area", "4 comma-separated numbers X0,Y0,X1,Y1")
    if not (x1 > x0 and y1 > y0):
        raise InputError(f"--area: expected X0,Y0,X1,Y1 with X1 > X0 and Y1 > Y0, got {text!r}")
    return x0, y0, x1, y1


def parse_xy(text: str) -> tuple[float, float]:
    x, y = _floats(text, 2, "--camera-at", "2 comma-separated numbers X,Y")
    return x, y


def parse_yaw(text: str) -> float | None:
    """A heading in degrees, or None (``centre``) to look at the centre of the area."""
    if text.strip().lower() in ("centre", "center"):
        return None
    return _parse_yaw_deg(text)


def parse_size(text: str, flag: str = "--mask") -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    if not sep or not w.strip().isdigit() or not h.strip().isdigit():
        raise InputError(f"{flag}: expected WIDTHxHEIGHT in pixels, e.g. 160x120, got {text!r}")
    width, height = int(w), int(h)
    if not (0 < width <= 4096 and 0 < height <= 4096):
        raise InputError(f"{flag}: expected a width and a height of 1 to 4096 pixels, got {text!r}")
    return width, height


def parse_antenna(text: str) -> AntennaSpec:
    """``ID:X,Y`` or ``ID:X,Y,Z``."""
    ident, sep, rest = text.partition(":")
    if not sep or not ident:
        raise InputError(f"--antenna: expected ID:X,Y[,Z], got {text!r}")
    if not is_key_chunk(ident):
        raise InputError(f"--antenna: expected an ID that is {KEY_CHUNK_RULE}, got {ident!r}")
    nums = rest.split(",")
    vals = _floats(rest, len(nums) if len(nums) in (2, 3) else 2, f"--antenna {ident}")
    if len(vals) == 3 and not 0.0 <= vals[2] <= 50.0:
        raise InputError(f"--antenna {ident}: expected a height Z of 0 to 50 m, got {text!r}")
    return AntennaSpec(ident, *vals)


def parse_antennas(texts: list[str]) -> tuple[AntennaSpec, ...]:
    antennas = tuple(parse_antenna(t) for t in texts)
    seen: set[str] = set()
    for a in antennas:
        if a.id in seen:
            raise InputError(f"--antenna: the id {a.id!r} is given twice")
        seen.add(a.id)
    return antennas


def parse_intrinsics(text: str) -> Intrinsics:
    what = "FX,FY,CX,CY in pixels with focal lengths FX, FY > 0"
    fx, fy, cx, cy = _floats(text, 4, "--intrinsics", what)
    if not (fx > 0.0 and fy > 0.0):
        raise InputError(f"--intrinsics: expected {what}, got {text!r}")
    return Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy)
