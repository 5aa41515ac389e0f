"""A gateway's and a camera vendor's view of rgbw-serve's inputs (docs/protocol.md, *Inputs*).

Every payload here is built by hand with plain ``msgpack`` (or byte by byte, as the C sketch of
the protocol page does) and put with plain ``zenoh`` into a real daemon (the in-process
:class:`Service` behind a :class:`ServeNode`, on loopback, multicast scouting off). Nothing of
rgbw's codec is used on the publishing side: what is checked is the documented contract.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np
import pytest
import zenoh

from rgbw_service.errors import PayloadError
from rgbw_service.serve.node import ServeNode
from rgbw_service.serve.service import Service
from rgbw_service.site.default import default_site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.transport import ZenohPublisher, build_config, free_port, loopback_settings
from rgbw_service.wire import codec
from rgbw_service.wire.codec import Message, PersonOut, RssSample

SITE = "lab"  # default_site(): camera cam0 of 160×120, antennas A1..A4
FG = "rgbw/lab/cam/cam0/fg"
W, H = 160, 120
MSGPACK = zenoh.Encoding("application/msgpack")


def wall_ms() -> int:
    return time.time_ns() // 1_000_000


def wait_for(cond: Callable[[], object], timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError("timed out")
        time.sleep(0.005)


class Capture:
    """An engine that keeps the bundles it is given and locates nobody."""

    def __init__(self) -> None:
        self.seen: list[FrameBundle] = []

    def process(self, frame: FrameBundle) -> list[PersonOut]:
        self.seen.append(frame)
        return []

    def bundle(self, t: int) -> FrameBundle:
        wait_for(lambda: any(b.t == t for b in self.seen))
        return next(b for b in self.seen if b.t == t)


@dataclass
class Daemon:
    svc: Service
    node: ServeNode
    engine: Capture
    gw: zenoh.Session  # the gateway's / camera's session
    lbs: zenoh.Session  # someone asking for status and liveliness
    marks: set[int] = field(default_factory=set)  # t of the marks the fuser decided on
    sent: int = 0

    def counters(self) -> dict[str, int]:
        return {k: v for k, v in self.svc.snapshot()["counters"].items() if v}

    def put(self, key: str, payload: Any, encoding: zenoh.Encoding | None = MSGPACK) -> None:
        data = payload if isinstance(payload, bytes) else msgpack.packb(payload)
        if encoding is None:
            self.gw.put(key, data)
        else:
            self.gw.put(key, data, encoding=encoding)

    def settle(self, counter: str, n: int) -> dict[str, int]:
        """Wait until ``counter`` reaches ``n``; the counters then."""
        wait_for(lambda: self.counters().get(counter, 0) >= n)
        return self.counters()

    def mark(self) -> dict[str, int]:
        """Put a good sample after every RSS sample sent so far and wait until the fuser has
        decided on it (one session's puts on one subscriber arrive in order, and one thread
        takes them in): the counters then hold the fate of every earlier sample."""
        self.sent += 1
        t = wall_ms() + self.sent
        self.put("rgbw/lab/rss/mark", rss_map(t, "mark", {"A4": -80.0}))
        wait_for(lambda: t in self.marks)
        return self.counters()


def rss_map(t: Any, device: Any, rss: Any, **extra: Any) -> dict[str, Any]:
    return {"t": t, "device": device, "rss": rss, **extra}


def fg_map(t: Any, mask: Any = None, **extra: Any) -> dict[str, Any]:
    out: dict[str, Any] = {"t": t, "camera": "cam0", "width": W, "height": H}
    out["mask"] = bytes(W * H // 8) if mask is None else mask
    return {**out, **extra}


@pytest.fixture
def daemon() -> Iterator[Daemon]:
    port = free_port()
    # the gateway as the protocol page says: a client, multicast scouting off
    client = loopback_settings(connect=[port]).model_copy(update={"mode": "client", "listen": ()})
    with (
        zenoh.open(build_config(loopback_settings(listen=port))) as serve,
        zenoh.open(build_config(client)) as gw,
        zenoh.open(build_config(loopback_settings(connect=[port]))) as lbs,
    ):
        engine = Capture()
        svc = Service(
            default_site(), engine, ZenohPublisher(serve), wait_ms=20, adaptive_wait=False
        )
        node = ServeNode(serve, svc, ident="qa1")
        d = Daemon(svc, node, engine, gw, lbs)
        push = svc.fuser.push

        def noting_marks(msg: Message, arrival_ms: int) -> list[FrameBundle]:
            out = push(msg, arrival_ms)
            if isinstance(msg, RssSample) and msg.device == "mark":
                d.marks.add(msg.t)
            return out

        svc.fuser.push = noting_marks  # type: ignore[method-assign]
        svc.start()
        try:
            for key in (FG, "rgbw/lab/rss/probe"):  # the daemon's subscribers are known
                probe = gw.declare_publisher(key)
                wait_for(lambda p=probe: p.matching_status.matching)
                probe.undeclare()
            yield d
        finally:
            svc.stop()
            node.close()


def pack_sample_like_the_c_sketch(t_ms: int, dev: str, ant: str, dbm: float) -> bytes:
    """``pack_sample`` of docs/protocol.md, byte for byte."""
    b = bytearray([0x83, 0xA1]) + b"t" + bytes([0xCF]) + struct.pack(">Q", t_ms)
    b += bytes([0xA6]) + b"device" + bytes([0xA0 | len(dev)]) + dev.encode()
    b += bytes([0xA3]) + b"rss" + bytes([0x81, 0xA0 | len(ant)]) + ant.encode()
    b += bytes([0xCB]) + struct.pack(">d", dbm)
    return bytes(b)


def test_the_c_sketchs_bytes_are_taken_in_and_used(daemon: Daemon) -> None:
    dev = "a4:5e:60:0d:12:9f-" + "x" * 13  # 31 characters, the sketch's longest
    t = wall_ms()
    data = pack_sample_like_the_c_sketch(t - 20, dev, "A1", -61.5)
    assert len(data) == 97 - 29  # the antenna id here has 2 characters, not 31
    assert len(pack_sample_like_the_c_sketch(t, dev, "A" * 31, -61.5)) == 97
    daemon.put(f"rgbw/lab/rss/{dev}", data)
    daemon.settle("rss_received", 1)
    daemon.put(FG, fg_map(t))
    b = daemon.engine.bundle(t)
    assert b.rss == (RssSample(t=t - 20, device=dev, rss={"A1": -61.5}),)
    assert "invalid" not in daemon.counters()


def test_every_documented_valid_variant_is_taken_in_and_used(daemon: Daemon) -> None:
    t = wall_ms()
    sent = [
        # integer RSS (a msgpack int), float32 RSS, several antennas in one sample
        ("d-int", rss_map(t - 900, "d-int", {"A1": -70}), MSGPACK),
        ("d-f32", msgpack.packb(rss_map(t - 800, "d-f32", {"A2": -66.5}), use_single_float=True)),
        ("d-many", rss_map(t - 700, "d-many", {"A1": -50.25, "A2": -60, "A3": -120, "A4": 0})),
        # fields rgbw does not know are ignored, also nested ones and odd types
        ("d-extra", rss_map(t - 600, "d-extra", {"A3": -55.0}, seq=7, meta={"fw": [1, 2]})),
        # a MAC as a device id; no encoding at all; another encoding (readers do not depend on it)
        ("a4:5e:60:0d:12:9f", rss_map(t - 500, "a4:5e:60:0d:12:9f", {"A4": -75.0}), None),
        ("D_1.x", rss_map(t - 400, "D_1.x", {"A1": -80.0}), zenoh.Encoding("text/plain")),
    ]
    for dev, payload, *enc in sent:
        daemon.put(f"rgbw/lab/rss/{dev}", payload, *enc)
    daemon.settle("rss_received", len(sent))
    daemon.put(FG, fg_map(t, extra_field="ignored", exposure=1.5))
    b = daemon.engine.bundle(t)
    got = {s.device: dict(s.rss) for s in b.rss}
    assert got == {
        "d-int": {"A1": -70.0},
        "d-f32": {"A2": -66.5},
        "d-many": {"A1": -50.25, "A2": -60.0, "A3": -120.0, "A4": 0.0},
        "d-extra": {"A3": -55.0},
        "a4:5e:60:0d:12:9f": {"A4": -75.0},
        "D_1.x": {"A1": -80.0},
    }
    assert all(isinstance(v, float) for s in b.rss for v in s.rss.values())
    c = daemon.counters()
    assert "invalid" not in c and "rejected_readings" not in c
    assert c["frames_received"] == 1


def test_the_mask_is_row_major_with_the_first_pixel_in_the_top_bit(daemon: Daemon) -> None:
    want = np.zeros((H, W), dtype=bool)
    want[0, 0] = True  # top-left: the most significant bit of byte 0
    want[0, 9] = True  # byte 1, second bit from the top
    want[1, 0] = True  # row 1 starts at bit 160 = byte 20
    want[H - 1, W - 1] = True  # the last bit of the last byte
    raw = bytearray(W * H // 8)
    raw[0] = 0b1000_0000
    raw[1] = 0b0100_0000
    raw[20] = 0b1000_0000
    raw[-1] = 0b0000_0001
    t = wall_ms()
    daemon.put(FG, fg_map(t, bytes(raw)))
    b = daemon.engine.bundle(t)
    assert b.camera == "cam0" and b.mask.shape == (H, W)
    assert np.array_equal(b.mask, want)


def test_invalid_messages_are_dropped_and_counted_by_the_field_at_fault(daemon: Daemon) -> None:
    t = wall_ms()
    good_rss = rss_map(t, "dev1", {"A1": -60.0})
    R = "rgbw/lab/rss/dev1"
    cases: list[tuple[str, str, Any]] = [
        # not one msgpack map: garbage, an array (a batch: not in the contract), trailing bytes
        ("payload", R, b"\x00not msgpack"),
        ("payload", R, msgpack.packb([good_rss, good_rss])),
        ("payload", R, msgpack.packb(good_rss) + b"\xc0"),
        ("payload", R, b""),
        # t: missing, float, negative, bool, above 2**63 - 1
        ("t", R, {k: v for k, v in good_rss.items() if k != "t"}),
        ("t", R, {**good_rss, "t": float(t)}),
        ("t", R, {**good_rss, "t": -1}),
        ("t", R, {**good_rss, "t": True}),
        ("t", R, {**good_rss, "t": 2**63}),
        # device: missing, not the key's, "dev1\n" (not taken for dev1), not a string
        ("device", R, {k: v for k, v in good_rss.items() if k != "device"}),
        ("device", R, {**good_rss, "device": "dev2"}),
        ("device", R, {**good_rss, "device": "dev1\n"}),
        ("device", R, {**good_rss, "device": 1}),
        # a key chunk Zenoh takes but the protocol's identifiers do not
        ("device", "rgbw/lab/rss/-dev", rss_map(t, "-dev", {"A1": -60.0})),
        ("device", "rgbw/lab/rss/dév", rss_map(t, "dév", {"A1": -60.0})),
        # rss: missing, not a map, empty, a value that is not a number, an antenna id not a str
        ("rss", R, {k: v for k, v in good_rss.items() if k != "rss"}),
        ("rss", R, {**good_rss, "rss": [-60.0]}),
        ("rss", R, {**good_rss, "rss": {}}),
        ("rss", R, {**good_rss, "rss": {"A1": "-60"}}),
        ("rss", R, {**good_rss, "rss": {"A1": None}}),
        ("rss", R, {**good_rss, "rss": {1: -60.0}}),
        # masks
        ("camera", FG, {k: v for k, v in fg_map(t).items() if k != "camera"}),
        ("camera", FG, fg_map(t, camera="cam1")),
        ("camera", "rgbw/lab/cam/.cam/fg", fg_map(t, camera=".cam")),
        ("t", FG, fg_map(t + 0.5)),
        ("width", FG, fg_map(t, width=0)),
        ("width", FG, fg_map(t, width="160")),
        ("width", FG, fg_map(t, width=8193)),
        ("height", FG, fg_map(t, height=0)),
        ("height", FG, fg_map(t, height=8193)),
        ("height", FG, {k: v for k, v in fg_map(t).items() if k != "height"}),
        ("mask", FG, {k: v for k, v in fg_map(t).items() if k != "mask"}),
        ("mask", FG, fg_map(t, bytes(W * H // 8 - 1))),
        ("mask", FG, fg_map(t, list(bytes(W * H // 8)))),
        # a valid mask of another size than the site's camera
        ("mask", FG, fg_map(t, bytes(W * H // 8), width=H, height=W)),
        ("mask", FG, fg_map(t, bytes(10), width=8, height=10)),
    ]
    for _, key, payload in cases:
        daemon.put(key, payload)
    daemon.settle("invalid", len(cases))  # masks and samples: two subscribers, any order
    c = daemon.mark()
    want: dict[str, int] = {}
    for fld, _, _ in cases:
        want[f"invalid:{fld}"] = want.get(f"invalid:{fld}", 0) + 1
    got = {k: v for k, v in c.items() if k.startswith("invalid:")}
    assert got == want
    assert c["invalid"] == len(cases)
    assert c["rss_received"] == 1 and "frames_received" not in c  # only the mark was taken
    assert "ingest_errors" not in c


def test_implausible_readings_are_left_out_and_counted_by_reason(daemon: Daemon) -> None:
    t = wall_ms()
    R = "rgbw/lab/rss/dev1"
    daemon.put(R, rss_map(t - 50, "dev1", {"A1": math.nan, "A2": -60.0}))
    daemon.put(R, rss_map(t - 40, "dev1", {"A1": math.inf, "A2": -121, "A3": 0.5, "A4": -61}))
    daemon.put(R, rss_map(t - 30, "dev1", {"A9": -60.0, "A2": -62}))
    # a gateway's single reading that is unusable: the sample is refused, the reading counted
    daemon.put(R, rss_map(t - 20, "dev1", {"A1": -math.inf}))
    daemon.put(R, rss_map(t - 10, "dev1", {"a1": -60.0}))
    c = daemon.mark()
    assert {k: v for k, v in c.items() if k.startswith(("rejected", "invalid"))} == {
        "rejected_readings": 7,
        "rejected_reading:not_finite": 3,
        "rejected_reading:out_of_range": 2,
        "rejected_reading:unknown_antenna": 2,
        "invalid": 2,
        "invalid:rss": 2,
    }
    daemon.put(FG, fg_map(t))
    b = daemon.engine.bundle(t)
    assert [dict(s.rss) for s in b.rss if s.device == "dev1"] == [
        {"A2": -60.0},
        {"A4": -61.0},
        {"A2": -62.0},
    ]


def test_readings_of_one_advertisement_merge_and_repeats_are_dropped(daemon: Daemon) -> None:
    t = wall_ms()
    R = "rgbw/lab/rss/dev1"
    gw2 = daemon.lbs  # a second gateway, its own session
    daemon.put(R, rss_map(t - 100, "dev1", {"A1": -60.0}))
    gw2.put(R, msgpack.packb(rss_map(t - 100, "dev1", {"A2": -70.0})), encoding=MSGPACK)
    daemon.settle("fuser:merged_rss", 1)
    daemon.put(R, rss_map(t - 100, "dev1", {"A1": -99.0}))  # a retried put: first value kept
    daemon.put(R, rss_map(t - 100, "dev1", {"A1": -98.0, "A3": -80.0}))  # one new reading
    c = daemon.mark()
    assert c["fuser:rss"] == 3 + 1  # the mark too
    assert c["fuser:merged_rss"] == 2
    assert c["fuser:duplicate_rss"] == 1
    assert c["fuser:duplicate_readings"] == 1
    daemon.put(FG, fg_map(t))
    b = daemon.engine.bundle(t)
    assert [dict(s.rss) for s in b.rss if s.device == "dev1"] == [
        {"A1": -60.0, "A2": -70.0, "A3": -80.0}
    ]
    daemon.put(FG, fg_map(t))  # the same camera and t again
    assert daemon.settle("fuser:duplicate_frames", 1)["fuser:released_frames"] == 1


def test_clock_rules_ahead_of_and_behind_the_camera(daemon: Daemon) -> None:
    t = wall_ms()
    daemon.put(FG, fg_map(t))
    daemon.engine.bundle(t)  # released: the camera's time is known
    R = "rgbw/lab/rss/dev1"
    daemon.put(R, rss_map(t + 30_000, "dev1", {"A1": -60.0}))  # a clock 30 s ahead
    daemon.put(R, rss_map(2**63 - 1, "dev1", {"A2": -60.0}))  # the largest t
    daemon.put(R, rss_map(t + 5_000, "dev1", {"A3": -60.0}))  # ahead, within --skew-ms
    daemon.put(R, rss_map(t - 60_000, "dev1", {"A1": -60.0}))  # a minute behind
    daemon.put(R, rss_map(t - 100, "dev1", {"A4": -60.0}))  # in the window of a frame done
    c = daemon.mark()
    assert c["fuser:future_rss"] == 2
    assert c["fuser:expired_rss"] == 1
    assert c["fuser:late_rss"] == 1
    assert c["fuser:rss"] == 2 + 1  # the one 5 s ahead, the late one, the mark
    assert c["rss_received"] == 5 + 1  # all passed the layout checks
    # the status names whose clock is off: dev1, its four samples by reason, and the offset
    # of the newest (the late one: ~100 ms behind the camera's time)
    [reply] = list(daemon.lbs.get("rgbw/lab/status/**", timeout=5.0))
    assert reply.ok is not None
    [row] = msgpack.unpackb(reply.ok.payload.to_bytes())["rss_clock_suspects"]
    assert row["device"] == "dev1" and row["samples"] == 4
    assert (row["future"], row["expired"], row["late"]) == (2, 1, 1)
    assert -10_000 < row["offset_ms"] < 0 and 0 <= row["last_ms_ago"] < 60_000
    daemon.put(FG, fg_map(t - 500))  # older than the frame processed, within --skew-ms
    assert daemon.settle("fuser:late_frames", 1).get("fuser:clock_steps", 0) == 0
    daemon.put(FG, fg_map(t - 60_000))  # the camera's clock stepped back a minute
    daemon.engine.bundle(t - 60_000)
    assert daemon.counters()["fuser:clock_steps"] == 1


def test_a_sample_dropped_as_future_is_not_a_duplicate_when_sent_again(daemon: Daemon) -> None:
    t = wall_ms()
    daemon.put(FG, fg_map(t))
    daemon.engine.bundle(t)
    R = "rgbw/lab/rss/dev1"
    early = rss_map(t + 15_000, "dev1", {"A1": -60.0})
    daemon.put(R, early)
    daemon.settle("fuser:future_rss", 1)
    daemon.put(FG, fg_map(wall_ms() + 7_000))  # the camera's clock 7 s on: within --skew-ms
    daemon.settle("fuser:frames", 2)
    daemon.put(R, early)  # now 8 s or less ahead of the camera: to be taken in
    c = daemon.mark()
    assert c.get("fuser:duplicate_rss", 0) == 0
    assert c["fuser:future_rss"] == 1  # only the first time


def test_presence_and_status_of_the_daemon(daemon: Daemon) -> None:
    daemon.put("rgbw/lab/rss/dev1", rss_map(wall_ms(), "dev1", {"A1": -60.0, "A9": -60.0}))
    daemon.put("rgbw/lab/rss/dev1", b"\xc1")
    daemon.mark()
    alive = list(daemon.lbs.liveliness().get("rgbw/lab/alive/**", timeout=5.0))
    assert [str(a.ok.key_expr) for a in alive if a.ok] == ["rgbw/lab/alive/serve/qa1"]
    [reply] = list(daemon.lbs.get("rgbw/lab/status/**", timeout=5.0))
    assert reply.ok is not None
    assert str(reply.ok.key_expr) == "rgbw/lab/status/serve/qa1"
    assert str(reply.ok.encoding) == "application/msgpack"
    body = msgpack.unpackb(reply.ok.payload.to_bytes())
    assert {"t", "site", "role", "id", "uptime_s", "health", "counters", "rss_delay_ms"} <= set(
        body
    )
    assert "cpu_s" in body
    assert (body["site"], body["role"], body["id"], body["health"]) == ("lab", "serve", "qa1", "ok")
    assert isinstance(body["t"], int) and abs(body["t"] - wall_ms()) < 60_000
    assert body["rss_delay_ms"] is None and "latency_ms" not in body  # before the first frame
    counters = body["counters"]
    assert counters["rss_received"] == 2
    assert counters["rejected_reading:unknown_antenna"] == 1
    assert counters["invalid:payload"] == 1 and counters["invalid"] == 1
    daemon.node.close()
    wait_for(
        lambda: (
            not [a for a in daemon.lbs.liveliness().get("rgbw/lab/alive/**", timeout=2.0) if a.ok]
        )
    )


def test_too_deep_a_payload_is_refused_with_a_reason() -> None:
    # msgpack's nesting-limit error has no text: the reason was an empty "()" in the log line
    with pytest.raises(PayloadError, match=r"^payload: not a msgpack object \(\w+"):
        codec.decode_rss(b"\x91" * 100_000)


def test_frames_of_another_camera_are_counted_whatever_their_size(daemon: Daemon) -> None:
    daemon.put(
        "rgbw/lab/cam/cam9/fg", fg_map(wall_ms(), bytes(10), camera="cam9", width=8, height=10)
    )
    c = daemon.settle("fuser:other_camera_frames", 1)
    assert c["frames_received"] == 1 and "invalid" not in c
