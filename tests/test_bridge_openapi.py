"""The OpenAPI description in docs/ is the app's."""

from __future__ import annotations

from pathlib import Path

from phone_bridge.openapi import openapi_document, openapi_text

DOC = Path(__file__).resolve().parents[1] / "docs" / "phone_bridge.openapi.json"


def test_docs_openapi_is_up_to_date() -> None:
    assert DOC.read_text(encoding="utf-8") == openapi_text(), (
        "docs/phone_bridge.openapi.json is stale: run "
        "'phone-bridge openapi --out docs/phone_bridge.openapi.json'"
    )


def test_openapi_lists_the_versioned_endpoints() -> None:
    doc = openapi_document()
    assert set(doc["paths"]) >= {
        "/v1/sites/{site}/phones/{device}/rss",
        "/v1/sites/{site}/gateways/{antenna}/rss",
        "/v1/health",
    }
    post = doc["paths"]["/v1/sites/{site}/phones/{device}/rss"]["post"]
    assert post["requestBody"]["content"]["application/json"]["schema"]["$ref"].endswith(
        "/PhoneBatch"
    )
    assert {"202", "401", "403", "413", "429"} <= set(post["responses"])
    assert "PhoneSample" in doc["components"]["schemas"]
