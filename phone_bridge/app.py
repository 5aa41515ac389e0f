"""The FastAPI application of the phone bridge (``docs/phone_bridge.md``).

Why FastAPI + uvicorn: a well-kept ASGI stack with pydantic at its core (the project's
validation library), an OpenAPI description generated from the same models, a test client on
httpx that needs no sockets, and uvicorn's TLS and HTTP/1.1 keep-alive out of the box.

This module wires the request-handling core (:class:`~phone_bridge.bridge.Bridge`, whose checks
refuse a request as a whole with ``{"errors": [{"field", "reason"}]}``) into FastAPI: the app
factory, the routes, the error handlers and the OpenAPI document. Every response, of any route,
is counted (``requests``, and ``refused_requests`` by status from 400 up); an unexpected
exception is logged with its traceback and answered 500 in the same shape (``field``
``server``, reason ``internal error``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Annotated, Any

from fastapi import FastAPI, Path, Request
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel
from pydantic.json_schema import models_json_schema
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import ClientDisconnect
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from phone_bridge.bridge import UNLINKED_RETRY_S, Bridge, RefusalError
from phone_bridge.clock import Clock, SystemClock
from phone_bridge.ingest import Counters
from phone_bridge.schemas import (
    CHUNK_PATTERN,
    Accepted,
    ErrorBody,
    GatewayBatch,
    Health,
    PhoneBatch,
)
from phone_bridge.settings import BridgeSettings
from phone_bridge.tokens import TokenStore
from rgbw_service.site import Site
from rgbw_service.transport.publisher import Publisher

__all__ = ["API_VERSION", "UNLINKED_RETRY_S", "Bridge", "RefusalError", "create_app"]

API_VERSION = "1.0.0"

log = logging.getLogger(__name__)


def _error(
    status: int, field: str, reason: str, headers: dict[str, str] | None = None
) -> JSONResponse:
    body = {"errors": [{"field": field, "reason": reason}]}
    return JSONResponse(body, status_code=status, headers=headers)


class _Accounting:
    """ASGI middleware: counts every HTTP response, answers an unexpected exception with 500.

    It sits inside Starlette's ``ServerErrorMiddleware``, so no exception reaches that one's
    plain-text 500; the traceback is logged here instead (never sent). A client that went away
    before its body was read is no internal error: nothing is answered, counted or logged above
    debug level.
    """

    def __init__(self, app: ASGIApp, counters: Counters) -> None:
        self.app = app
        self.counters = counters

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        status: int | None = None

        async def send_status(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_status)
        except ClientDisconnect:  # the client went away mid-body (a phone left the wifi)
            log.debug("client went away during %s %s", scope["method"], scope["path"])
        except Exception:
            log.exception("internal error answering %s %s", scope["method"], scope["path"])
            if status is None:  # else the answer has begun: it can only be cut short
                status = 500
                await _error(500, "server", "internal error")(scope, receive, send)
        finally:
            if status is not None:  # None: cancelled (the client went away), nothing answered
                self.counters.add_response(status)


def _body_doc(model: type[BaseModel]) -> dict[str, Any]:
    return {
        "requestBody": {
            "required": True,
            "content": {
                "application/json": {"schema": {"$ref": f"#/components/schemas/{model.__name__}"}}
            },
        },
        "security": [{"bearerAuth": []}],
    }


_HEADERS_DOC: dict[int, dict[str, Any]] = {
    401: {"WWW-Authenticate": {"description": "Bearer", "schema": {"type": "string"}}},
    429: {"Retry-After": {"description": "seconds to wait", "schema": {"type": "integer"}}},
    503: {"Retry-After": {"description": "seconds to wait", "schema": {"type": "integer"}}},
}


def _error_doc(*codes: int) -> dict[int | str, dict[str, Any]]:
    doc: dict[int | str, dict[str, Any]] = {}
    for c in codes:
        doc[c] = {"model": ErrorBody, "description": "refused as a whole"}
        if c in _HEADERS_DOC:
            doc[c]["headers"] = _HEADERS_DOC[c]
    doc[503] = {
        "model": ErrorBody,
        "description": "the bridge reaches no Zenoh router or peer; nothing was published "
        "(field 'server'; retry after Retry-After seconds)",
        "headers": _HEADERS_DOC[503],
    }
    return {**doc, **_INTERNAL_DOC}


_INTERNAL_DOC: dict[int | str, dict[str, Any]] = {
    500: {
        "model": ErrorBody,
        "description": "an unexpected error of the bridge (field 'server', 'internal error')",
    }
}


def _id_param(what: str) -> Any:
    """A path id, a key-expression chunk: declared in the OpenAPI file only (``pattern`` in
    ``json_schema_extra`` is not validated by FastAPI), so the bridge's own checks, in their
    documented order and shape, still answer a bad one (401 before 422 ``path.device``)."""
    return Path(
        description=f"{what} (a key-expression chunk: ASCII letters, digits, '_.:-', not "
        "starting with '.', ':' or '-')",
        json_schema_extra={"pattern": CHUNK_PATTERN},
    )


_Site = Annotated[str, _id_param("the site id, of the site file")]
_Device = Annotated[str, _id_param("the phone's id")]
_Antenna = Annotated[str, _id_param("the gateway antenna's id, of the site file")]


def create_app(
    *,
    site: Site,
    tokens: TokenStore,
    publisher: Publisher,
    settings: BridgeSettings | None = None,
    clock: Clock | None = None,
    connected: Callable[[], bool] | None = None,
) -> FastAPI:
    """The bridge's ASGI app; every dependency is injected so tests are deterministic.

    Parameters
    ----------
    site : the site served (its id and antenna ids).
    tokens : the bearer tokens.
    publisher : where accepted samples go (:class:`~rgbw_service.transport.ZenohPublisher`,
        or a :class:`~rgbw_service.transport.MemoryPublisher` in tests).
    settings : limits; defaults to :class:`BridgeSettings()`.
    clock : wall and monotonic clock; defaults to the system's.
    connected : whether the publisher's Zenoh session reaches a router or peer (cheap; called
        per request); while it is False, batches are refused with 503 and ``/v1/health`` says
        ``"zenoh": "disconnected"``. None: always connected (an in-memory publisher).
    """
    bridge = Bridge(
        site=site,
        tokens=tokens,
        publisher=publisher,
        settings=settings or BridgeSettings(),
        clock=clock or SystemClock(),
        connected=connected,
    )
    app = FastAPI(
        title="rgbw phone bridge",
        version=API_VERSION,
        # a path with a trailing slash is an unknown path (404 in the ErrorBody shape, as
        # documented), not a bodiless 307 that behind a TLS proxy may point at http://
        redirect_slashes=False,
        description=(
            "HTTP ingest of phones' RSS samples for rgbw; see docs/phone_bridge.md. Unknown "
            "paths answer 404 and other methods 405, in the ErrorBody shape (field 'path')."
        ),
    )
    app.state.bridge = bridge
    app.add_middleware(_Accounting, counters=bridge.counters)

    @app.exception_handler(RefusalError)
    async def _refusal(request: Request, exc: RefusalError) -> JSONResponse:
        return _error(exc.status, exc.field, exc.reason, exc.headers)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        return _error(exc.status_code, "path", str(exc.detail), dict(exc.headers or {}))

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        err = exc.errors()[0]
        return _error(422, ".".join(str(p) for p in err["loc"]), str(err["msg"]))

    accepted_doc: dict[int | str, dict[str, Any]] = {
        202: {"model": Accepted, "description": "batch checked; good samples published"}
    }

    @app.post(
        "/v1/sites/{site}/phones/{device:path}/rss",
        status_code=202,
        response_model=None,
        responses={**accepted_doc, **_error_doc(400, 401, 403, 404, 408, 413, 415, 422, 429)},
        openapi_extra=_body_doc(PhoneBatch),
        summary="Post a batch of one phone's RSS samples",
    )
    async def post_phone(request: Request, site: _Site, device: _Device) -> JSONResponse:
        return await bridge.phone(request, site, device)

    @app.post(
        "/v1/sites/{site}/gateways/{antenna:path}/rss",
        status_code=202,
        response_model=None,
        responses={**accepted_doc, **_error_doc(400, 401, 403, 404, 408, 413, 415, 422, 429)},
        openapi_extra=_body_doc(GatewayBatch),
        summary="Post a batch of one gateway antenna's readings",
    )
    async def post_gateway(request: Request, site: _Site, antenna: _Antenna) -> JSONResponse:
        return await bridge.gateway(request, site, antenna)

    @app.get(
        "/v1/health",
        response_model=Health,
        responses=_INTERNAL_DOC,
        summary="Liveness of the bridge",
    )
    async def health() -> Health:
        return bridge.health()

    @app.head("/v1/health", include_in_schema=False)  # load balancers' and uptime probes
    async def health_head() -> Response:
        bridge.health()
        return Response(status_code=200, media_type="application/json")

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            doc = get_openapi(
                title=app.title, version=app.version, description=app.description, routes=app.routes
            )
            _, defs = models_json_schema(
                [(PhoneBatch, "validation"), (GatewayBatch, "validation")],
                ref_template="#/components/schemas/{model}",
            )
            # the batch limit is a setting (413 beyond it): the served document states this
            # bridge's, docs/phone_bridge.openapi.json the default
            for name, items in (("PhoneBatch", "samples"), ("GatewayBatch", "readings")):
                defs["$defs"][name]["properties"][items]["maxItems"] = bridge.settings.max_samples
            comps = doc.setdefault("components", {})
            comps.setdefault("schemas", {}).update(defs["$defs"])
            comps["securitySchemes"] = {
                "bearerAuth": {
                    "type": "http",
                    "scheme": "bearer",
                    "description": "pbt_<id>_<secret>, from 'phone-bridge token add'",
                }
            }
            app.openapi_schema = doc
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app
