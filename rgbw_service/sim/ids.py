"""Device identifiers: stable, random-looking ids as phones advertise them (§6.1, footnote 3).

Android phones advertise a randomised, locally administered MAC address; iPhones are known by
their advertising identifier (IDFA, a version-4 UUID). Every id is a valid key-expression
chunk (``rgbw/<site>/rss/<device>``).
"""

from __future__ import annotations

import numpy as np


def mac_like(rng: np.random.Generator) -> str:
    """A locally administered unicast MAC address, e.g. ``"5A:0F:93:C2:11:7E"``."""
    octets = rng.integers(0, 256, size=6)
    # bit 1 of the first octet set (locally administered), bit 0 clear (unicast)
    octets[0] = (int(octets[0]) & 0b11111100) | 0b00000010
    return ":".join(f"{int(o):02X}" for o in octets)


def idfa_like(rng: np.random.Generator) -> str:
    """A version-4 UUID in upper case, e.g. ``"1F3A9C2E-6B7D-4E21-9A0B-3C4D5E6F7A8B"``."""
    b = bytearray(int(v) for v in rng.integers(0, 256, size=16))
    b[6] = (b[6] & 0x0F) | 0x40  # version 4
    b[8] = (b[8] & 0x3F) | 0x80  # RFC 4122 variant
    h = b.hex().upper()
    return f"{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:]}"


class DeviceIds:
    """Hands out unique device ids, half of them IDFA-like (iPhones), half MAC-like."""

    def __init__(self, rng: np.random.Generator, *, iphone_share: float = 0.5) -> None:
        self._rng = rng
        self._iphone_share = iphone_share
        self._used: set[str] = set()

    def new(self) -> str:
        """A fresh id, never handed out before by this instance."""
        while True:
            if self._rng.random() < self._iphone_share:
                device = idfa_like(self._rng)
            else:
                device = mac_like(self._rng)
            if device not in self._used:
                self._used.add(device)
                return device
