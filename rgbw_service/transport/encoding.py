"""The Zenoh encoding rgbw puts on its payloads.

Zenoh 1.x has no predefined msgpack encoding, so rgbw uses the custom encoding string
``application/msgpack`` (carried as Zenoh's custom-encoding id with that string as schema).
Receivers may check ``str(sample.encoding) == MSGPACK``; rgbw's own decoders do not rely on it.
"""

from __future__ import annotations

import zenoh

MSGPACK = "application/msgpack"
"""Encoding string of every rgbw payload (inputs, outputs, status replies)."""


def msgpack_encoding() -> zenoh.Encoding:
    """The :class:`zenoh.Encoding` for :data:`MSGPACK`."""
    return zenoh.Encoding(MSGPACK)
