"""An app developer's view of the phone bridge: requests exactly as docs/phone_bridge.md and
docs/phone_bridge.openapi.json describe them, answers checked against the OpenAPI schemas, and
the Zenoh payload of an accepted sample against docs/protocol.md."""

from __future__ import annotations

import json
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import msgpack
import pytest
import zenoh

from phone_bridge import BridgeSettings, FakeClock, TokenStore, create_app
from phone_bridge.testing import AppClient
from phone_bridge.tokens import new_token
from rgbw_service.site.default import default_site
from rgbw_service.transport import (
    MSGPACK,
    MemoryPublisher,
    ZenohPublisher,
    build_config,
    free_port,
    loopback_settings,
)

NOW = 1_700_000_000_000
T_MAX = 2**63 - 1
DOC = json.loads(
    (Path(__file__).resolve().parents[1] / "docs" / "phone_bridge.openapi.json").read_text()
)
TOKEN, ENTRY = new_token(name="app", sites=["lab"], n=256)
AUTH = {"Authorization": f"Bearer {TOKEN}"}
PHONE = "/v1/sites/lab/phones/p1/rss"
GATEWAY = "/v1/sites/lab/gateways/A2/rss"
PHONE_OP = DOC["paths"]["/v1/sites/{site}/phones/{device}/rss"]["post"]
GATEWAY_OP = DOC["paths"]["/v1/sites/{site}/gateways/{antenna}/rss"]["post"]


# -- a small validator for the JSON Schema subset the OpenAPI file uses ------------------------
def schema_errors(value: Any, schema: dict[str, Any], path: str = "$") -> list[str]:
    if "$ref" in schema:
        return schema_errors(
            value, DOC["components"]["schemas"][schema["$ref"].split("/")[-1]], path
        )
    if "anyOf" in schema:
        if any(not schema_errors(value, s, path) for s in schema["anyOf"]):
            return []
        return [f"{path}: matches no anyOf branch"]
    out: list[str] = []
    kind = schema.get("type")
    checks = {
        "object": isinstance(value, dict),
        "array": isinstance(value, list),
        "string": isinstance(value, str),
        "integer": isinstance(value, int) and not isinstance(value, bool),
        "number": isinstance(value, int | float) and not isinstance(value, bool),
        "null": value is None,
    }
    if kind is not None and not checks[kind]:
        return [f"{path}: expected {kind}, got {value!r}"]
    if "const" in schema and value != schema["const"]:
        out.append(f"{path}: expected {schema['const']!r}")
    if "enum" in schema and value not in schema["enum"]:
        out.append(f"{path}: {value!r} not in {schema['enum']}")
    if "minimum" in schema and value < schema["minimum"]:
        out.append(f"{path}: below minimum")
    if "maximum" in schema and value > schema["maximum"]:
        out.append(f"{path}: above maximum")
    if "pattern" in schema and re.search(schema["pattern"], value) is None:
        out.append(f"{path}: does not match {schema['pattern']}")
    if kind == "object":
        props = schema.get("properties", {})
        out += [f"{path}.{k}: required" for k in schema.get("required", []) if k not in value]
        if len(value) < schema.get("minProperties", 0):
            out.append(f"{path}: too few properties")
        extra = schema.get("additionalProperties", True)
        for k, v in value.items():
            if k in props:
                out += schema_errors(v, props[k], f"{path}.{k}")
            elif extra is False:
                out.append(f"{path}.{k}: not allowed")
            elif isinstance(extra, dict):
                out += schema_errors(v, extra, f"{path}.{k}")
    if kind == "array":
        for i, v in enumerate(value):
            out += schema_errors(v, schema.get("items", {}), f"{path}.{i}")
    return out


def check_answer(op: dict[str, Any], r: httpx.Response) -> None:
    """The status is declared for the operation and the body and headers are as declared."""
    declared = op["responses"].get(str(r.status_code))
    assert declared is not None, f"status {r.status_code} is not in the OpenAPI operation"
    schema = declared["content"]["application/json"]["schema"]
    assert r.headers["content-type"] == "application/json"
    assert schema_errors(r.json(), schema) == []
    for name, header in declared.get("headers", {}).items():
        assert name in r.headers, f"{r.status_code} lacks the declared {name} header"
        if header["schema"]["type"] == "integer":
            assert r.headers[name].isdigit()


