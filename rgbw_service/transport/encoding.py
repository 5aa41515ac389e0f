"""The Zenoh encoding rgbw puts on its payloads.

Zenoh 1.x has no predefined msgpack encoding, so rgbw uses the custom encoding string
``application/msgpack`` (carried as Zenoh's custom-encoding id with that string as schema).
Receivers may check ``str(sample.encoding) == MSGPACK``; rgbw's own decoders do not rely on it.
Error replies to queries (``reply_err``) are not payloads: their reason is UTF-8 text, marked
``text/plain`` (:data:`TEXT`).
"""

from __future__ import annotations

import zenoh

MSGPACK = "application/msgpack"
"""Encoding string of every rgbw payload (inputs, outputs, status replies)."""


TEXT = "text/plain"
"""Encoding string of every error reply: the reason, UTF-8 text (docs/protocol.md)."""


def msgpack_encoding() -> zenoh.Encoding:
    """The :class:`zenoh.Encoding` for :data:`MSGPACK`."""
    return zenoh.Encoding(MSGPACK)


def reply_error(query: zenoh.Query, reason: str) -> None:
    """Answer ``query`` with an error reply: ``reason`` as UTF-8 :data:`TEXT`."""
    query.reply_err(reason.encode("utf-8"), encoding=zenoh.Encoding.TEXT_PLAIN)
