"""The request-handling core of the phone bridge: one site's checks, ingest and publishing.

:class:`Bridge` runs the checks, in this order, each refusing the request as a whole with a
:class:`RefusalError` (answered as ``{"errors": [{"field", "reason"}]}`` by
:mod:`phone_bridge.app`): bearer token (401), the token's rate (429), the token's sites (403),
the site (404), the path ids (422, or 404 for an unknown gateway antenna), the Zenoh link (503:
the session reaches no router or peer, so nothing published would be received),
``Content-Type`` (415), body size (413) and time (408), JSON (400; also a key repeated in one
object), the envelope (422), batch size (413), the source's rate (429). Then each sample is
checked on its own (:mod:`phone_bridge.ingest`) and the good ones are published.

Publishing runs in a worker thread (the Zenoh publisher may wait under congestion rather than
drop); the answer is sent once every accepted sample has been handed to the publisher. The
ingest state (clock offsets, rate buckets) lives on the event loop thread only.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable
from typing import Any

from fastapi import Request
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool

from phone_bridge._version import __version__
from phone_bridge.clock import Clock
from phone_bridge.ingest import Counters, GatewayEnvelope, Ingest, Outcome, PhoneEnvelope
from phone_bridge.ratelimit import RateLimiter
from phone_bridge.schemas import Accepted, Health
from phone_bridge.settings import BridgeSettings
from phone_bridge.tokens import TokenEntry, TokenStore
from rgbw_service.errors import PayloadError
from rgbw_service.site import Site
from rgbw_service.transport.publisher import Publisher
from rgbw_service.wire.keys import check_chunk

_REALM = 'Bearer realm="phone-bridge"'
UNLINKED_RETRY_S = 5
"""``Retry-After`` of a 503 while the Zenoh session reaches no router or peer (a client
session reconnects within seconds of its router coming back)."""

VERIFY_RATE = 1.0
VERIFY_BURST = 10.0
"""Secrets not yet verified that are checked (one scrypt each) per second per token id, and at
once: a correct one is checked once per process, so only wrong ones meet the limit."""


class _DuplicateKeyError(ValueError):
    """A JSON object of the body names one key twice (``json`` would keep the last value)."""

    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``object_pairs_hook`` of the body's JSON reader: an object, refusing a repeated key.

    RFC 8259 leaves a repeated name to the reader; Python's keeps the last value, so a phone's
    ``{"device": "a", "device": "b"}`` would lose a value without a word.
    """
    obj = dict(pairs)
    if len(obj) != len(pairs):  # rare: find the first repeated key only then
        seen: set[str] = set()
        for key, _ in pairs:
            if key in seen:
                raise _DuplicateKeyError(key)
            seen.add(key)
    return obj


class RefusalError(Exception):
    """A request refused as a whole: HTTP ``status``, the offending ``field`` and the reason."""

    def __init__(
        self, status: int, field: str, reason: str, headers: dict[str, str] | None = None
    ) -> None:
        super().__init__(f"{status} {field}: {reason}")
        self.status = status
        self.field = field
        self.reason = reason
        self.headers = headers or {}


def _envelope_refusal(exc: ValidationError) -> RefusalError:
    err = exc.errors(include_url=False)[0]
    loc = ".".join(str(p) for p in err["loc"]) or "body"
    if err["type"] == "missing":
        return RefusalError(422, loc, "field required")
    if err["type"] == "extra_forbidden":
        return RefusalError(422, loc, "unknown field")
    if err["type"] == "model_type":
        return RefusalError(
            422, "body", f"expected a JSON object, got {type(err['input']).__name__}"
        )
    return RefusalError(422, loc, err["msg"])