@pytest.fixture
def client() -> Iterator[tuple[AppClient, MemoryPublisher]]:
    pub = MemoryPublisher()
    app = create_app(
        site=default_site(), tokens=TokenStore((ENTRY,)), publisher=pub, clock=FakeClock(NOW)
    )
    with AppClient(app) as c:
        yield c, pub


def post_raw(c: AppClient, path: str, body: bytes) -> httpx.Response:
    return c.post(path, content=body, headers={**AUTH, "Content-Type": "application/json"})


# -- the OpenAPI file's own examples, and the doc's request examples, fit its schemas ----------
def _examples(node: Any) -> Iterator[tuple[Any, dict[str, Any]]]:
    if isinstance(node, dict):
        for ex in node.get("examples", []) if "type" in node else []:
            yield ex, node
        for v in node.values():
            yield from _examples(v)
    elif isinstance(node, list):
        for v in node:
            yield from _examples(v)


def test_openapi_examples_validate_against_their_schemas() -> None:
    found = list(_examples(DOC["components"]["schemas"]))
    assert len(found) >= 6
    for ex, schema in found:
        assert schema_errors(ex, {k: v for k, v in schema.items() if k != "examples"}) == []


def test_the_docs_request_examples_fit_the_schemas_and_are_accepted(client: Any) -> None:
    c, pub = client
    phone = {
        "sent": NOW + 333,
        "samples": [
            {"t": NOW, "rss": {"A1": -61.5, "A2": -70}},
            {"t": NOW + 200, "rss": {"A1": -62.0}},
        ],
    }
    gateway = {"readings": [{"t": NOW, "device": "phone-7f3a", "rss": -68.0}]}
    assert (
        schema_errors(phone, PHONE_OP["requestBody"]["content"]["application/json"]["schema"]) == []
    )
    assert (
        schema_errors(gateway, GATEWAY_OP["requestBody"]["content"]["application/json"]["schema"])
        == []
    )
    r = c.post(PHONE, json=phone, headers=AUTH)
    assert (r.status_code, r.json()) == (202, {"accepted": 2, "rejected": []})
    check_answer(PHONE_OP, r)
    r = c.post(GATEWAY, json=gateway, headers=AUTH)
    assert (r.status_code, r.json()) == (202, {"accepted": 1, "rejected": []})
    check_answer(GATEWAY_OP, r)
    assert len(pub.sent) == 3


