"""Wire contract: key expressions (:mod:`.keys`) and payload codec (:mod:`.codec`)."""

from rgbw_service.wire import keys
from rgbw_service.wire.codec import (
    FgFrame,
    Message,
    RssSample,
    decode,
    decode_fg,
    decode_rss,
    encode,
    pack,
    payload_of,
    split_rss_values,
    unpack,
)

__all__ = [
    "FgFrame",
    "Message",
    "RssSample",
    "decode",
    "decode_fg",
    "decode_rss",
    "encode",
    "keys",
    "pack",
    "payload_of",
    "split_rss_values",
    "unpack",
]
