"""Recording format rgbw.recording/1: round trip and a table of malformed inputs."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import msgpack
import numpy as np
import pytest

from rgbw_service.errors import RecordingError
from rgbw_service.recording import Recording, RecordingWriter
from rgbw_service.site.default import default_site
from rgbw_service.wire import FgFrame, RssSample, encode, keys


def _write(directory: Path) -> list[FgFrame | RssSample]:
    rng = np.random.default_rng(0)
    site = default_site()
    msgs: list[FgFrame | RssSample] = []
    with RecordingWriter(directory, site) as w:
        for k in range(5):
            t = 1_000 + 66 * k
            f = FgFrame(t=t, camera="cam0", mask=rng.random((120, 160)) > 0.7)
            s = RssSample(t=t + 10, device="aa:bb:cc", rss={"A1": -60.0 - k, "A3": -71.0})
            w.write(f)
            w.write(s)
            w.write_truth(t, 0, 1.0 + k, 2.0, "aa:bb:cc")
            w.write_truth(t, 1, 3.0, 4.0 - k / 10, None)
            msgs += [f, s]
    return msgs


def test_round_trip(tmp_path: Path) -> None:
    msgs = _write(tmp_path)
    rec = Recording(tmp_path)
    assert rec.site == default_site()
    got = list(rec.messages())
    assert [i for i, _, _ in got] == list(range(10))
    for (_, key, m), orig in zip(got, msgs, strict=True):
        if isinstance(orig, FgFrame):
            assert isinstance(m, FgFrame) and key == keys.fg("lab", "cam0")
            assert m.t == orig.t and np.array_equal(m.mask, orig.mask)
        else:
            assert m == orig and key == keys.rss("lab", "aa:bb:cc")
    frames = list(rec.truth_frames())
    assert [f.t for f in frames] == [1000 + 66 * k for k in range(5)]
    assert frames[2].device == ("aa:bb:cc", None)
    assert np.allclose(frames[2].xy, [[3.0, 2.0], [3.0, 3.8]])
    assert (tmp_path / "truth.csv").read_text().splitlines()[0] == "t,person,x,y,device"


def test_raw_records_are_copied_verbatim(tmp_path: Path) -> None:
    site = default_site()
    payload = encode(RssSample(t=5, device="d", rss={"A1": -50.0}))
    with RecordingWriter(tmp_path, site, truth=False) as w:
        w.write_raw(keys.rss("lab", "d"), 5, payload)
    data = (tmp_path / "stream.msgpack").read_bytes()
    assert data == msgpack.packb([keys.rss("lab", "d"), msgpack.unpackb(payload)])
    assert data.endswith(payload)


def test_writer_refuses_time_going_backwards(tmp_path: Path) -> None:
    with RecordingWriter(tmp_path, default_site()) as w:
        w.write(RssSample(t=10, device="d", rss={"A1": -50.0}))
        with pytest.raises(RecordingError, match="before the previous"):
            w.write(RssSample(t=9, device="d", rss={"A1": -50.0}))


def _stream(tmp_path: Path, data: bytes) -> Path:
    _write(tmp_path)
    (tmp_path / "stream.msgpack").write_bytes(data)
    return tmp_path


def _rec(key: str, payload: object) -> bytes:
    return bytes(msgpack.packb([key, payload], use_bin_type=True))


GOOD = _rec("rgbw/lab/rss/d", {"t": 5, "device": "d", "rss": {"A1": -50.0}})

MALFORMED_STREAMS: list[tuple[str, bytes, str]] = [
    ("truncated", GOOD + GOOD[:-3], "record 1: truncated"),
    ("not an array", GOOD + msgpack.packb({"a": 1}), "record 1: expected an array"),
    ("wrong length", GOOD + msgpack.packb(["k", {}, 3]), "expected an array [key, payload]"),
    ("key not str", msgpack.packb([5, {"t": 1}]), "record 0: key: expected a string"),
    ("payload not map", msgpack.packb(["k", [1]]), "record 0: payload: expected a map"),
    (
        "time backwards",
        _rec("rgbw/lab/rss/d", {"t": 9, "device": "d", "rss": {"A1": -5}}) + GOOD,
        "record 1: t=5 is before",
    ),
    ("unknown key", _rec("rgbw/lab/xyz", {"t": 1}), "record 0: key: expected"),
    (
        "other site",
        _rec("rgbw/shop/rss/d", {"t": 1, "device": "d", "rss": {"A1": -5}}),
        "site 'shop' is not this recording's 'lab'",
    ),
    (
        "device mismatch",
        _rec("rgbw/lab/rss/e", {"t": 1, "device": "d", "rss": {"A1": -5}}),
        "device: 'd' does not match the key",
    ),
    (
        "bad mask",
        _rec(
            "rgbw/lab/cam/cam0/fg",
            {"t": 1, "camera": "cam0", "width": 4, "height": 4, "mask": b"\x00"},
        ),
        "record 0: mask: expected 2 bytes",
    ),
]


@pytest.mark.parametrize(("name", "data", "reason"), MALFORMED_STREAMS)
def test_malformed_stream_names_the_record(
    tmp_path: Path, name: str, data: bytes, reason: str
) -> None:
    rec = Recording(_stream(tmp_path, data))
    seen = []
    with pytest.raises(RecordingError) as err:
        for i, _, _ in rec.messages():
            seen.append(i)
    assert reason in str(err.value), name
    # Records before the bad one were delivered whole; nothing after it.
    assert seen == list(range(len(seen)))


def _truth(tmp_path: Path, text: str) -> Recording:
    _write(tmp_path)
    (tmp_path / "truth.csv").write_text(text)
    return Recording(tmp_path)


MALFORMED_TRUTH = [
    ("t,person,x,y\n", "header: expected t,person,x,y,device"),
    ("", "header: expected"),
    ("t,person,x,y,device\n1,0,1.0,2.0\n", "line 2: expected 5 fields, got 4"),
    ("t,person,x,y,device\n1,zero,1.0,2.0,\n", "line 2: invalid literal"),
    ("t,person,x,y,device\n1,0,nan,2.0,\n", "line 2: x, y must be finite"),
    ("t,person,x,y,device\n5,0,1,2,\n4,0,1,2,\n", "line 3: t=4 before t=5"),
]


@pytest.mark.parametrize(("text", "reason"), MALFORMED_TRUTH)
def test_malformed_truth_names_the_line(tmp_path: Path, text: str, reason: str) -> None:
    with pytest.raises(RecordingError) as err:
        list(_truth(tmp_path, text).truth_rows())
    assert reason in str(err.value)


@pytest.mark.parametrize(
    ("breaker", "reason"),
    [
        (lambda p: (p / "stream.msgpack").unlink(), "stream.msgpack is missing"),
        (lambda p: (p / "site.json").unlink(), "cannot read the site file"),
        (lambda p: (p / "site.json").write_text("{}"), "schema: field required"),
    ],
)
def test_broken_directories(tmp_path: Path, breaker: Callable[[Path], None], reason: str) -> None:
    _write(tmp_path)
    breaker(tmp_path)
    with pytest.raises(RecordingError) as err:
        Recording(tmp_path)
    assert reason in str(err.value)


def test_not_a_directory(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="not a directory"):
        Recording(tmp_path / "nope")
