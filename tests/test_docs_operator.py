"""The integrator's documents (docs/protocol.md, docs/phone_bridge.md, docs/camera.md) against
the code: what the bridge's status queryable holds, the bridge's routes, the zenoh-pico sketch's
buffer, the consumer snippet's scouting, and the camera agent's first masks through a router
(delivered, so not counted unmatched)."""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from fastapi import FastAPI
from fastapi.routing import APIRoute

from phone_bridge import FakeClock, TokenStore, create_app
from phone_bridge.testing import AppClient
from phone_bridge.tokens import new_token
from rgbw_service.camera.agent import CameraAgent
from rgbw_service.camera.subtract import ForegroundExtractor
from rgbw_service.site.default import default_site
from rgbw_service.transport import ZenohSettings, build_config, free_port
from rgbw_service.transport._compat import undeclare
from rgbw_service.transport.publisher import MemoryPublisher, ZenohPublisher
from rgbw_service.wire import codec, keys

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PROTOCOL = (DOCS / "protocol.md").read_text(encoding="utf-8")


TOKEN, ENTRY = new_token(name="t", sites=["lab"], n=256)


def _app(publisher: MemoryPublisher | None = None, clock: FakeClock | None = None) -> FastAPI:
    return create_app(
        site=default_site(),
        tokens=TokenStore((ENTRY,)),
        publisher=publisher or MemoryPublisher(),
        clock=clock or FakeClock(),
    )


# -- the bridge's status queryable holds the fields protocol.md lists, and only those -----------
def test_bridge_status_fields_are_the_documented_ones() -> None:
    app = _app()
    snapshot = app.state.bridge.status_snapshot()
    flat = re.sub(r"\s+", " ", PROTOCOL)
    sentence = flat.split("The phone bridge uses role", 1)[1].split(". ", 1)[0]
    documented = set(re.findall(r"`([a-z_]+)`", sentence)) - {"bridge"}
    assert documented == set(snapshot), documented ^ set(snapshot)
    assert snapshot["health"] == "ok"


# -- every route of the bridge, HEAD /v1/health included, is in protocol.md's list -------------
def test_bridge_routes_are_listed_in_protocol_md() -> None:
    app = _app()
    docs_routes = {"/openapi.json", "/docs", "/docs/oauth2-redirect", "/redoc"}
    routes = {
        (method, route.path_format)
        for route in app.routes
        if isinstance(route, APIRoute)
        for method in route.methods or ()
        if route.path_format not in docs_routes
    }
    assert ("HEAD", "/v1/health") in routes
    for method, path in sorted(routes):
        assert f"`{method} {path}`" in PROTOCOL, f"{method} {path} missing from protocol.md"
    with AppClient(app) as client:
        head = client.request("HEAD", "/v1/health")
    assert head.status_code == 200 and head.content == b""


# -- phone_bridge.md, "Retries and duplicates": when a retry keeps its t on the wire -----------
@pytest.mark.parametrize(
    ("behind_ms", "fresh_sent", "extra_delay_ms", "same_t"),
    [
        (200, True, 0, True),  # clock within the tolerance, `sent` set anew: t kept
        (200, False, 0, False),  # the old `sent`, 0.7 s late, moves the estimate past 500 ms
        (2_000, True, 10, False),  # a corrected clock: the median moves with the delay
    ],
)
def test_a_retried_batch_keeps_its_t_only_as_documented(
    behind_ms: int, fresh_sent: bool, extra_delay_ms: int, same_t: bool
) -> None:
    clock, publisher = FakeClock(), MemoryPublisher()
    app = _app(publisher, clock)
    t = clock.now_ms() - behind_ms  # the phone's clock, behind the server's
    auth = {"Authorization": f"Bearer {TOKEN}"}
    with AppClient(app) as client:
        body = {"sent": t, "samples": [{"t": t, "rss": {"A1": -60.0}}]}
        first = client.post("/v1/sites/lab/phones/p1/rss", json=body, headers=auth)
        clock.advance(0.7)  # the retry, after a time-out
        sent = t + 700 - extra_delay_ms if fresh_sent else t
        body = {"sent": sent, "samples": [{"t": t, "rss": {"A1": -60.0}}]}
        retry = client.post("/v1/sites/lab/phones/p1/rss", json=body, headers=auth)
    assert first.json()["accepted"] == retry.json()["accepted"] == 1
    ts = [codec.decode_rss(payload).t for _, payload in publisher.sent]
    assert (ts[0] == ts[1]) is same_t, ts


