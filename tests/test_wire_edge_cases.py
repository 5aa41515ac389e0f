"""The wire contract as a third-party publisher meets it: refusals are PayloadErrors, counted."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest

from rgbw_service.errors import PayloadError
from rgbw_service.serve.service import Service
from rgbw_service.site.default import default_site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.transport.publisher import MemoryPublisher
from rgbw_service.wire import FgFrame, RssSample, codec, decode_fg, decode_rss, encode, keys
from rgbw_service.wire.codec import PersonOut

T = 1_750_000_000_000


@pytest.mark.parametrize(
    "data",
    [
        b"\x81\x80\x00",  # {{}: 0}: a map key that is a map
        b"\x81\x90\x00",  # {[]: 0}
        msgpack.packb({"t": 1, "device": "d", "rss": {"A1": -50.0}, (1, 2): 3}),
    ],
    ids=["map-key", "array-key", "array-key-among-fields"],
)
def test_unhashable_map_keys_are_payload_errors(data: bytes) -> None:
    with pytest.raises(PayloadError, match=r"^payload: not a msgpack object \(.+\)"):
        decode_rss(data)


class _NoEngine:
    def process(self, frame: FrameBundle) -> list[PersonOut]:
        return []


def test_the_service_counts_an_unhashable_key_and_keeps_going() -> None:
    svc = Service(default_site(), _NoEngine(), MemoryPublisher(), clock_ms=lambda: T)
    svc.submit(keys.rss("lab", "d1"), b"\x81\x80\x00")
    svc.submit(keys.rss("lab", "d1"), encode(RssSample(T, "d1", {"A1": -60.0})))
    assert svc.ingest_step(timeout=0) == 2
    assert svc.counters["invalid"] == 1 and svc.counters["invalid:payload"] == 1
    assert svc.counters["rss_received"] == 1


@pytest.mark.parametrize("ident", ["dev\n", "cam0\n", "a\nb", "tél", ""])
def test_chunks_are_whole_strings_of_the_documented_characters(ident: str) -> None:
    with pytest.raises(PayloadError, match="device: expected a key-expression chunk"):
        keys.check_chunk(ident, "device")
    with pytest.raises(PayloadError, match="device"):
        keys.parse_input(f"rgbw/lab/rss/{ident}")
    with pytest.raises(PayloadError, match="device"):
        decode_rss({"t": 1, "device": ident, "rss": {"A1": -50.0}})


@pytest.mark.parametrize(
    ("msg", "field"),
    [
        (FgFrame(-1, "cam0", np.zeros((2, 2), bool)), "t"),
        (FgFrame(2**63, "cam0", np.zeros((2, 2), bool)), "t"),
        (FgFrame(1, "cam0", np.zeros((0, 4), bool)), "mask"),
        (FgFrame(1, "cam0", np.zeros((8193, 1), bool)), "mask"),
        (FgFrame(1, "cam/0", np.zeros((1, 1), bool)), "camera"),
        (RssSample(1, "tél", {"A1": -50.0}), "device"),
        (RssSample(1, "d", {}), "rss"),
    ],
    ids=["t-neg", "t-huge", "empty-mask", "too-wide", "camera", "device", "no-rss"],
)
def test_encoders_refuse_what_decoders_refuse(msg: codec.Message, field: str) -> None:
    with pytest.raises(PayloadError, match=f"^{field}: "):
        encode(msg)


def test_a_time_beyond_int64_is_refused_on_decode() -> None:
    """msgpack carries up to 2⁶⁴ − 1, but rgbw's times are int64: a larger t overflowed in the
    fuser and failed every frame after it; it is now an invalid payload (``invalid:t``)."""
    with pytest.raises(PayloadError, match=r"^t: expected an integer ≤ 9223372036854775807"):
        decode_fg({"t": 2**63, "camera": "c", "width": 1, "height": 1, "mask": b"\x80"})
    with pytest.raises(PayloadError, match=r"^t: "):
        decode_rss({"t": 2**64 - 1, "device": "d", "rss": {"A1": -50.0}})


def test_edge_values_round_trip() -> None:
    big = np.zeros((codec.MAX_MASK_SIDE, codec.MAX_MASK_SIDE), bool)
    big[-1, -1] = True
    back = decode_fg(encode(FgFrame(codec.T_MAX, "cam0", big)))
    assert back.t == 2**63 - 1 and back.mask.shape == big.shape and back.mask.sum() == 1
    one = decode_fg(encode(FgFrame(0, "c", np.ones((1, 1), bool))))
    assert one.t == 0 and one.mask.tolist() == [[True]]
    s = decode_rss(encode(RssSample(T, "a4:5e:60:0d:12:9f", {"A1": math.nan, "A2": -200.0})))
    assert math.isnan(s.rss["A1"]) and s.rss["A2"] == -200.0
    clean, bad = codec.split_rss_values(s)
    assert clean is None and [a for a, _ in bad] == ["A1", "A2"]


@pytest.mark.parametrize("track", [math.inf, -math.inf, math.nan])
def test_output_decoders_refuse_non_finite_tracks(track: float) -> None:
    with pytest.raises(PayloadError, match=r"people\.0"):
        codec.decode_occupancy(
            {"t": 1, "published": 2, "people": [{"x": 1, "y": 2, "track": track}]}
        )
    with pytest.raises(PayloadError, match="identity"):
        codec.decode_identity({"t": 1, "published": 2, "x": 1, "y": 2, "track": track})


def test_a_nan_confidence_is_published_as_0_not_nan() -> None:
    """``min(max(nan, 0), 1)`` is NaN: a confidence outside the documented [0, 1]."""
    p = codec.PersonOut(
        x=1.0, y=2.0, device="d", confidence=float("nan"), device_confidence=float("nan")
    )
    m = p.as_map()
    assert m["confidence"] == 0.0 and m["device_confidence"] == 0.0
    assert codec.PersonOut(x=0.0, y=0.0, confidence=float("inf")).as_map()["confidence"] == 1.0
