"""The phone bridge's answers to odd bodies, its 500s, and the counting of every response."""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from phone_bridge import FakeClock, TokenStore, create_app
from phone_bridge.openapi import openapi_document
from phone_bridge.testing import AppClient
from phone_bridge.tokens import new_token
from rgbw_service.site.default import default_site
from rgbw_service.transport import MemoryPublisher

NOW = 1_700_000_000_000
TOKEN, ENTRY = new_token(name="app", sites=["lab"], n=256)
HEADERS = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}
PHONE = "/v1/sites/lab/phones/ph/rss"
GOOD = json.dumps({"sent": NOW, "samples": [{"t": NOW, "rss": {"A1": -60.0}}]})
DOC = Path(__file__).resolve().parents[1] / "docs" / "phone_bridge.md"


class BrokenPublisher(MemoryPublisher):
    def put(self, key: str, payload: bytes) -> None:
        raise RuntimeError("the publisher broke")


def _client(publisher: MemoryPublisher | None = None) -> Iterator[tuple[AppClient, Any]]:
    app = create_app(
        site=default_site(),
        tokens=TokenStore((ENTRY,)),
        publisher=publisher or MemoryPublisher(),
        clock=FakeClock(NOW),
    )
    with AppClient(app) as client:
        yield client, app.state.bridge


@pytest.fixture
def bridge() -> Iterator[tuple[AppClient, Any]]:
    yield from _client()


def err(field: str, reason: str) -> dict[str, Any]:
    return {"errors": [{"field": field, "reason": reason}]}


@pytest.mark.parametrize("depth", [2000, 100_000])
def test_deeply_nested_json_is_a_400(bridge: tuple[AppClient, Any], depth: int) -> None:
    client, _ = bridge
    body = '{"samples": ' + "[" * depth + "]" * depth + "}"
    r = client.post(PHONE, content=body.encode(), headers=HEADERS)
    assert (r.status_code, r.json()) == (400, err("body", "not JSON: nested too deeply to read"))


@pytest.mark.parametrize(
    ("encoding", "reason"),
    [
        ("utf-16", "not JSON: not UTF-8 (invalid start byte at byte 0)"),  # with its BOM
        ("utf-32", "not JSON: not UTF-8 (invalid start byte at byte 0)"),
        ("latin-1", "not JSON: not UTF-8 (invalid continuation byte at byte "),
        ("utf-16-le", "not JSON: not UTF-8 (invalid continuation byte at byte "),  # no BOM
    ],
)
def test_a_body_that_is_not_utf8_is_a_400(
    bridge: tuple[AppClient, Any], encoding: str, reason: str
) -> None:
    client, state = bridge
    body = GOOD.replace("}]}", '}], "x": "é"}').encode(encoding)
    r = client.post(PHONE, content=body, headers=HEADERS)
    assert r.status_code == 400
    assert r.json()["errors"][0]["field"] == "body"
    assert r.json()["errors"][0]["reason"].startswith(reason)
    assert state.publisher.sent == []


def test_utf8_with_or_without_a_byte_order_mark_is_accepted(
    bridge: tuple[AppClient, Any],
) -> None:
    client, _ = bridge
    for encoding in ("utf-8", "utf-8-sig"):
        r = client.post(PHONE, content=GOOD.encode(encoding), headers=HEADERS)
        assert (r.status_code, r.json()) == (202, {"accepted": 1, "rejected": []})


def test_every_response_is_counted(bridge: tuple[AppClient, Any]) -> None:
    client, state = bridge
    assert client.get("/v1/nope").status_code == 404
    assert client.get(PHONE).status_code == 405
    assert client.get("/v1/health").status_code == 200
    assert client.post(PHONE, content=GOOD).status_code == 401
    assert client.post(PHONE, content=GOOD.encode(), headers=HEADERS).status_code == 202
    snap = state.status_snapshot()
    assert snap["requests"] == 5
    assert snap["refused_requests"] == {"401": 1, "404": 1, "405": 1}
    assert (snap["accepted_samples"], snap["rejected_items"]) == (1, 0)
    assert snap["counters"] == {k: snap[k] for k in snap["counters"]}  # the same, nested too
    assert set(snap["counters"]) == {
        "requests", "accepted_samples", "rejected_items", "refused_requests"
    }  # fmt: skip


def test_an_unexpected_error_is_a_counted_500_in_the_documented_shape(
    caplog: pytest.LogCaptureFixture,
) -> None:
    for client, state in _client(BrokenPublisher()):
        with caplog.at_level(logging.ERROR, logger="phone_bridge.app"):
            r = client.post(PHONE, content=GOOD.encode(), headers=HEADERS)
        assert (r.status_code, r.json()) == (500, err("server", "internal error"))
        assert r.headers["content-type"] == "application/json"
        snap = state.status_snapshot()
        assert snap["requests"] == 1 and snap["refused_requests"] == {"500": 1}
    (record,) = [r for r in caplog.records if r.name == "phone_bridge.app"]
    assert record.exc_info is not None and "the publisher broke" in str(record.exc_info[1])
    assert f"POST {PHONE}" in record.getMessage()


def test_500_is_declared_and_404_405_are_described() -> None:
    doc = openapi_document()
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            assert "500" in op["responses"], (path, method)
    assert "other methods 405" in doc["info"]["description"]
    text = " ".join(DOC.read_text(encoding="utf-8").split())
    assert "**405**" in text and "**500**" in text
    assert '{"errors": [{"field": "server", "reason": "internal error"}]}' in text
