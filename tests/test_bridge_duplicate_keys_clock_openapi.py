"""What a phone app developer hits at the bridge: a key repeated in one JSON object, one absurd
clock reading on a phone's first requests, and the OpenAPI file declaring every check on an id,
a time, an RSS value and a batch's length (docs/phone_bridge.md)."""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest

from phone_bridge import BridgeSettings, FakeClock, TokenStore, create_app
from phone_bridge.clock import OffsetEstimator
from phone_bridge.openapi import openapi_document
from phone_bridge.testing import AppClient
from phone_bridge.tokens import new_token
from rgbw_service.site.default import default_site
from rgbw_service.transport import MemoryPublisher
from rgbw_service.wire.codec import decode_rss
from rgbw_service.wire.keys import is_chunk

NOW = 1_700_000_000_000
DAY_MS = 86_400_000
TOKEN, ENTRY = new_token(name="app", sites=["lab"], n=256)
AUTH = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}
PHONE = "/v1/sites/lab/phones/p1/rss"
GATEWAY = "/v1/sites/lab/gateways/A2/rss"


@dataclass
class Bridge:
    client: AppClient
    publisher: MemoryPublisher
    clock: FakeClock


@pytest.fixture
def bridge() -> Iterator[Bridge]:
    pub, clock = MemoryPublisher(), FakeClock(NOW)
    app = create_app(site=default_site(), tokens=TokenStore((ENTRY,)), publisher=pub, clock=clock)
    with AppClient(app) as client:
        yield Bridge(client, pub, clock)


# -- 1. a key twice in one object: refused, not one of the values dropped ----------------------
def _dup(key: str) -> dict[str, Any]:
    return {
        "errors": [
            {
                "field": "body",
                "reason": f"duplicate key {key!r} in one JSON object: expected each key once, "
                "got it twice (only one of the values could be kept)",
            }
        ]
    }


@pytest.mark.parametrize(
    ("path", "body", "key"),
    [
        (GATEWAY, b'{"readings": [{"t": %d, "device": "a", "device": "b", "rss": -60}]}', "device"),
        (PHONE, b'{"samples": [{"t": %d, "rss": {"A1": -60}, "rss": {"A2": -70}}]}', "rss"),
        (PHONE, b'{"samples": [{"t": %d, "rss": {"A1": -60, "A1": -90}}]}', "A1"),
        (PHONE, b'{"samples": [{"t": %d, "rss": {"A1": -60}}], "samples": []}', "samples"),
        (PHONE, b'{"sent": 1, "samples": [{"t": %d, "rss": {"A1": -60}}], "sent": 2}', "sent"),
    ],
    ids=["gateway device", "sample rss", "antenna", "samples", "sent"],
)
def test_a_repeated_key_is_refused_naming_it(
    bridge: Bridge, path: str, body: bytes, key: str
) -> None:
    r = bridge.client.post(path, content=body % NOW, headers=AUTH)
    assert (r.status_code, r.json()) == (400, _dup(key))
    assert bridge.publisher.sent == []


def test_the_same_key_in_different_objects_is_fine(bridge: Bridge) -> None:
    body = b'{"samples": [{"t": %d, "rss": {"A1": -60}}, {"t": %d, "rss": {"A1": -61}}]}'
    r = bridge.client.post(PHONE, content=body % (NOW, NOW + 1), headers=AUTH)
    assert (r.status_code, r.json()) == (202, {"accepted": 2, "rejected": []})


# -- 2. one absurd clock reading on a phone's first request ------------------------------------
def _post(b: Bridge, sent: int, t: int) -> dict[str, Any]:
    body = {"sent": sent, "samples": [{"t": t, "rss": {"A1": -60.0}}]}
    r = b.client.post(PHONE, json=body, headers=AUTH)
    assert r.status_code == 202
    answer: dict[str, Any] = r.json()
    return answer


