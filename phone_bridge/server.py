"""Run the bridge: a Zenoh session, the presence of role ``bridge``, and uvicorn.

``main(config)`` in the shape of zenoh-python's examples: everything lives inside
``with open_session(conf) as session:`` (``zenoh.open``, with a session that cannot open
reported as a :class:`~rgbw_service.transport.TransportError`) and is closed on the way out
(Ctrl-C or SIGTERM stop uvicorn, which returns here, and the bridge exits 0 like the other
daemons, see :func:`run_until_stopped`). While the session reaches no router or
peer (:func:`zenoh_linked`), batches are answered 503 rather than 202 for samples nobody gets.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import logging
import re
import signal
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h11
import uvicorn
import zenoh
from fastapi import FastAPI
from uvicorn.protocols.http.h11_impl import H11Protocol

from phone_bridge.app import create_app
from phone_bridge.settings import BridgeSettings
from phone_bridge.tokens import TokenStore
from rgbw_service.errors import InputError
from rgbw_service.site import Site
from rgbw_service.transport import (
    Presence,
    ZenohPublisher,
    ZenohSettings,
    build_config,
    open_session,
)

log = logging.getLogger(__name__)


def default_ident() -> str:
    """``<hostname>`` turned into a key-expression chunk (the bridge's id in presence keys)."""
    name = re.sub(r"[^A-Za-z0-9_.:\-]", "-", socket.gethostname()) or "bridge"
    return name if re.match(r"^[A-Za-z0-9_]", name) else "h" + name


def zenoh_linked(session: zenoh.Session) -> Callable[[], bool]:
    """Whether ``session`` reaches at least one router or peer now (about a microsecond): with
    neither, nothing it publishes can be received, so the bridge answers 503 instead of 202."""

    def linked() -> bool:
        return bool(session.info.routers_zid() or session.info.peers_zid())

    return linked


def run_until_stopped(server: uvicorn.Server) -> None:
    """Run ``server`` until SIGINT or SIGTERM, then return, so that the ``with`` blocks around
    it close the presence and the Zenoh session.

    uvicorn (≥ 0.29) re-raises a caught signal once it has shut down, against the handler that
    was there before it. With Python's defaults that killed the bridge by SIGTERM (exit 143,
    leaving the session unclosed) or raised KeyboardInterrupt (exit 130). The handlers put here
    only ask the server to stop, so the re-raise is a no-op and a signal that comes before
    uvicorn has installed its own still stops it.
    """
    if threading.current_thread() is threading.main_thread():

        def stop(_sig: int, _frame: object) -> None:
            server.should_exit = True

        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, stop)
    server.run()


KEEP_ALIVE_S = 5
"""How long an idle keep-alive connection stays open (uvicorn's default, set explicitly)."""


class GuardedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a deadline for each request's headers.

    uvicorn bounds only the idle time after an answer (``timeout_keep_alive``, reset by every
    byte that comes), so a client sending a header line now and then (slowloris), or nothing at
    all, held its connection for ever: a guest could use up the bridge's file descriptors. Here
    a connection must deliver complete headers within ``header_timeout`` of being opened or of
    its previous answer (which also bounds the rest of a body the bridge did not read, e.g.
    after a 401), else it is closed. The body's own deadline is the bridge's (408,
    ``body_timeout_s``).
    """

    header_timeout: float = 10.0

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._header_deadline: asyncio.TimerHandle | None = None

    def _arm_header_deadline(self) -> None:
        self._disarm_header_deadline()
        self._header_deadline = self.loop.call_later(self.header_timeout, self._header_timed_out)

    def _disarm_header_deadline(self) -> None:
        if self._header_deadline is not None:
            self._header_deadline.cancel()
            self._header_deadline = None

    def _header_timed_out(self) -> None:
        self._header_deadline = None
        if not self.transport.is_closing():
            with contextlib.suppress(h11.LocalProtocolError):
                self.conn.send(h11.ConnectionClosed())
            self.transport.close()

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm_header_deadline()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm_header_deadline()
        super().connection_lost(exc)

    def handle_events(self) -> None:
        cycle = self.cycle
        super().handle_events()
        if self.cycle is not cycle:  # a request's headers came: the app has it now
            self._disarm_header_deadline()

    def on_response_complete(self) -> None:
        self._arm_header_deadline()  # before: a pipelined request handled inside disarms it
        super().on_response_complete()


def uvicorn_config(app: FastAPI, options: ServeOptions, settings: BridgeSettings) -> uvicorn.Config:
    """The uvicorn configuration of the bridge: its address and TLS, no ``Server`` header, and
    the connection limits of ``settings`` (``max_connections``, ``header_timeout_s``)."""

    class Protocol(GuardedH11Protocol):
        header_timeout = settings.header_timeout_s

    return uvicorn.Config(
        app,
        host=options.host,
        port=options.port,
        ssl_certfile=None if options.tls_cert is None else str(options.tls_cert),
        ssl_keyfile=None if options.tls_key is None else str(options.tls_key),
        log_level=options.log_level,
        server_header=False,
        http=Protocol,
        limit_concurrency=settings.max_connections,
        timeout_keep_alive=KEEP_ALIVE_S,
    )


def plaintext_warning(options: ServeOptions) -> str | None:
    """The warning for serving plain HTTP beyond loopback (tokens would cross the network in
    clear), or None."""
    if options.tls_cert is not None:
        return None
    try:
        loopback = ipaddress.ip_address(options.host).is_loopback
    except ValueError:  # a host name
        loopback = options.host == "localhost"
    if loopback:
        return None
    return (
        f"serving plain HTTP on {options.host}: bearer tokens and samples cross the network "
        "in clear; give --tls-cert and --tls-key, or listen on 127.0.0.1 behind a TLS proxy"
    )


@dataclass(frozen=True)
class ServeOptions:
    """Where and how to listen for HTTP."""

    host: str = "127.0.0.1"
    port: int = 8080
    tls_cert: Path | None = None
    tls_key: Path | None = None
    ident: str = "bridge"
    log_level: str = "info"

    def __post_init__(self) -> None:
        if (self.tls_cert is None) != (self.tls_key is None):
            raise InputError(
                "--tls-cert, --tls-key: give both (a certificate and its key) or neither"
            )
        for p in (self.tls_cert, self.tls_key):
            if p is not None and not p.is_file():
                raise InputError(f"{p}: no such file (TLS certificate or key)")
        if not 0 <= self.port <= 65535:
            raise InputError(f"--port: expected 0..65535, got {self.port}")


def serve(
    *,
    site: Site,
    tokens: TokenStore,
    zenoh_settings: ZenohSettings,
    options: ServeOptions,
    settings: BridgeSettings | None = None,
) -> int:
    """Serve until interrupted; returns the exit code."""
    conf = build_config(zenoh_settings)
    with open_session(conf) as session, ZenohPublisher(session) as publisher:
        app = create_app(
            site=site,
            tokens=tokens,
            publisher=publisher,
            settings=settings,
            connected=zenoh_linked(session),
        )
        snapshot = app.state.bridge.status_snapshot
        with Presence(
            session, site=site.site, role="bridge", ident=options.ident, snapshot=snapshot
        ):
            config = uvicorn_config(app, options, app.state.bridge.settings)
            warning = plaintext_warning(options)
            if warning is not None:
                log.warning("%s", warning)
            scheme = "https" if options.tls_cert else "http"
            log.info(
                "phone bridge for site %r on %s://%s:%d",
                site.site,
                scheme,
                options.host,
                options.port,
            )
            run_until_stopped(uvicorn.Server(config))
    return 0
