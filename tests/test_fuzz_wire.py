"""Fuzzing the wire decoders: on any input they return a well-formed message or raise
PayloadError (never another exception), and encode → decode is the identity on valid payloads.

The strategies here are shared with ``test_fuzz_serve.py``, which feeds the same payloads to
the daemon's ingest path.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rgbw_service.errors import PayloadError
from rgbw_service.wire import codec, keys
from rgbw_service.wire.codec import FgFrame, PersonOut, RssSample

FAST = settings(max_examples=60, deadline=None)

# -- strategies -------------------------------------------------------------------------------
PACKABLE_INT = st.integers(-(2**63), 2**64 - 1)  # what msgpack can carry
HUGE_INT = st.integers(2**64, 10**400) | st.integers(-(10**400), -(2**63) - 1)
# (10**5000, more digits than Python prints, is in a regression test: hypothesis cannot show it)
FLOATS = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([1e308, -1e308, -0.0])
SCALAR = (
    st.none() | st.booleans() | PACKABLE_INT | FLOATS | st.text(max_size=8) | st.binary(max_size=8)
)
HASHABLE = SCALAR  # every msgpack scalar can be a map key (strict_map_key=False)


def structure(scalar: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """Random msgpack-like values: scalars, arrays and maps with any keys, a few levels deep."""
    return st.recursive(
        scalar,
        lambda kids: st.lists(kids, max_size=4) | st.dictionaries(HASHABLE, kids, max_size=4),
        max_leaves=8,
    )


ANY_PACKABLE = structure(SCALAR)
ANY_VALUE = structure(SCALAR | HUGE_INT)  # also what only an already-unpacked map can hold

BAD_IDS = [
    "",
    "a/b",
    "*",
    "$",
    "dev\n",
    "-dev",
    "x" * 10_000 + "/",
    "dév",
    b"\xff\xfe",
    b"dev",
    7,
    None,
]
"""Device and camera ids none of which is valid."""
EXTREME = [
    -1,
    -(2**63),
    2**63,
    2**64 - 1,
    2**64,
    10**400,
    0.0,
    1.5,
    math.nan,
    math.inf,
    -math.inf,
    1e308,
    -1e308,
    True,
    None,
    "",
    "1",
    b"",
    b"\xff",
    [],
    {},
    [1, 2],
    {"a": 1},
    *BAD_IDS,
]
"""Values to put in place of any field."""

CHUNK = st.from_regex(r"[A-Za-z0-9_][A-Za-z0-9_.:\-]{0,15}", fullmatch=True)
T = st.integers(0, codec.T_MAX)


def valid_payloads() -> dict[str, dict[str, Any]]:
    """One valid payload of each kind, built with the codec's own encoders."""
    person = PersonOut(1.5, 2.5, track=3, device="aa:bb", confidence=0.5, error_m=0.4)
    return {
        "fg": codec.fg_payload(FgFrame(1_700_000_000_000, "cam0", np.eye(3, 5, dtype=bool))),
        "rss": codec.rss_payload(RssSample(1_700_000_000_000, "aa:bb", {"A1": -60.0, "A2": -70.5})),
        # a Zenoh gateway's put: one reading of one antenna
        "gateway": codec.rss_payload(RssSample(1_700_000_000_000, "aa:bb", {"A3": -81.0})),
        "occupancy": codec.occupancy_payload(
            1_700_000_000_000, 1_700_000_000_050, [person, PersonOut(4.0, 1.0)]
        ),
        "identity": codec.identity_payload(
            1_700_000_000_000,
            1_700_000_000_050,
            PersonOut(1.5, 2.5, track=3, device="aa:bb", device_confidence=0.25),
        ),
    }


DECODERS: dict[str, Callable[[Any], Any]] = {
    "fg": codec.decode_fg,
    "rss": codec.decode_rss,
    "gateway": codec.decode_rss,
    "occupancy": codec.decode_occupancy,
    "identity": codec.decode_identity,
}


def _nested_paths(payload: dict[str, Any]) -> list[tuple[Any, ...]]:
    """The paths of the fields of a payload, also inside ``rss`` and ``people``."""
    paths: list[tuple[Any, ...]] = [(k,) for k in payload]
    for k, v in payload.items():
        if isinstance(v, dict):
            paths += [(k, kk) for kk in v]
        if isinstance(v, list):
            paths += [(k, i) for i in range(len(v))]
            paths += [(k, i, kk) for i, p in enumerate(v) if isinstance(p, dict) for kk in p]
    return paths


