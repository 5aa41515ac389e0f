"""The OpenAPI description of the bridge, as written to ``docs/phone_bridge.openapi.json``.

Regenerate with ``phone-bridge openapi --out docs/phone_bridge.openapi.json``; a test checks
the file is up to date.
"""

from __future__ import annotations

import json
from typing import Any

from phone_bridge.app import create_app
from phone_bridge.tokens import TokenStore
from rgbw_service.site.default import default_site
from rgbw_service.transport.publisher import MemoryPublisher


def openapi_document() -> dict[str, Any]:
    """The OpenAPI document (independent of any site file or tokens)."""
    app = create_app(site=default_site(), tokens=TokenStore(()), publisher=MemoryPublisher())
    return app.openapi()


def openapi_text() -> str:
    """The document as stable, indented JSON text ending with a newline."""
    return json.dumps(openapi_document(), indent=2, ensure_ascii=False, sort_keys=True) + "\n"