@pytest.mark.parametrize(
    "bad",
    [
        pytest.param(lambda now: (0, now - 100), id="sent 0"),
        pytest.param(lambda now: (now // 1000, now - 100), id="sent in seconds"),
        pytest.param(lambda now: (now - DAY_MS, now - DAY_MS - 100), id="clock a day behind"),
        pytest.param(lambda now: (now + DAY_MS, now + DAY_MS - 100), id="clock a day ahead"),
    ],
)
def test_one_absurd_first_request_does_not_get_the_next_good_one_rejected(
    bridge: Bridge, bad: Any
) -> None:
    first = _post(bridge, *bad(bridge.clock.ms))
    assert first["accepted"] == 0
    assert "the device clock is" in first["rejected"][0]["reason"]
    bridge.clock.advance(1.0)
    # the phone's clock is right: its sample, 100 ms old, is published with its own t
    now = bridge.clock.ms
    assert _post(bridge, now, now - 100) == {"accepted": 1, "rejected": []}
    assert [decode_rss(p).t for _, p in bridge.publisher.sent] == [now - 100]


def test_a_clock_that_stays_off_stays_rejected(bridge: Bridge) -> None:
    for _ in range(4):
        now = bridge.clock.ms
        answer = _post(bridge, now - DAY_MS, now - DAY_MS - 100)
        assert answer["accepted"] == 0
        assert "86400.0 s behind" in answer["rejected"][0]["reason"]
        bridge.clock.advance(1.0)
    assert bridge.publisher.sent == []


def test_estimator_keeps_an_outlier_only_after_another() -> None:
    est = OffsetEstimator(window=3, max_sources=10, outlier_ms=1000)
    # alone, an outlier is judged (median with the recent ones) but not kept
    assert [est.observe("d", o) for o in (9000, 100, 200)] == [9000, 100, 150]
    assert est.observe("d", -9000) == 100 and est.estimate("d") == 150
    # two in a row: the second one is kept, a clock that stays off takes the median over
    assert [est.observe("d", o) for o in (9000, 9000, 9000)] == [200, 9000, 9000]
    assert [est.observe("d", o) for o in (100, 5)] == [9000, 100]
    # a full window: judged with the newest window - 1 kept ones, which it leaves as they were
    assert est.observe("d", -9000) == 5 and est.estimate("d") == 100
    assert OffsetEstimator(window=1, max_sources=1, outlier_ms=0).estimate("d") is None


# -- 3. the OpenAPI document declares what the bridge checks -----------------------------------
def _ecma(pattern: str) -> re.Pattern[str]:
    """A JSON Schema (ECMA-262) pattern in Python: ``$`` matches at the very end only."""
    assert pattern.endswith("$")
    return re.compile(pattern[:-1] + r"\Z")


IDS = ["p1", "phone-7f3a", "_x", "a.b:c-d", "A9", "", "-p", ".p", ":p", "p/1", "p*1", "pé",
       "p 1", "dev\n", "p$"]  # fmt: skip


def test_path_ids_declare_the_key_chunk_pattern_of_the_bridge() -> None:
    doc = openapi_document()
    declared = {}
    for op in (
        doc["paths"]["/v1/sites/{site}/phones/{device}/rss"]["post"],
        doc["paths"]["/v1/sites/{site}/gateways/{antenna}/rss"]["post"],
    ):
        for param in op["parameters"]:
            declared[param["name"]] = param["schema"]["pattern"]
    reading = doc["components"]["schemas"]["GatewayReading"]["properties"]["device"]
    rss = doc["components"]["schemas"]["PhoneSample"]["properties"]["rss"]
    declared["reading device"] = reading["pattern"]
    declared["antenna keys"] = rss["propertyNames"]["pattern"]
    assert set(declared) == {"site", "device", "antenna", "reading device", "antenna keys"}
    for name, pattern in declared.items():
        rx = _ecma(pattern)
        assert [v for v in IDS if rx.search(v)] == [v for v in IDS if is_chunk(v)], name


def test_rss_ranges_and_batch_lengths_are_declared() -> None:
    schemas = openapi_document()["components"]["schemas"]
    for node in (
        schemas["PhoneSample"]["properties"]["rss"]["additionalProperties"],
        schemas["GatewayReading"]["properties"]["rss"],
    ):
        assert (node["minimum"], node["maximum"]) == (-120.0, 0.0)
    assert schemas["PhoneBatch"]["properties"]["samples"]["maxItems"] == 1000
    assert schemas["GatewayBatch"]["properties"]["readings"]["maxItems"] == 1000


def test_a_bridge_serves_its_own_batch_limit_and_still_checks_ids_in_its_order() -> None:
    settings = BridgeSettings(max_samples=20, device_burst=20, gateway_burst=20)
    app = create_app(
        site=default_site(),
        tokens=TokenStore((ENTRY,)),
        publisher=MemoryPublisher(),
        settings=settings,
        clock=FakeClock(NOW),
    )
    with AppClient(app) as c:
        schemas = c.get("/openapi.json").json()["components"]["schemas"]
        assert schemas["PhoneBatch"]["properties"]["samples"]["maxItems"] == 20
        # the declared pattern is not a FastAPI check: no token is still 401, not 422
        r = c.post("/v1/sites/lab/phones/p*1/rss", json={"samples": []})
        assert r.status_code == 401
        r = c.post("/v1/sites/lab/phones/p*1/rss", json={"samples": []}, headers=AUTH)
        assert (r.status_code, r.json()["errors"][0]["field"]) == (422, "path.device")