# -- the zenoh-pico sketch: its buffer holds the largest payload it writes ---------------------
def test_zenoh_pico_sketch_buffer_holds_the_largest_payload() -> None:
    sketch = PROTOCOL.split("```c", 1)[1].split("```", 1)[0]
    size = int(re.search(r"uint8_t buf\[(\d+)\]", sketch).group(1))  # type: ignore[union-attr]
    assert sketch.count("≤ 31 chars") == 2  # fixstr: device and antenna ids
    for header in ("<stdio.h>", "<string.h>"):  # snprintf; memcpy, strlen
        assert f"#include {header}" in sketch
    # msgpack lays the sketch's map out exactly: uint64 t, fixstr ids, float64 RSS
    largest = codec.encode(codec.RssSample(t=codec.T_MAX, device="d" * 31, rss={"a" * 31: -61.5}))
    assert len(largest) == 97 and size >= len(largest)


# -- the consumer snippet scouts as examples/lbs_consumer.py does: multicast off ---------------
def test_consumer_snippet_turns_multicast_scouting_off_like_the_example() -> None:
    snippet = PROTOCOL.split("```python", 1)[1].split("```", 1)[0]
    example = (ROOT / "examples" / "lbs_consumer.py").read_text(encoding="utf-8")
    line = 'conf.insert_json5("scouting/multicast/enabled", "false")'
    assert line in example and line in snippet
    compile(snippet, "protocol.md", "exec")


# -- camera.md's known defect: the first mask counts as unmatched although it was delivered ----
class _Frames:
    """A file-like source of ``n`` grey 640×480 frames (the default site's 160×120 mask)."""

    def __init__(self, n: int) -> None:
        self.left = n

    def read(self) -> np.ndarray | None:
        if self.left == 0:
            return None
        self.left -= 1
        return np.full((480, 640, 3), 90, dtype=np.uint8)

    def release(self) -> None:
        pass

    @property
    def is_live(self) -> bool:
        return False


def test_first_mask_delivered_through_a_router_is_not_counted_unmatched() -> None:
    port = free_port()
    endpoint = (f"tcp/127.0.0.1:{port}",)
    router = ZenohSettings(mode="router", listen=endpoint, multicast_scouting=False)
    client = ZenohSettings(mode="client", connect=endpoint, multicast_scouting=False)
    got: list[bytes] = []
    lock = threading.Lock()

    def on_mask(sample: zenoh.Sample) -> None:
        with lock:
            got.append(sample.payload.to_bytes())

    with (
        zenoh.open(build_config(router)),
        zenoh.open(build_config(client)) as serve,
        zenoh.open(build_config(client)) as edge,
    ):
        sub = serve.declare_subscriber(keys.fg("lab", "cam0"), on_mask)
        time.sleep(0.3)  # the subscriber is known to the router
        with ZenohPublisher(edge) as publisher:
            agent = CameraAgent(
                default_site(),
                "cam0",
                lambda: _Frames(3),
                publisher,
                extractor=ForegroundExtractor(out_size=(160, 120), learning_frames=0),
                sleep=lambda s: None,
            )
            counters = agent.run()
            deadline = time.monotonic() + 5.0
            while len(got) < 3 and time.monotonic() < deadline:
                time.sleep(0.01)
        undeclare(sub)
    assert counters["published"] == 3 and len(got) == 3  # every mask was delivered
    assert counters["unmatched"] == 0
