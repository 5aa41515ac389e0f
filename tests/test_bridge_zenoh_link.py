"""What a phone app sees when the bridge has lost Zenoh: 503 and nothing published, not 202."""

from __future__ import annotations

import time

import zenoh

from phone_bridge import FakeClock, TokenStore, create_app
from phone_bridge.server import zenoh_linked
from phone_bridge.testing import AppClient
from phone_bridge.tokens import new_token
from rgbw_service.site.default import default_site
from rgbw_service.transport import MemoryPublisher, build_config, free_port, loopback_settings

NOW = 1_700_000_000_000
TOKEN, ENTRY = new_token(name="app", sites=["lab"], n=256)
AUTH = {"Authorization": f"Bearer {TOKEN}"}
BATCH = {"sent": NOW, "samples": [{"t": NOW, "rss": {"A1": -60.0}}]}


def test_unlinked_bridge_refuses_batches_with_503_and_publishes_nothing() -> None:
    link = [False]
    pub = MemoryPublisher()
    app = create_app(
        site=default_site(),
        tokens=TokenStore((ENTRY,)),
        publisher=pub,
        clock=FakeClock(NOW),
        connected=lambda: link[0],
    )
    with AppClient(app) as client:
        r = client.post("/v1/sites/lab/phones/p1/rss", json=BATCH, headers=AUTH)
        assert r.status_code == 503
        assert r.headers["retry-after"] == "5"
        [e] = r.json()["errors"]
        assert e["field"] == "server" and "not connected to Zenoh" in e["reason"]
        g = client.post(
            "/v1/sites/lab/gateways/A1/rss",
            json={"readings": [{"t": NOW, "device": "p2", "rss": -70.0}]},
            headers=AUTH,
        )
        assert g.status_code == 503
        # the token is still checked first: no state is told to an unauthenticated client
        assert client.post("/v1/sites/lab/phones/p1/rss", json=BATCH).status_code == 401
        health = client.get("/v1/health").json()
        assert (health["status"], health["zenoh"]) == ("ok", "disconnected")
        assert pub.sent == []
        assert app.state.bridge.status_snapshot()["refused_requests"]["503"] == 2
        link[0] = True
        r = client.post("/v1/sites/lab/phones/p1/rss", json=BATCH, headers=AUTH)
        assert (r.status_code, r.json()["accepted"]) == (202, 1)
        health = client.get("/v1/health").json()
        assert (health["status"], health["zenoh"]) == ("ok", "connected")
    assert len(pub.sent) == 1


def test_zenoh_linked_follows_the_session_peers() -> None:
    port = free_port()
    a = zenoh.open(build_config(loopback_settings(listen=port)))
    with zenoh.open(build_config(loopback_settings(connect=[port]))) as b:
        linked = zenoh_linked(b)
        deadline = time.monotonic() + 5.0
        while not linked():
            assert time.monotonic() < deadline, "never connected"
            time.sleep(0.01)
        a.close()
        deadline = time.monotonic() + 5.0
        while linked():
            assert time.monotonic() < deadline, "the lost peer is still seen"
            time.sleep(0.01)
    with zenoh.open(build_config(loopback_settings())) as alone:
        assert not zenoh_linked(alone)()


def test_health_answers_head_for_load_balancers() -> None:
    """``HEAD /v1/health`` (load balancers' and uptime checkers' probe) is 200, not 405."""
    from phone_bridge import TokenStore, create_app
    from phone_bridge.testing import AppClient
    from rgbw_service.site.default import default_site
    from rgbw_service.transport import MemoryPublisher

    app = create_app(site=default_site(), tokens=TokenStore(()), publisher=MemoryPublisher())
    with AppClient(app) as client:
        r = client.request("HEAD", "/v1/health")
        assert r.status_code == 200 and r.content == b""
        assert client.get("/v1/health").json()["status"] == "ok"
