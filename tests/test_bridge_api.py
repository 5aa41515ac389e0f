"""The phone bridge's HTTP API: a table of requests and their exact answers."""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

import phone_bridge
from phone_bridge import BridgeSettings, FakeClock, TokenStore, create_app
from phone_bridge.testing import AppClient
from phone_bridge.tokens import new_token
from rgbw_service.site.default import default_site
from rgbw_service.transport import MemoryPublisher
from rgbw_service.wire.codec import decode_rss

NOW = 1_700_000_000_000
TOKEN, ENTRY = new_token(name="app", sites=["lab", "elsewhere"], n=256)
OTHER, OTHER_ENTRY = new_token(name="other", sites=["nowhere"], n=256)
AUTH = {"Authorization": f"Bearer {TOKEN}"}
PHONE = "/v1/sites/lab/phones/p1/rss"
GATEWAY = "/v1/sites/lab/gateways/A2/rss"
SETTINGS = BridgeSettings(max_body_bytes=2048, max_samples=20, device_burst=20, gateway_burst=20)


@dataclass
class Bridge:
    client: AppClient
    publisher: MemoryPublisher
    clock: FakeClock

    def published(self) -> list[tuple[str, dict[str, Any]]]:
        out = []
        for key, payload in self.publisher.sent:
            s = decode_rss(payload)
            out.append((key, {"t": s.t, "device": s.device, "rss": dict(s.rss)}))
        return out


def make_bridge(settings: BridgeSettings = SETTINGS) -> Iterator[Bridge]:
    pub, clock = MemoryPublisher(), FakeClock(NOW)
    app = create_app(
        site=default_site(),
        tokens=TokenStore((ENTRY, OTHER_ENTRY)),
        publisher=pub,
        settings=settings,
        clock=clock,
    )
    with AppClient(app) as client:
        yield Bridge(client, pub, clock)


@pytest.fixture
def bridge() -> Iterator[Bridge]:
    yield from make_bridge()


def err(field: str, reason: str) -> dict[str, Any]:
    return {"errors": [{"field": field, "reason": reason}]}


def ok(accepted: int, *rejected: tuple[int, str, str]) -> dict[str, Any]:
    return {
        "accepted": accepted,
        "rejected": [{"index": i, "field": f, "reason": r} for i, f, r in rejected],
    }


def sample(dt_ms: int = 0, **rss: Any) -> dict[str, Any]:
    return {"t": NOW + dt_ms, "rss": rss or {"A1": -60.0}}


@dataclass(frozen=True)
class Case:
    name: str
    body: Any
    status: int
    answer: dict[str, Any]
    published: list[dict[str, Any]] = field(default_factory=list)
    path: str = PHONE
    headers: dict[str, str] = field(default_factory=lambda: dict(AUTH))
    raw: bool = False  # body is bytes sent as-is with Content-Type: application/json


def pub(dt_ms: int = 0, device: str = "p1", **rss: float) -> dict[str, Any]:
    return {"t": NOW + dt_ms, "device": device, "rss": rss or {"A1": -60.0}}


BIG = json.dumps({"samples": [sample(A1=-60.0, A2=-61.0, A3=-62.0, A4=-63.0)] * 40}).encode()