# -- every documented answer is in the OpenAPI operation, with its schema and headers ----------
def test_refusals_match_the_declared_responses() -> None:
    settings = BridgeSettings(
        max_body_bytes=2048, max_samples=5, device_burst=5, gateway_burst=5, token_burst=50
    )
    linked = [True]
    other, other_entry = new_token(name="other", sites=["elsewhere"], n=256)
    app = create_app(
        site=default_site(),
        tokens=TokenStore((ENTRY, other_entry)),
        publisher=MemoryPublisher(),
        settings=settings,
        clock=FakeClock(NOW),
        connected=lambda: linked[0],
    )
    s = {"t": NOW, "rss": {"A1": -60}}
    with AppClient(app) as c:
        cases: list[tuple[dict[str, Any], int, str, dict[str, Any]]] = [
            (PHONE_OP, 401, PHONE, {"json": {"samples": []}}),
            (PHONE_OP, 401, PHONE, {"json": {"samples": []}, "headers": {"Authorization": "x"}}),
            (
                PHONE_OP,
                403,
                PHONE,
                {"json": {"samples": []}, "headers": {"Authorization": f"Bearer {other}"}},
            ),
            (
                GATEWAY_OP,
                404,
                "/v1/sites/lab/gateways/A9/rss",
                {"json": {"readings": []}, "headers": AUTH},
            ),
            (
                PHONE_OP,
                422,
                "/v1/sites/lab/phones/p*/rss",
                {"json": {"samples": []}, "headers": AUTH},
            ),
            (PHONE_OP, 415, PHONE, {"content": b"{}", "headers": AUTH}),
            (PHONE_OP, 413, PHONE, {"json": {"samples": [s] * 200}, "headers": AUTH}),
            (
                PHONE_OP,
                400,
                PHONE,
                {"content": b"{", "headers": {**AUTH, "Content-Type": "application/json"}},
            ),
            (PHONE_OP, 422, PHONE, {"json": {"samples": [], "x": 1}, "headers": AUTH}),
            (GATEWAY_OP, 413, GATEWAY, {"json": {"readings": [{}] * 6}, "headers": AUTH}),
            (PHONE_OP, 202, PHONE, {"json": {"samples": [s] * 5}, "headers": AUTH}),
            (PHONE_OP, 429, PHONE, {"json": {"samples": [s]}, "headers": AUTH}),
        ]
        for op, status, path, kwargs in cases:
            r = c.post(path, **kwargs)
            assert r.status_code == status, (path, kwargs, r.json())
            check_answer(op, r)
        assert r.headers["Retry-After"] == "1" and r.json()["errors"][0]["field"] == "path.device"
        linked[0] = False
        for op, path in ((PHONE_OP, "/v1/sites/lab/phones/p2/rss"), (GATEWAY_OP, GATEWAY)):
            r = c.post(path, json={"samples": [], "readings": []}, headers=AUTH)
            assert r.status_code == 503 and r.headers["Retry-After"] == "5"
            assert r.json()["errors"][0]["field"] == "server"
            check_answer(op, r)
        health = c.get("/v1/health")
        check_answer(DOC["paths"]["/v1/health"]["get"], health)
        assert health.json()["zenoh"] == "disconnected"
        assert c.request("HEAD", "/v1/health").status_code == 200


def test_health_answer_fits_its_schema_and_names_its_values(client: Any) -> None:
    c, _ = client
    r = c.get("/v1/health")
    check_answer(DOC["paths"]["/v1/health"]["get"], r)
    props = DOC["components"]["schemas"]["Health"]["properties"]
    # the doc's values are the schema's: an app can switch on them
    assert props["zenoh"]["enum"] == ["connected", "disconnected"]
    assert props["status"]["const"] == "ok"
    assert r.json()["status"] == "ok" and r.json()["zenoh"] == "connected"


# -- defects found ------------------------------------------------------------------------------
HUGE = b"9" * 400  # a JSON integer beyond a float's range (Python's reader takes it)


def test_an_integer_rss_beyond_float_range_is_a_rejected_reading_not_a_500(client: Any) -> None:
    c, pub = client
    r = post_raw(c, PHONE, b'{"samples": [{"t": %d, "rss": {"A1": -%s, "A2": -60}}]}' % (NOW, HUGE))
    assert r.status_code == 202, r.json()
    assert r.json()["accepted"] == 1
    [rej] = r.json()["rejected"]
    assert rej["field"] == "samples.0.rss.A1"
    assert rej["reason"] == "RSS -9999999999999999... dBm outside [-120, 0]"
    r = post_raw(c, GATEWAY, b'{"readings": [{"t": %d, "device": "p1", "rss": %s}]}' % (NOW, HUGE))
    assert r.status_code == 202, r.json()
    assert [x["field"] for x in r.json()["rejected"]] == ["readings.0.rss"]
    assert len(pub.sent) == 1


