"""Presence and publishing over real Zenoh sessions on loopback."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
import zenoh

from rgbw_service.errors import InputError
from rgbw_service.transport import (
    MSGPACK,
    MemoryPublisher,
    Presence,
    Publisher,
    ZenohPublisher,
    build_config,
    free_port,
    loopback_settings,
)
from rgbw_service.wire.codec import unpack


@pytest.fixture
def pair() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    port = free_port()
    with (
        zenoh.open(build_config(loopback_settings(listen=port))) as a,
        zenoh.open(build_config(loopback_settings(connect=[port]))) as b,
    ):
        yield a, b


def wait_for(cond: object, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():  # type: ignore[operator]
        if time.monotonic() > deadline:
            raise AssertionError("timed out")
        time.sleep(0.01)


def test_presence_token_and_status_reply(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = pair
    counters = {"accepted": 3, "health": "ok"}
    alive = b.liveliness().declare_subscriber("rgbw/lab/alive/**", history=True)
    with Presence(
        a,
        site="lab",
        role="bridge",
        ident="b1",
        snapshot=lambda: dict(counters),
        clock=lambda: 12.5,
    ) as p:
        assert p.alive_key == "rgbw/lab/alive/bridge/b1"
        s = alive.recv()
        assert (str(s.key_expr), s.kind) == ("rgbw/lab/alive/bridge/b1", zenoh.SampleKind.PUT)
        counters["accepted"] = 4
        replies = list(b.get("rgbw/lab/status/**", timeout=5.0))
        assert len(replies) == 1 and replies[0].ok is not None
        ok = replies[0].ok
        assert str(ok.key_expr) == "rgbw/lab/status/bridge/b1"
        assert str(ok.encoding) == MSGPACK
        body = unpack(ok.payload.to_bytes())
        assert body["accepted"] == 4 and body["health"] == "ok"
        assert (body["t"], body["site"], body["role"], body["id"]) == (12500, "lab", "bridge", "b1")
        assert body["uptime_s"] >= 0.0
    gone = alive.recv()
    assert (str(gone.key_expr), gone.kind) == ("rgbw/lab/alive/bridge/b1", zenoh.SampleKind.DELETE)
    alive.undeclare()


def test_a_failing_snapshot_answers_reply_err(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = pair

    def broken() -> dict[str, int]:
        raise RuntimeError("counters unavailable")

    with Presence(a, site="lab", role="cam", ident="c0", snapshot=broken):
        wait_for(lambda: list(b.liveliness().get("rgbw/lab/alive/cam/c0", timeout=1.0)))
        replies = list(b.get("rgbw/lab/status/cam/c0", timeout=5.0))
        assert len(replies) == 1 and replies[0].err is not None
        assert replies[0].err.payload.to_string() == "status snapshot failed: counters unavailable"
        assert str(replies[0].err.encoding) == "text/plain"


def test_zenoh_publisher_one_publisher_per_key(pair: tuple[zenoh.Session, zenoh.Session]) -> None:
    a, b = pair
    sub = b.declare_subscriber("rgbw/lab/rss/*", zenoh.handlers.FifoChannel(100))
    with ZenohPublisher(a, max_keys=2) as pub:
        assert isinstance(pub, Publisher)
        probe = a.declare_publisher("rgbw/lab/rss/probe")
        wait_for(lambda: probe.matching_status.matching)
        probe.undeclare()
        for i, dev in enumerate(["d1", "d2", "d1", "d3"]):
            pub.put(f"rgbw/lab/rss/{dev}", bytes([i]))
        assert pub.keys == ("rgbw/lab/rss/d1", "rgbw/lab/rss/d3")  # d2 was evicted
        got = [sub.recv() for _ in range(4)]
    assert [(str(s.key_expr), s.payload.to_bytes()) for s in got] == [
        ("rgbw/lab/rss/d1", b"\x00"),
        ("rgbw/lab/rss/d2", b"\x01"),
        ("rgbw/lab/rss/d1", b"\x02"),
        ("rgbw/lab/rss/d3", b"\x03"),
    ]
    assert all(str(s.encoding) == MSGPACK for s in got)
    with pytest.raises(InputError, match="closed"):
        pub.put("rgbw/lab/rss/d1", b"")
    sub.undeclare()


def test_memory_publisher_records_in_order() -> None:
    pub = MemoryPublisher()
    assert isinstance(pub, Publisher)
    pub.put("k/1", b"a")
    pub.put("k/2", b"b")
    assert pub.sent == [("k/1", b"a"), ("k/2", b"b")]
    pub.close()
    with pytest.raises(InputError):
        pub.put("k/1", b"c")