CASES = [
    Case("two good samples", {"samples": [sample(-200), sample()]}, 202, ok(2), [pub(-200), pub()]),
    Case("empty batch", {"samples": []}, 202, ok(0)),
    Case(
        "bad antenna among good ones",
        {"samples": [sample(A1=-60.0, A9=-70.0, A2=-71.5)]},
        202,
        ok(1, (0, "samples.0.rss.A9", "unknown antenna")),
        [pub(A1=-60.0, A2=-71.5)],
    ),
    Case(
        "RSS out of range",
        {"samples": [sample(A1=-130.0), sample(A2=5)]},
        202,
        ok(
            0,
            (0, "samples.0.rss.A1", "RSS -130 dBm outside [-120, 0]"),
            (1, "samples.1.rss.A2", "RSS 5 dBm outside [-120, 0]"),
        ),
    ),
    Case(
        "NaN literal",
        b'{"samples": [{"t": %d, "rss": {"A1": NaN, "A2": -50}}]}' % NOW,
        202,
        ok(1, (0, "samples.0.rss.A1", "RSS is nan, not a finite number")),
        [pub(A2=-50.0)],
        raw=True,
    ),
    Case(
        "non-numbers",
        {"samples": [sample(A1="NaN", A2=None, A3=True)]},
        202,
        ok(
            0,
            (0, "samples.0.rss.A1", "expected a number (dBm), got string 'NaN'"),
            (0, "samples.0.rss.A2", "expected a number (dBm), got null"),
            (0, "samples.0.rss.A3", "expected a number (dBm), got boolean true"),
        ),
    ),
    Case(
        "a bad neighbour never costs a good sample",
        {"samples": [sample(), {"t": "soon", "rss": {}}, 7, sample(10)]},
        202,
        ok(
            2,
            (1, "samples.1.t", "Input should be a valid integer (got string 'soon')"),
            (
                1,
                "samples.1.rss",
                "Dictionary should have at least 1 item after validation, not 0 (got dict)",
            ),
            (2, "samples.2", "expected an object, got int"),
        ),
        [pub(), pub(10)],
    ),
    Case(
        "missing field",
        {"samples": [{"rss": {"A1": -50}}]},
        202,
        ok(0, (0, "samples.0.t", "field required")),
    ),
    Case(
        "an old sample among fresh ones",
        {"samples": [sample(), sample(-200_000)]},
        202,
        ok(1, (1, "samples.1.t", "timestamp is 200.0 s old; at most 120 s")),
        [pub()],
    ),
    Case(
        "a device clock 10 s behind is corrected",
        {"samples": [sample(-10_300), sample(-10_000)]},
        202,
        ok(2),
        [pub(-300), pub(0)],
    ),
    Case(
        "a device clock an hour off is rejected",
        {"samples": [sample(-3_600_000)]},
        202,
        ok(
            0,
            (
                0,
                "samples.0.t",
                "the device clock is 3600.0 s behind the server's (median of recent "
                "requests); at most ±300 s is corrected",
            ),
        ),
    ),
    Case(
        "with 'sent', a sample from the future is rejected",
        {"sent": NOW, "samples": [sample(), sample(5000)]},
        202,
        ok(1, (1, "samples.1.t", "timestamp is 5.0 s ahead of the server clock; at most 2 s")),
        [pub()],
    ),
    Case(
        "not JSON",
        b"{samples",
        400,
        err(
            "body",
            "not JSON: Expecting property name enclosed in double quotes: line 1 column 2 (char 1)",
        ),
        raw=True,
    ),
    Case("not an object", [1, 2], 422, err("body", "expected a JSON object, got list")),
    Case("no samples", {"sample": []}, 422, err("samples", "field required")),
    Case(
        "unknown top-level field", {"samples": [], "extra": 1}, 422, err("extra", "unknown field")
    ),
    Case(
        "samples not a list",
        {"samples": {"t": 1}},
        422,
        err("samples", "Input should be a valid list"),
    ),
    Case(
        "too many samples",
        {"samples": [sample(i) for i in range(21)]},
        413,
        err("samples", "21 items in one batch; at most 20"),
    ),
    Case(
        "oversized body",
        BIG,
        413,
        err("body", f"body is {len(BIG)} bytes; at most 2048"),
        raw=True,
    ),
    Case(
        "no token",
        {"samples": []},
        401,
        err("headers.authorization", "missing 'Authorization: Bearer <token>'"),
        headers={},
    ),
    Case(
        "wrong token",
        {"samples": []},
        401,
        err("headers.authorization", "not a valid bearer token"),
        headers={"Authorization": f"Bearer {TOKEN[:-4]}abcd"},
    ),
    Case(
        "not a bearer token",
        {"samples": []},
        401,
        err("headers.authorization", "not a valid bearer token"),
        headers={"Authorization": "Basic dXNlcjpwYXNz"},
    ),
    Case(
        "token of another site",
        {"samples": []},
        403,
        err("path.site", "the token 'other' may not write site 'lab' (it may write: nowhere)"),
        headers={"Authorization": f"Bearer {OTHER}"},
    ),
    Case(
        "site not served here",
        {"samples": []},
        404,
        err("path.site", "this bridge serves site 'lab', not 'elsewhere'"),
        path="/v1/sites/elsewhere/phones/p1/rss",
    ),
    Case(
        "device id not a key chunk",
        {"samples": []},
        422,
        err(
            "path.device",
            "device: expected a key-expression chunk of ASCII letters, digits and '_.:-', "
            "not starting with '.', ':' or '-', got 'p*1'",
        ),
        path="/v1/sites/lab/phones/p*1/rss",
    ),
    Case(
        "a device id with a slash (sent as %2F) is a bad id, not a missing route",
        {"samples": []},
        422,
        err(
            "path.device",
            "device: expected a key-expression chunk of ASCII letters, digits and '_.:-', "
            "not starting with '.', ':' or '-', got 'p/1'",
        ),
        path="/v1/sites/lab/phones/p%2F1/rss",
    ),
    Case(
        "gateway readings",
        {
            "readings": [
                {"t": NOW, "device": "p1", "rss": -60},
                {"t": NOW, "device": "p2", "rss": -200},
                {"t": NOW, "device": "p/3", "rss": -50},
                {"t": NOW, "device": "p4", "rss": "weak"},
                {"t": NOW - 5, "device": "p5", "rss": -70.5},
            ]
        },
        202,
        ok(
            2,
            (1, "readings.1.rss", "RSS -200 dBm outside [-120, 0]"),
            (
                2,
                "readings.2.device",
                "device: expected a key-expression chunk of ASCII letters, digits and '_.:-', "
                "not starting with '.', ':' or '-', got 'p/3'",
            ),
            (3, "readings.3.rss", "expected a number (dBm), got string 'weak'"),
        ),
        [pub(device="p1", A2=-60.0), pub(-5, device="p5", A2=-70.5)],
        path=GATEWAY,
    ),
    Case(
        "unknown gateway antenna",
        {"readings": []},
        404,
        err("path.antenna", "site 'lab' has no antenna 'A9' (known: A1, A2, A3, A4)"),
        path="/v1/sites/lab/gateways/A9/rss",
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_request_table(bridge: Bridge, case: Case) -> None:
    if case.raw:
        headers = {**case.headers, "Content-Type": "application/json"}
        r = bridge.client.post(case.path, content=case.body, headers=headers)
    else:
        r = bridge.client.post(case.path, json=case.body, headers=case.headers)
    assert (r.status_code, r.json()) == (case.status, case.answer)
    published = bridge.published()
    assert [p for _, p in published] == case.published
    assert all(k == f"rgbw/lab/rss/{p['device']}" for k, p in published)
    if case.status == 401:
        assert r.headers["WWW-Authenticate"].startswith('Bearer realm="phone-bridge"')


def test_wrong_content_type(bridge: Bridge) -> None:
    r = bridge.client.post(PHONE, content=json.dumps({"samples": []}), headers=AUTH)
    assert (r.status_code, r.json()) == (
        415,
        err("headers.content-type", "expected application/json, got 'nothing'"),
    )
    r = bridge.client.post(
        PHONE, content=b"samples=1", headers={**AUTH, "Content-Type": "text/plain"}
    )
    assert r.json() == err("headers.content-type", "expected application/json, got 'text/plain'")


def test_chunked_body_over_the_limit_is_refused(bridge: Bridge) -> None:
    def chunks() -> Iterator[bytes]:
        yield b'{"samples": ['
        for _ in range(300):
            yield b'{"t": 1, "rss": {"A1": -50}},'

    headers = {**AUTH, "Content-Type": "application/json"}
    r = bridge.client.post(PHONE, content=b"".join(chunks()), headers=headers)
    assert r.status_code == 413


def test_health_and_unknown_route(bridge: Bridge) -> None:
    r = bridge.client.get("/v1/health")
    assert r.status_code == 200
    assert r.json()["status"] == "ok" and r.json()["site"] == "lab"
    r = bridge.client.get("/v1/nothing")
    assert (r.status_code, r.json()) == (404, err("path", "Not Found"))


def test_token_rate_limit_answers_429_with_retry_after() -> None:
    settings = SETTINGS.model_copy(update={"token_rate": 0.5, "token_burst": 2.0})
    for b in make_bridge(settings):
        codes = [b.client.post(PHONE, json={"samples": []}, headers=AUTH) for _ in range(3)]
        assert [r.status_code for r in codes] == [202, 202, 429]
        assert codes[2].headers["Retry-After"] == "2"
        assert codes[2].json() == err(
            "headers.authorization",
            "rate limit of token 'app' (0.5 requests/s) reached; retry in 2 s",
        )
        b.clock.advance(2.0)
        assert b.client.post(PHONE, json={"samples": []}, headers=AUTH).status_code == 202


def test_device_rate_limit_counts_samples_per_device() -> None:
    settings = SETTINGS.model_copy(update={"device_rate": 10.0, "device_burst": 20.0})
    for b in make_bridge(settings):
        full = {"samples": [sample(i) for i in range(20)]}
        assert b.client.post(PHONE, json=full, headers=AUTH).status_code == 202
        r = b.client.post(PHONE, json={"samples": [sample(30)] * 5}, headers=AUTH)
        assert (r.status_code, r.headers["Retry-After"]) == (429, "1")
        assert r.json()["errors"][0]["field"] == "path.device"
        # another device has its own bucket
        other = "/v1/sites/lab/phones/p2/rss"
        assert b.client.post(other, json={"samples": [sample()]}, headers=AUTH).status_code == 202
        b.clock.advance(0.5)
        assert (
            b.client.post(PHONE, json={"samples": [sample(30)] * 5}, headers=AUTH).status_code
            == 202
        )
        assert len(b.publisher.sent) == 26


def test_clock_offset_is_a_median_over_requests() -> None:
    for b in make_bridge():
        # the device clock runs 20 s behind; one request was delayed by a minute
        for delay_ms in (0, 60_000, 0):
            b.clock.ms = NOW + delay_ms
            r = b.client.post(PHONE, json={"samples": [sample(-20_000)]}, headers=AUTH)
            assert r.json() == ok(1)
        ts = [p["t"] for _, p in b.published()]
        # estimates: median(20 s) = 20 s, median(20, 80) = 50 s, median(20, 80, 20) = 20 s
        assert ts == [NOW, NOW + 30_000, NOW]


def test_public_names_are_pinned() -> None:
    assert phone_bridge.__all__ == [
        "BridgeSettings",
        "Clock",
        "FakeClock",
        "SystemClock",
        "TokenStore",
        "__version__",
        "add_token",
        "create_app",
    ]
