"""Wire payloads and key expressions."""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from rgbw_service.errors import PayloadError
from rgbw_service.wire import FgFrame, RssSample, codec, decode_fg, decode_rss, encode, keys


@settings(max_examples=40, deadline=None)
@given(mask=arrays(bool, st.tuples(st.integers(1, 40), st.integers(1, 40))))
def test_fg_round_trip_any_shape(mask: np.ndarray) -> None:
    f = FgFrame(t=1_700_000_000_123, camera="cam0", mask=mask)
    back = decode_fg(encode(f))
    assert back.t == f.t and back.camera == "cam0"
    assert back.mask.dtype == bool and np.array_equal(back.mask, mask)


def test_fg_layout_is_packbits_big_endian_row_major() -> None:
    mask = np.zeros((2, 5), dtype=bool)
    mask[0, 0] = True  # first bit of the first byte: 0b1000_0000
    mask[1, 2] = True  # bit index 7 → last bit of the first byte
    p = msgpack.unpackb(encode(FgFrame(t=5, camera="c", mask=mask)), raw=False)
    assert p == {"t": 5, "camera": "c", "width": 5, "height": 2, "mask": bytes([0b1000_0001, 0])}


def test_rss_round_trip() -> None:
    s = RssSample(t=12, device="a4:5e:60:01:02:03", rss={"A1": -61.0, "A2": -75.5})
    back = decode_rss(encode(s))
    assert back == RssSample(t=12, device=s.device, rss={"A1": -61.0, "A2": -75.5})
    # Integers are numbers too; unknown extra fields are ignored (forward compatibility).
    raw = msgpack.packb({"t": 1, "device": "d", "rss": {"A1": -60}, "seq": 7})
    assert decode_rss(raw).rss == {"A1": -60.0}


GOOD_FG: dict[str, Any] = {"t": 1, "camera": "c", "width": 3, "height": 3, "mask": b"\x00\x00"}

BAD_PAYLOADS = [
    ("fg", b"\xc1", "not a msgpack object"),
    ("fg", msgpack.packb([1, 2]), "expected a msgpack map"),
    ("fg", {**GOOD_FG, "t": -1}, "t: expected an integer ≥ 0"),
    ("fg", {**GOOD_FG, "t": 1.5}, "t: expected an integer"),
    ("fg", {**GOOD_FG, "t": True}, "t: expected an integer"),
    ("fg", {k: v for k, v in GOOD_FG.items() if k != "mask"}, "mask: field required"),
    ("fg", {**GOOD_FG, "mask": b"\x00"}, "expected 2 bytes for a 3×3 mask, got 1"),
    ("fg", {**GOOD_FG, "mask": "abc"}, "mask: expected bin"),
    ("fg", {**GOOD_FG, "width": 0}, "width: expected an integer ≥ 1"),
    ("fg", {**GOOD_FG, "camera": "a/b"}, "camera: expected a key-expression chunk"),
    ("rss", {"t": 1, "device": "d", "rss": {}}, "rss: expected at least one antenna"),
    ("rss", {"t": 1, "device": "d", "rss": [1]}, "rss: expected a map"),
    ("rss", {"t": 1, "device": "d", "rss": {"A1": "x"}}, "rss.A1: expected a number"),
    ("rss", {"t": 1, "rss": {"A1": -50}}, "device: field required"),
    ("rss", {"t": 1, "device": "*", "rss": {"A1": -50}}, "device: expected a key-expression"),
]


@pytest.mark.parametrize(("kind", "payload", "reason"), BAD_PAYLOADS)
def test_malformed_payloads_name_the_field(kind: str, payload: Any, reason: str) -> None:
    with pytest.raises(PayloadError) as err:
        codec.decode(kind, payload)
    assert reason in str(err.value)


def test_split_rss_values_keeps_good_readings() -> None:
    s = RssSample(
        t=1,
        device="d",
        rss={"A1": -60.0, "A2": float("nan"), "A3": -130.0, "A9": -50.0, "A4": 3.0},
    )
    clean, bad = codec.split_rss_values(s, ["A1", "A2", "A3", "A4"])
    assert clean is not None and dict(clean.rss) == {"A1": -60.0}
    reasons = dict(bad)
    assert reasons["A9"] == "unknown antenna"
    assert "not a finite number" in reasons["A2"]
    assert "outside [-120, 0]" in reasons["A3"] and "outside" in reasons["A4"]
    none, bad2 = codec.split_rss_values(RssSample(1, "d", {"A9": -50.0}), ["A1"])
    assert none is None and bad2 == [("A9", "unknown antenna")]


def test_keys() -> None:
    assert keys.fg("lab", "cam0") == "rgbw/lab/cam/cam0/fg"
    assert keys.rss("lab", "AB:CD") == "rgbw/lab/rss/AB:CD"
    assert keys.inputs_all("lab") == ("rgbw/lab/cam/*/fg", "rgbw/lab/rss/*")
    assert keys.occupancy("lab") == "rgbw/lab/occupancy"
    assert keys.identity("lab", "d1") == "rgbw/lab/identity/d1"
    assert keys.state_identity("lab") == "rgbw/lab/state/identity/*"
    assert keys.status("lab", "serve", "n1") == "rgbw/lab/status/serve/n1"
    assert keys.alive("lab", "serve", "n1") == "rgbw/lab/alive/serve/n1"
    assert keys.parse_input("rgbw/lab/cam/cam0/fg") == keys.ParsedKey("fg", "lab", "cam0")
    assert keys.parse_input("rgbw/lab/rss/d1") == keys.ParsedKey("rss", "lab", "d1")
    for bad in ["rgbw/lab/rss", "rgbw/lab/cam/c/bg", "x/lab/rss/d", "rgbw/lab/rss/a/b"]:
        with pytest.raises(PayloadError):
            keys.parse_input(bad)
    for bad_chunk in ["", "a/b", "a*", "@x", "a?b", "a#", "a$b", "-a"]:
        with pytest.raises(PayloadError):
            keys.rss("lab", bad_chunk)
