"""Helpers for testing code that talks to the bridge, without sockets.

:class:`AppClient` drives an ASGI app through ``httpx.ASGITransport`` on its own event loop
(starlette's ``TestClient`` warns about httpx, which the test suite turns into errors).
"""

from __future__ import annotations

import asyncio
from types import TracebackType
from typing import Any

import httpx
from starlette.types import ASGIApp


class AppClient:
    """A synchronous HTTP client bound to one ASGI app; use as a context manager."""

    def __init__(self, app: ASGIApp, *, base_url: str = "http://bridge.test") -> None:
        self._runner = asyncio.Runner()
        self._client = httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url=base_url)

    def request(self, method: str, url: str, **kwargs: Any) -> httpx.Response:
        """Send one request (``kwargs`` as for :meth:`httpx.AsyncClient.request`)."""
        return self._runner.run(self._client.request(method, url, **kwargs))

    def get(self, url: str, **kwargs: Any) -> httpx.Response:
        return self.request("GET", url, **kwargs)

    def post(self, url: str, **kwargs: Any) -> httpx.Response:
        return self.request("POST", url, **kwargs)

    def close(self) -> None:
        self._runner.run(self._client.aclose())
        self._runner.close()

    def __enter__(self) -> AppClient:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