def _set(payload: Any, path: tuple[Any, ...], value: Any, drop: bool) -> None:
    for step in path[:-1]:
        payload = payload[step]
    if drop:
        del payload[path[-1]]
    else:
        payload[path[-1]] = value


@st.composite
def mutated(draw: st.DrawFn, kind: str | None = None) -> tuple[str, Any]:
    """A valid payload of ``kind`` (any when None) with one to three fields dropped, retyped or
    set to extreme values; also a mask of another size than its width × height say."""
    kind = kind or draw(st.sampled_from(sorted(DECODERS)))
    payload = valid_payloads()[kind]
    for _ in range(draw(st.integers(1, 3))):
        paths = _nested_paths(payload)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        how = draw(st.sampled_from(["drop", "extreme", "any", "mask"]))
        if how == "mask" and kind == "fg":
            w, h = draw(st.sampled_from([(0, 1), (1, 0), (8192, 8192), (8193, 1), (2**32, 1)]))
            n = draw(st.sampled_from([0, 1, (w * h + 7) // 8 if w * h < 2**20 else 3]))
            payload.update(width=w, height=h, mask=bytes(n))
            continue
        # (a copy: later steps may edit what this one put in)
        value = draw(ANY_VALUE) if how == "any" else copy.deepcopy(draw(st.sampled_from(EXTREME)))
        _set(payload, path, value, drop=how == "drop")
    return kind, payload


def _packed(payload: Any) -> bytes | None:
    """msgpack bytes of ``payload`` (None: msgpack cannot carry it, e.g. an int beyond 64 bits)."""
    try:
        return codec.pack(payload)
    except (OverflowError, TypeError, ValueError):
        return None


def check_decoded(kind: str, msg: Any) -> None:
    """What a decoder returns follows the documented layout (docs/protocol.md)."""
    if kind == "fg":
        assert isinstance(msg, FgFrame) and keys.is_chunk(msg.camera)
        assert 0 <= msg.t <= codec.T_MAX and msg.mask.dtype == bool and msg.mask.ndim == 2
        assert min(msg.mask.shape) >= 1 and max(msg.mask.shape) <= codec.MAX_MASK_SIDE
    elif kind in ("rss", "gateway"):
        assert isinstance(msg, RssSample) and keys.is_chunk(msg.device)
        assert 0 <= msg.t <= codec.T_MAX and msg.rss
        assert all(isinstance(a, str) and type(v) is float for a, v in msg.rss.items())
    else:
        t, published, people = msg
        assert 0 <= t <= codec.T_MAX and 0 <= published <= codec.T_MAX
        for p in people if kind == "occupancy" else [people]:
            assert isinstance(p, PersonOut)
            assert all(type(v) is float for v in (p.x, p.y, p.confidence, p.error_m))
            assert p.track is None or type(p.track) is int
            assert p.device is None or keys.is_chunk(p.device)
            assert p.device_confidence is None or type(p.device_confidence) is float
        if kind == "identity":
            assert people.device is not None


def decodes_or_refuses(kind: str, payload: Any) -> Any:
    """Decode ``payload``; PayloadError is the one error allowed. Returns the message or None."""
    try:
        msg = DECODERS[kind](payload)
    except PayloadError as exc:
        assert str(exc).strip() and "\n" not in str(exc)
        return None
    check_decoded(kind, msg)
    return msg


# -- 1a: random bytes -------------------------------------------------------------------------
@FAST
@given(data=st.binary(max_size=64), kind=st.sampled_from(sorted(DECODERS)))
def test_random_bytes_are_decoded_or_refused(data: bytes, kind: str) -> None:
    decodes_or_refuses(kind, data)
    with pytest.raises(PayloadError):  # no kind but fg and rss
        codec.decode("occupancy", data)


@FAST
@given(prefix=st.sampled_from([b"\x85", b"\x83\xa1t", b"\xdf\xff\xff\xff\xff", b"\xdd", b"\x91"]))
def test_headers_that_promise_more_than_they_hold(prefix: bytes) -> None:
    for kind in DECODERS:
        assert decodes_or_refuses(kind, prefix * 3) is None


# -- 1b: valid msgpack of random structure ----------------------------------------------------
@FAST
@given(value=ANY_PACKABLE, kind=st.sampled_from(sorted(DECODERS)))
def test_random_msgpack_values_are_decoded_or_refused(value: Any, kind: str) -> None:
    data = codec.pack(value)
    decodes_or_refuses(kind, data)
    decodes_or_refuses(kind, codec.unpack(data))  # the map path of the recording reader


@FAST
@given(
    kind=st.sampled_from(sorted(DECODERS)),
    fields=st.dictionaries(
        st.sampled_from(["t", "published", "camera", "device", "width", "height", "mask", "rss"])
        | st.sampled_from(["people", "x", "y", "track", "confidence", "error_m"])
        | HASHABLE,
        ANY_VALUE,
        max_size=8,
    ),
)
def test_maps_of_the_known_fields_with_random_values(kind: str, fields: dict[Any, Any]) -> None:
    decodes_or_refuses(kind, fields)
    data = _packed(fields)
    if data is not None:
        decodes_or_refuses(kind, data)


# -- 1c: mutations of valid payloads ----------------------------------------------------------
@settings(max_examples=150, deadline=None)
@given(case=mutated())
def test_mutated_payloads_are_decoded_or_refused(case: tuple[str, Any]) -> None:
    kind, payload = case
    decodes_or_refuses(kind, payload)
    data = _packed(payload)
    if data is not None:
        decodes_or_refuses(kind, data)


@pytest.mark.parametrize("kind", sorted(DECODERS))
def test_every_single_field_dropped_or_replaced(kind: str) -> None:
    """The exhaustive version of the mutations: each field, each extreme value."""
    for path in _nested_paths(valid_payloads()[kind]):
        for value in [None, *EXTREME]:
            payload = valid_payloads()[kind]
            _set(payload, path, value, drop=value is None)
            decodes_or_refuses(kind, payload)
            data = _packed(payload)
            if data is not None:
                decodes_or_refuses(kind, data)


@pytest.mark.parametrize("value", BAD_IDS)
def test_bad_ids_are_refused_naming_the_field(value: Any) -> None:
    good = valid_payloads()
    for kind, field in [("fg", "camera"), ("rss", "device"), ("identity", "device")]:
        with pytest.raises(PayloadError, match=field):
            DECODERS[kind]({**good[kind], field: value})
    occ = good["occupancy"]
    if value is None:
        return  # a person without a device
    with pytest.raises(PayloadError, match=r"people\.0\.device"):
        codec.decode_occupancy({**occ, "people": [{**occ["people"][0], "device": value}]})


def test_a_10_kb_id_is_an_id() -> None:
    # docs/protocol.md sets no length limit on ids: 10 kB of letters is a valid device id
    s = RssSample(1, "x" * 10_000, {"A1": -50.0})
    assert codec.decode_rss(codec.encode(s)) == s


def test_non_utf8_bytes_in_a_str_field_are_refused() -> None:
    good = codec.pack(valid_payloads()["rss"])
    data = good.replace(b"\xa5aa:bb", b"\xa5\xff\xfe:bb")  # the device, as msgpack str
    assert data != good
    with pytest.raises(PayloadError, match="not a msgpack object"):
        codec.decode_rss(data)


@pytest.mark.parametrize(
    ("w", "h", "n", "field"),
    [
        (0, 1, 0, "width"),
        (1, 0, 0, "height"),
        (8193, 1, 1025, "width"),
        (2**32, 1, 1, "width"),
        (3, 3, 1, "mask"),
        (3, 3, 3, "mask"),
        (8192, 8192, 1, "mask"),
    ],
)
def test_mask_sizes_and_data_lengths(w: int, h: int, n: int, field: str) -> None:
    payload = {**valid_payloads()["fg"], "width": w, "height": h, "mask": bytes(n)}
    with pytest.raises(PayloadError, match=f"^{field}:"):
        codec.decode_fg(codec.pack(payload))


def test_the_largest_mask_decodes() -> None:
    side = codec.MAX_MASK_SIDE
    payload = {**valid_payloads()["fg"], "width": side, "height": side, "mask": bytes(side**2 // 8)}
    assert codec.decode_fg(codec.pack(payload)).mask.shape == (side, side)


@pytest.mark.parametrize("t", [-1, 2**63, 2**64 - 1, 1.5, 1.0, math.nan, True, "1"])
def test_bad_times_are_refused(t: Any) -> None:
    for kind in DECODERS:
        payload = valid_payloads()[kind]
        payload["t"] = t
        with pytest.raises(PayloadError, match=r"^t:"):
            DECODERS[kind](codec.pack(payload))


@pytest.mark.parametrize("v", [math.nan, math.inf, -math.inf, 1e308, -1e308, 2**64 - 1])
def test_implausible_rss_values_pass_the_layout_and_are_split_off(v: float) -> None:
    s = codec.decode_rss(codec.pack({"t": 1, "device": "d", "rss": {"A1": v, "A2": -50.0}}))
    clean, bad = codec.split_rss_values(s, ["A1", "A2"])
    assert clean is not None and clean.rss == {"A2": -50.0} and [a for a, _ in bad] == ["A1"]


# -- round trips ------------------------------------------------------------------------------
@FAST
@given(
    t=T,
    device=CHUNK,
    rss=st.dictionaries(CHUNK, st.floats(allow_nan=False), min_size=1, max_size=5),
)
def test_rss_round_trip_is_the_identity(t: int, device: str, rss: dict[str, float]) -> None:
    s = RssSample(t, device, rss)
    assert codec.decode_rss(codec.encode(s)) == s
    assert codec.decode("rss", codec.payload_of(s)) == s


@FAST
@given(
    t=T,
    camera=CHUNK,
    mask=st.integers(1, 24).flatmap(
        lambda h: st.integers(1, 24).flatmap(
            lambda w: st.lists(st.booleans(), min_size=h * w, max_size=h * w).map(
                lambda bits: np.array(bits, dtype=bool).reshape(h, w)
            )
        )
    ),
)
def test_fg_round_trip_is_the_identity(t: int, camera: str, mask: np.ndarray) -> None:
    back = codec.decode_fg(codec.encode(FgFrame(t, camera, mask)))
    assert (back.t, back.camera) == (t, camera) and np.array_equal(back.mask, mask)


FINITE = st.floats(allow_nan=False, allow_infinity=False)
SHARE = st.floats(0.0, 1.0)
PERSON = st.builds(
    PersonOut,
    x=FINITE,
    y=FINITE,
    track=st.none() | st.integers(0, 2**63 - 1),
    device=st.none() | CHUNK,
    confidence=SHARE,
    error_m=FINITE,
    device_confidence=st.none() | SHARE,
    more_devices=st.lists(st.tuples(CHUNK, SHARE), max_size=2, unique_by=lambda d: d[0]).map(tuple),
).filter(lambda p: not p.more_devices or p.device not in {None, *dict(p.more_devices)})


@FAST
@given(t=T, published=T, people=st.lists(PERSON, max_size=4))
def test_output_round_trips_are_the_identity(
    t: int, published: int, people: list[PersonOut]
) -> None:
    occ = codec.pack(codec.occupancy_payload(t, published, people))
    assert codec.decode_occupancy(occ) == (t, published, people)
    for p in people:
        if p.device is not None:
            ident = codec.pack(codec.identity_payload(t, published, p))
            assert codec.decode_identity(ident) == (t, published, p)
        for dev, conf in p.more_devices:  # a second device's payload: it at top level
            ident = codec.pack(codec.identity_payload(t, published, p, dev))
            _, _, back = codec.decode_identity(ident)
            assert (back.device, back.device_confidence) == (dev, conf)
            assert set(back.devices) == set(p.devices)


# -- regressions (found by the fuzzing above) -------------------------------------------------
def test_an_int_too_large_for_a_float_in_an_unpacked_rss_map_is_a_payload_error() -> None:
    # decode_rss takes already-unpacked maps too; float(10**400) raised OverflowError
    with pytest.raises(PayloadError, match=r"^rss\.A1: expected a number"):
        codec.decode_rss({"t": 1, "device": "d", "rss": {"A1": 10**400}})


@pytest.mark.parametrize(
    "payload",
    [
        {"t": 10**5000, "device": "d", "rss": {"A1": -50.0}},
        {"t": [10**5000], "device": "d", "rss": {"A1": -50.0}},
        {"t": 1, "device": "d", "rss": {"A1": 10**5000}},
        {"t": 1, "device": "d", "rss": {10**5000: -50.0}},
    ],
)
def test_an_int_of_more_digits_than_python_prints_is_a_payload_error(payload: Any) -> None:
    # the error message's f"{v}" raised ValueError (int max str digits, 4300)
    with pytest.raises(PayloadError, match=r"integer too long to print|integer of 16610 bits"):
        codec.decode_rss(payload)
    with pytest.raises(PayloadError, match=r"people\.0\.x: .* integer of 16610 bits"):
        codec.decode_occupancy({"t": 1, "published": 2, "people": [{"x": 10**5000, "y": 1}]})


def test_a_10_kb_value_is_shown_shortened_in_the_error() -> None:
    with pytest.raises(PayloadError) as err:
        codec.decode_rss({"t": 1, "device": "x" * 10_000 + "/", "rss": {"A1": -50.0}})
    assert len(str(err.value)) < 250 and str(err.value).endswith("...")


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("x", "1.5"),  # was 1.5
        ("y", True),  # was 1.0
        ("track", 1.7),  # was track 1
        ("track", "12"),  # was track 12
        ("track", b"12"),  # was track 12
        ("track", False),  # was track 0
        ("device", 5),  # was device "5"
        ("device", b"\xff\xfe"),  # was device "b'\\xff\\xfe'"
        ("device", "a/b"),  # not an id: no identity key can carry it
        ("confidence", "0.5"),
        ("error_m", [1]),
        ("device_confidence", "high"),
    ],
)
def test_output_decoders_refuse_fields_of_another_type(field: str, value: Any) -> None:
    good = valid_payloads()
    occ = good["occupancy"]
    person = {**occ["people"][0], field: value}
    with pytest.raises(PayloadError, match=rf"^people\.0\.{field}: expected"):
        codec.decode_occupancy(codec.pack({**occ, "people": [person]}))
    with pytest.raises(PayloadError, match=rf"^identity\.{field}: expected"):
        codec.decode_identity(codec.pack({**good["identity"], field: value}))


@pytest.mark.parametrize("drop", [True, False])
def test_an_identity_payload_without_a_device_is_refused(drop: bool) -> None:
    payload = valid_payloads()["identity"]
    if drop:
        del payload["device"]
    else:
        payload["device"] = None
    with pytest.raises(PayloadError, match=r"^identity\.device: expected a device id"):
        codec.decode_identity(codec.pack(payload))


def test_output_decoders_still_take_integers_and_the_older_optional_fields() -> None:
    occ = {"t": 1, "published": 2, "people": [{"x": 1, "y": 2, "track": None, "device": None}]}
    [p] = codec.decode_occupancy(codec.pack(occ))[2]
    assert (p.x, p.y, p.confidence, p.device_confidence) == (1.0, 2.0, 0.0, None)
    assert type(p.x) is float and math.isnan(p.error_m)


@pytest.mark.parametrize("t", [1.5, 1.0, math.nan, math.inf, "5", True, -1, 2**63])
def test_encoders_refuse_what_the_decoders_refuse_as_payload_errors(t: Any) -> None:
    # 1.5 was written as 1 and "5" as 5; NaN raised ValueError and inf OverflowError
    with pytest.raises(PayloadError, match=r"^t: expected UNIX ms"):
        codec.encode(FgFrame(t, "c", np.ones((2, 2), dtype=bool)))
    with pytest.raises(PayloadError, match=r"^t: expected UNIX ms"):
        codec.encode(RssSample(t, "d", {"A1": -50.0}))


def test_encoders_take_numpy_integers() -> None:
    s = RssSample(np.int64(12), "d", {"A1": np.float64(-50.0), "A2": np.int32(-60)})  # type: ignore[arg-type]
    assert codec.decode_rss(codec.encode(s)) == RssSample(12, "d", {"A1": -50.0, "A2": -60.0})


@pytest.mark.parametrize("v", ["x", None, True, np.bool_(True), [1]])
def test_rss_encoder_refuses_values_that_are_not_numbers(v: Any) -> None:
    # float("x") raised ValueError, float(None) TypeError; True was written as 1.0
    with pytest.raises(PayloadError, match=r"^rss\.A1: expected a number"):
        codec.encode(RssSample(1, "d", {"A1": v}))


def test_the_unpacker_error_without_text_still_says_why() -> None:
    with pytest.raises(PayloadError, match=r"not a msgpack object \(StackError\)"):
        codec.decode_rss(b"\x91" * 5000)


def test_msgpack_limit_on_declared_lengths_holds() -> None:
    # a 5-byte header declaring 4 G elements is refused before anything is allocated
    for header in (b"\xdd\xff\xff\xff\xff", b"\xdf\xff\xff\xff\xff", b"\xc6\xff\xff\xff\xff"):
        with pytest.raises(PayloadError, match="not a msgpack object"):
            codec.decode_fg(header)
    assert msgpack.unpackb(b"\x90") == []
