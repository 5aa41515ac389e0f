"""Bridge → Zenoh over loopback sessions: a subscriber receives exactly the accepted samples."""

from __future__ import annotations

import time

import zenoh

from phone_bridge import FakeClock, TokenStore, create_app
from phone_bridge.testing import AppClient
from phone_bridge.tokens import new_token
from rgbw_service.site.default import default_site
from rgbw_service.transport import (
    MSGPACK,
    ZenohPublisher,
    build_config,
    free_port,
    loopback_settings,
)
from rgbw_service.wire.codec import decode_rss

NOW = 1_700_000_000_000


def test_subscriber_receives_exactly_the_accepted_samples() -> None:
    token, entry = new_token(name="t", sites=["lab"], n=256)
    auth = {"Authorization": f"Bearer {token}"}
    port = free_port()
    with (
        zenoh.open(build_config(loopback_settings(listen=port))) as a,
        zenoh.open(build_config(loopback_settings(connect=[port]))) as b,
    ):
        sub = b.declare_subscriber("rgbw/lab/rss/*", zenoh.handlers.FifoChannel(1000))
        probe = a.declare_publisher("rgbw/lab/rss/probe")
        deadline = time.monotonic() + 5.0
        while not probe.matching_status.matching:
            assert time.monotonic() < deadline, "subscriber never matched"
            time.sleep(0.01)
        probe.undeclare()
        with ZenohPublisher(a) as pub:
            app = create_app(
                site=default_site(),
                tokens=TokenStore((entry,)),
                publisher=pub,
                clock=FakeClock(NOW),
            )
            with AppClient(app) as client:
                r1 = client.post(
                    "/v1/sites/lab/phones/p1/rss",
                    json={
                        "samples": [
                            {"t": NOW - 100, "rss": {"A1": -60.0, "A9": -1.0}},
                            {"t": NOW - 50, "rss": {"A2": -300.0}},
                            {"t": NOW, "rss": {"A3": -70.25}},
                        ]
                    },
                    headers=auth,
                )
                r2 = client.post(
                    "/v1/sites/lab/gateways/A4/rss",
                    json={"readings": [{"t": NOW, "device": "p2", "rss": -80}, {"t": NOW}]},
                    headers=auth,
                )
        assert r1.json()["accepted"] == 2 and len(r1.json()["rejected"]) == 2
        assert r2.json()["accepted"] == 1 and len(r2.json()["rejected"]) == 2
        got = []
        while len(got) < 3:
            s = sub.recv()
            got.append(s)
        time.sleep(0.2)
        assert sub.try_recv() is None  # nothing more than the accepted samples
        sub.undeclare()
    assert [str(s.key_expr) for s in got] == [
        "rgbw/lab/rss/p1",
        "rgbw/lab/rss/p1",
        "rgbw/lab/rss/p2",
    ]
    assert all(str(s.encoding) == MSGPACK for s in got)
    decoded = [decode_rss(s.payload.to_bytes()) for s in got]
    assert [(d.t, d.device, dict(d.rss)) for d in decoded] == [
        (NOW - 100, "p1", {"A1": -60.0}),
        (NOW, "p1", {"A3": -70.25}),
        (NOW, "p2", {"A4": -80.0}),
    ]
