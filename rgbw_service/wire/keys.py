"""The one module that owns rgbw's Zenoh key expressions (``docs/protocol.md``).

Inputs:  ``rgbw/<site>/cam/<camera>/fg`` and ``rgbw/<site>/rss/<device>``.
Outputs: ``rgbw/<site>/occupancy``, ``rgbw/<site>/identity/<device>``,
``rgbw/<site>/radio/<device>``, the queryables under
``rgbw/<site>/state/…`` and ``rgbw/<site>/status/<role>/<id>``, and the liveliness tokens
``rgbw/<site>/alive/<role>/<id>``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from rgbw_service.errors import PayloadError

ROOT = "rgbw"
_CHUNK = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.:\-]*")


def shown(value: object, limit: int = 80) -> str:
    """``repr(value)`` for an error message, at most ``limit`` characters; an integer beyond 64
    bits by its size (Python refuses to print one of more than 4300 digits: ValueError)."""
    if isinstance(value, int) and value.bit_length() > 64:
        return f"an integer of {value.bit_length()} bits"
    try:
        text = repr(value)
    except ValueError:  # such an integer inside a list or a map
        text = "(holding an integer too long to print)"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def is_chunk(value: object) -> bool:
    """Whether ``value`` can be one chunk of a key expression (an id of a site, camera,
    antenna, device or service)."""
    # fullmatch: ``$`` would also match before a trailing newline ("dev\n")
    return isinstance(value, str) and _CHUNK.fullmatch(value) is not None


def check_chunk(value: str, what: str) -> str:
    """Return ``value`` if it can be one chunk of a key expression, else raise PayloadError."""
    if not is_chunk(value):
        raise PayloadError(
            f"{what}: expected a key-expression chunk of ASCII letters, digits and '_.:-', "
            f"not starting with '.', ':' or '-', got {shown(value)}"
        )
    return value


def _site(site: str) -> str:
    return f"{ROOT}/{check_chunk(site, 'site')}"


def fg(site: str, camera: str) -> str:
    """Foreground masks of one camera."""
    return f"{_site(site)}/cam/{check_chunk(camera, 'camera')}/fg"


def rss(site: str, device: str) -> str:
    """RSS samples of one device."""
    return f"{_site(site)}/rss/{check_chunk(device, 'device')}"


def fg_all(site: str) -> str:
    return f"{_site(site)}/cam/*/fg"


def rss_all(site: str) -> str:
    return f"{_site(site)}/rss/*"


def inputs_all(site: str) -> tuple[str, str]:
    """Key expressions that match every input of a site."""
    return fg_all(site), rss_all(site)


def occupancy(site: str) -> str:
    return f"{_site(site)}/occupancy"


def identity(site: str, device: str) -> str:
    return f"{_site(site)}/identity/{check_chunk(device, 'device')}"


def radio(site: str, device: str) -> str:
    """A device's W-only position, from its rings alone (``docs/protocol.md``)."""
    return f"{_site(site)}/radio/{check_chunk(device, 'device')}"


def outputs_all(site: str) -> tuple[str, str, str]:
    """The key expressions of every output rgbw-serve publishes (``rgbw record --outputs``)."""
    return occupancy(site), f"{_site(site)}/identity/*", f"{_site(site)}/radio/*"


def state_occupancy(site: str) -> str:
    return f"{_site(site)}/state/occupancy"


def state_identity(site: str, device: str = "*") -> str:
    dev = device if device == "*" else check_chunk(device, "device")
    return f"{_site(site)}/state/identity/{dev}"


def state_radio(site: str, device: str = "*") -> str:
    dev = device if device == "*" else check_chunk(device, "device")
    return f"{_site(site)}/state/radio/{dev}"


def status(site: str, role: str, ident: str) -> str:
    return f"{_site(site)}/status/{check_chunk(role, 'role')}/{check_chunk(ident, 'id')}"


def alive(site: str, role: str, ident: str) -> str:
    return f"{_site(site)}/alive/{check_chunk(role, 'role')}/{check_chunk(ident, 'id')}"


def alive_all(site: str, role: str) -> str:
    """The liveliness tokens of every program of ``role`` on ``site``."""
    return f"{_site(site)}/alive/{check_chunk(role, 'role')}/*"


@dataclass(frozen=True)
class ParsedKey:
    """An input key split into its parts: ``kind`` is ``"fg"`` or ``"rss"``."""

    kind: str
    site: str
    name: str  # the camera id for "fg", the device id for "rss"


def parse_input(key: str) -> ParsedKey:
    """Split an input key expression; raise PayloadError for anything else."""
    parts = str(key).split("/")
    if len(parts) == 5 and parts[0] == ROOT and parts[2] == "cam" and parts[4] == "fg":
        return ParsedKey("fg", check_chunk(parts[1], "site"), check_chunk(parts[3], "camera"))
    if len(parts) == 4 and parts[0] == ROOT and parts[2] == "rss":
        return ParsedKey("rss", check_chunk(parts[1], "site"), check_chunk(parts[3], "device"))
    raise PayloadError(
        f"key: expected rgbw/<site>/cam/<camera>/fg or rgbw/<site>/rss/<device>, got {shown(key)}"
    )


def is_output(key: str) -> bool:
    """Whether ``key`` is one of rgbw-serve's published outputs (occupancy, identity or
    radio)."""
    parts = str(key).split("/")
    return (len(parts) == 3 and parts[0] == ROOT and parts[2] == "occupancy") or (
        len(parts) == 4 and parts[0] == ROOT and parts[2] in ("identity", "radio")
    )