@pytest.mark.parametrize("t", [T_MAX + 1, int(HUGE)], ids=["2**63", "400 digits"])
def test_a_t_beyond_int64_is_a_rejected_sample_and_leaves_the_clock_alone(
    client: Any, t: int
) -> None:
    c, pub = client
    r = c.post(PHONE, json={"samples": [{"t": t, "rss": {"A1": -60}}]}, headers=AUTH)
    assert r.status_code == 202, r.json()
    assert r.json() == {
        "accepted": 0,
        "rejected": [
            {
                "index": 0,
                "field": "samples.0.t",
                "reason": f"Input should be less than or equal to {T_MAX} (got int)",
            }
        ],
    }
    r = c.post(GATEWAY, json={"readings": [{"t": t, "device": "p1", "rss": -60}]}, headers=AUTH)
    assert [x["field"] for x in r.json()["rejected"]] == ["readings.0.t"]
    # the device's next, good batches are neither refused nor shifted by the bad one
    for _ in range(2):
        r = c.post(PHONE, json={"samples": [{"t": NOW, "rss": {"A1": -60}}]}, headers=AUTH)
        assert r.json() == {"accepted": 1, "rejected": []}
    assert [msgpack.unpackb(p)["t"] for _, p in pub.sent] == [NOW, NOW]


def test_a_sent_beyond_int64_is_refused_as_the_envelope(client: Any) -> None:
    c, _ = client
    body = b'{"sent": %s, "samples": [{"t": %d, "rss": {"A1": -60}}]}' % (HUGE, NOW)
    r = post_raw(c, PHONE, body)
    assert (r.status_code, r.json()) == (
        422,
        {"errors": [{"field": "sent", "reason": f"Input should be less than or equal to {T_MAX}"}]},
    )
    check_answer(PHONE_OP, r)
    r = c.post(PHONE, json={"samples": [{"t": NOW, "rss": {"A1": -60}}]}, headers=AUTH)
    assert r.json() == {"accepted": 1, "rejected": []}


def test_openapi_states_the_int64_bound_of_times() -> None:
    schemas = DOC["components"]["schemas"]
    for name in ("PhoneSample", "GatewayReading"):
        assert schemas[name]["properties"]["t"]["maximum"] == T_MAX
    for name in ("PhoneBatch", "GatewayBatch"):
        assert schemas[name]["properties"]["sent"]["anyOf"][0]["maximum"] == T_MAX


def test_a_trailing_slash_is_an_unknown_path_not_a_redirect(client: Any) -> None:
    c, pub = client
    for path in (PHONE + "/", "/v1/health/"):
        r = c.post(path, json={"samples": [{"t": NOW, "rss": {"A1": -60}}]}, headers=AUTH)
        assert (r.status_code, r.json()) == (
            404,
            {"errors": [{"field": "path", "reason": "Not Found"}]},
        )
        assert "location" not in r.headers
    assert pub.sent == []


# -- what an accepted sample becomes on Zenoh (docs/protocol.md, RSS input) ------------------
def test_an_accepted_sample_is_the_protocol_rss_payload_on_zenoh() -> None:
    # one loopback session: its own subscriber receives its puts, no peer to wait for
    with zenoh.open(build_config(loopback_settings(listen=free_port()))) as session:
        sub = session.declare_subscriber("rgbw/lab/rss/**", zenoh.handlers.FifoChannel(100))
        with ZenohPublisher(session) as pub:
            app = create_app(
                site=default_site(),
                tokens=TokenStore((ENTRY,)),
                publisher=pub,
                clock=FakeClock(NOW),
            )
            body = {"sent": NOW, "samples": [{"t": NOW - 5, "rss": {"A1": -61.5, "A2": -70}}]}
            with AppClient(app) as c:
                r = c.post("/v1/sites/lab/phones/phone-7f3a/rss", json=body, headers=AUTH)
            assert r.json() == {"accepted": 1, "rejected": []}
        deadline = time.monotonic() + 5.0
        while (s := sub.try_recv()) is None:
            assert time.monotonic() < deadline, "the accepted sample never arrived"
            time.sleep(0.01)
        sub.undeclare()
    assert str(s.key_expr) == "rgbw/lab/rss/phone-7f3a"
    assert str(s.encoding) == MSGPACK
    payload = msgpack.unpackb(s.payload.to_bytes(), raw=False)
    assert payload == {"t": NOW - 5, "device": "phone-7f3a", "rss": {"A1": -61.5, "A2": -70.0}}
    assert type(payload["t"]) is int
    assert all(type(v) is float for v in payload["rss"].values())