class Bridge:
    """The request pipeline of one site; :func:`phone_bridge.app.create_app` wires it into
    FastAPI."""

    def __init__(
        self,
        *,
        site: Site,
        tokens: TokenStore,
        publisher: Publisher,
        settings: BridgeSettings,
        clock: Clock,
        connected: Callable[[], bool] | None = None,
    ) -> None:
        self.site = site
        self.tokens = tokens
        self.publisher = publisher
        self.settings = settings
        self.clock = clock
        self.connected = connected
        self.ingest = Ingest(site, settings)
        self.counters = Counters()
        n = settings.max_tracked_sources
        self.token_limits = RateLimiter(
            rate=settings.token_rate, burst=settings.token_burst, max_keys=n
        )
        self.device_limits = RateLimiter(
            rate=settings.device_rate, burst=settings.device_burst, max_keys=n
        )
        self.gateway_limits = RateLimiter(
            rate=settings.gateway_rate, burst=settings.gateway_burst, max_keys=n
        )
        self.verify_limits = RateLimiter(
            rate=VERIFY_RATE, burst=VERIFY_BURST, max_keys=max(1, len(tokens))
        )
        self.started = time.monotonic()
        self._verifying: dict[str, asyncio.Lock] = {}

    # -- request checks ------------------------------------------------------------------------
    async def authorize(self, request: Request, site: str) -> TokenEntry:
        header = request.headers.get("authorization")
        if header is None:
            raise RefusalError(
                401,
                "headers.authorization",
                "missing 'Authorization: Bearer <token>'",
                {"WWW-Authenticate": _REALM},
            )
        scheme, _, value = header.partition(" ")
        parsed = TokenStore.parse(value.strip()) if scheme.lower() == "bearer" else None
        entry = None if parsed is None else self.tokens.entry(parsed[0])
        if parsed is None or entry is None:
            raise RefusalError(
                401,
                "headers.authorization",
                "not a valid bearer token",
                {"WWW-Authenticate": _REALM + ', error="invalid_token"'},
            )
        if not self.tokens.is_cached(entry, parsed[1]):
            # one scrypt at a time per token: concurrent first requests wait for it, then hit
            # the cache instead of each paying tens of milliseconds of CPU
            lock = self._verifying.setdefault(entry.id, asyncio.Lock())
            async with lock:
                ok = self.tokens.is_cached(entry, parsed[1])
                if not ok:
                    self._charge_verification(entry.id)
                    ok = await run_in_threadpool(self.tokens.verify, entry, parsed[1])
            if not ok:
                raise RefusalError(
                    401,
                    "headers.authorization",
                    "not a valid bearer token",
                    {"WWW-Authenticate": _REALM + ', error="invalid_token"'},
                )
        wait = self.token_limits.acquire(entry.id, 1.0, self.clock.monotonic())
        if wait > 0:
            raise self._too_many(
                "headers.authorization",
                f"token {entry.name!r}",
                wait,
                self.settings.token_rate,
                "requests",
            )
        if site not in entry.sites:
            raise RefusalError(
                403,
                "path.site",
                f"the token {entry.name!r} may not write site {site!r} "
                f"(it may write: {', '.join(entry.sites)})",
            )
        if site != self.site.site:
            raise RefusalError(
                404, "path.site", f"this bridge serves site {self.site.site!r}, not {site!r}"
            )
        return entry

    def _charge_verification(self, ident: str) -> None:
        """Refuse (429) one more scrypt for token ``ident`` beyond :data:`VERIFY_RATE`.

        The token id is public, the secret is not: without this, anyone who saw an id could
        make the bridge run one scrypt (tens of ms, 16 MiB) per request with a wrong secret,
        and the requests queued behind them would hold every connection.
        """
        wait = self.verify_limits.acquire(ident, 1.0, self.clock.monotonic())
        if wait > 0:
            retry = RateLimiter.retry_after(wait)
            raise RefusalError(
                429,
                "headers.authorization",
                f"too many secrets to check for token id {ident} ({VERIFY_RATE:g}/s, mostly "
                f"wrong ones); retry in {retry} s",
                {"Retry-After": str(retry)},
            )

    @staticmethod
    def _too_many(field: str, who: str, wait: float, rate: float, unit: str) -> RefusalError:
        retry = RateLimiter.retry_after(wait)
        return RefusalError(
            429,
            field,
            f"rate limit of {who} ({rate:g} {unit}/s) reached; retry in {retry} s",
            {"Retry-After": str(retry)},
        )

    def is_linked(self) -> bool:
        """Whether published samples can reach anyone: the Zenoh session is connected to at
        least one router or peer (always, without a ``connected`` probe)."""
        return self.connected is None or self.connected()

    def check_link(self) -> None:
        """Refuse (503) a batch while nothing it published could be received: the app keeps
        its samples and retries, instead of a 202 for samples that go nowhere."""
        if not self.is_linked():
            raise RefusalError(
                503,
                "server",
                "the bridge is not connected to Zenoh (no router or peer reachable); nothing "
                f"was published: retry in {UNLINKED_RETRY_S} s",
                {"Retry-After": str(UNLINKED_RETRY_S)},
            )

    async def read_json(self, request: Request) -> Any:
        ctype = request.headers.get("content-type", "")
        if ctype.split(";")[0].strip().lower() != "application/json":
            raise RefusalError(
                415,
                "headers.content-type",
                f"expected application/json, got {ctype or 'nothing'!r}",
            )
        limit = self.settings.max_body_bytes
        declared = request.headers.get("content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            raise RefusalError(413, "body", f"body is {int(declared)} bytes; at most {limit}")
        chunks: list[bytes] = []
        size = 0
        timeout_s = self.settings.body_timeout_s
        try:
            async with asyncio.timeout(timeout_s):
                async for chunk in request.stream():
                    size += len(chunk)
                    if size > limit:
                        raise RefusalError(
                            413, "body", f"body is more than {limit} bytes; at most {limit}"
                        )
                    chunks.append(chunk)
        except TimeoutError:
            # a client that sends its body slowly (slowloris) does not hold the request open
            raise RefusalError(
                408,
                "body",
                f"body not received within {timeout_s:g} s ({size} bytes came)",
                {"Connection": "close"},
            ) from None
        raw = b"".join(chunks)
        try:
            # strictly UTF-8 (json.loads of bytes would also take UTF-16 and UTF-32); a UTF-8
            # byte order mark is ignored, as RFC 8259 allows
            text = raw.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise RefusalError(
                400, "body", f"not JSON: not UTF-8 ({exc.reason} at byte {exc.start})"
            ) from None
        try:
            return json.loads(text, object_pairs_hook=_unique_keys)
        except _DuplicateKeyError as exc:
            shown = exc.key if len(exc.key) <= 40 else exc.key[:37] + "..."
            raise RefusalError(
                400,
                "body",
                f"duplicate key {shown!r} in one JSON object: expected each key once, got it "
                "twice (only one of the values could be kept)",
            ) from None
        except ValueError as exc:  # JSONDecodeError
            raise RefusalError(400, "body", f"not JSON: {exc}") from None
        except RecursionError:
            raise RefusalError(400, "body", "not JSON: nested too deeply to read") from None

    def check_batch_size(self, n: int, what: str) -> None:
        if n > self.settings.max_samples:
            raise RefusalError(
                413, what, f"{n} items in one batch; at most {self.settings.max_samples}"
            )

    async def publish(self, outcome: Outcome) -> JSONResponse:
        if outcome.messages:
            await run_in_threadpool(self._put_all, outcome.messages)
        self.counters.add_samples(accepted=len(outcome.messages), rejected=len(outcome.rejected))
        body = Accepted(accepted=len(outcome.messages), rejected=outcome.rejected)
        return JSONResponse(body.model_dump(mode="json"), status_code=202)

    def _put_all(self, messages: list[tuple[str, bytes]]) -> None:
        for key, payload in messages:
            self.publisher.put(key, payload)

    # -- endpoints -----------------------------------------------------------------------------
    async def phone(self, request: Request, site: str, device: str) -> JSONResponse:
        now = self.clock.now_ms()
        await self.authorize(request, site)
        try:
            check_chunk(device, "device")
        except PayloadError as exc:
            raise RefusalError(422, "path.device", str(exc)) from None
        self.check_link()
        data = await self.read_json(request)
        try:
            env = PhoneEnvelope.model_validate(data)
        except ValidationError as exc:
            raise _envelope_refusal(exc) from None
        self.check_batch_size(len(env.samples), "samples")
        wait = self.device_limits.acquire(device, float(len(env.samples)), self.clock.monotonic())
        if wait > 0:
            raise self._too_many(
                "path.device", f"device {device!r}", wait, self.settings.device_rate, "samples"
            )
        return await self.publish(self.ingest.phone(device, env, now))

    async def gateway(self, request: Request, site: str, antenna: str) -> JSONResponse:
        now = self.clock.now_ms()
        await self.authorize(request, site)
        if antenna not in self.ingest.antennas:
            known = ", ".join(sorted(self.ingest.antennas)) or "none"
            raise RefusalError(
                404, "path.antenna", f"site {site!r} has no antenna {antenna!r} (known: {known})"
            )
        self.check_link()
        data = await self.read_json(request)
        try:
            env = GatewayEnvelope.model_validate(data)
        except ValidationError as exc:
            raise _envelope_refusal(exc) from None
        self.check_batch_size(len(env.readings), "readings")
        wait = self.gateway_limits.acquire(
            antenna, float(len(env.readings)), self.clock.monotonic()
        )
        if wait > 0:
            raise self._too_many(
                "path.antenna", f"gateway {antenna!r}", wait, self.settings.gateway_rate, "readings"
            )
        return await self.publish(self.ingest.gateway(antenna, env, now))

    def health(self) -> Health:
        return Health(
            status="ok",
            zenoh="connected" if self.is_linked() else "disconnected",
            site=self.site.site,
            version=__version__,
            uptime_s=round(time.monotonic() - self.started, 3),
        )

    def status_snapshot(self) -> dict[str, Any]:
        """Counters for the Zenoh status queryable (cheap, thread-safe): under ``counters``, as
        the camera agent and rgbw-serve give theirs, and at top level as well (where the first
        readers of the bridge's status found them; docs/protocol.md)."""
        counters = self.counters.snapshot()
        return {"health": "ok", **counters, "counters": dict(counters)}
