"""``rgbw-serve`` on Zenoh: subscribers, state queryables, presence and publishers around a
:class:`~rgbw_service.serve.service.Service`.

Subscriber callbacks only hand ``(key, bytes, arrival ms)`` to the service's inbox; queryables
reply with bytes the compute thread already serialised. Everything else runs in the service's
worker threads.
"""

from __future__ import annotations

import logging
from types import TracebackType
from typing import Any

import zenoh

from rgbw_service.serve.service import Service
from rgbw_service.transport._compat import undeclare
from rgbw_service.transport.encoding import msgpack_encoding, reply_error
from rgbw_service.transport.presence import Presence
from rgbw_service.wire import keys

log = logging.getLogger(__name__)

ROLE = "serve"


class ServeNode:
    """Declare everything ``rgbw-serve`` needs on ``session``; a context manager.

    Parameters
    ----------
    session : an open Zenoh session (closed by its owner)
    service : the pipeline (built with a :class:`~rgbw_service.transport.publisher.ZenohPublisher`
        on the same session)
    ident : this daemon's id, the ``<id>`` of its status and liveliness keys
    """

    def __init__(self, session: zenoh.Session, service: Service, *, ident: str) -> None:
        self.session = session
        self.service = service
        site = service.site.site
        self._encoding = msgpack_encoding()
        self._decls: list[Any] = []
        fg_key, rss_key = keys.inputs_all(site)
        for k in (fg_key, rss_key):
            self._decls.append(session.declare_subscriber(k, self._on_sample))
        self._decls.append(
            session.declare_queryable(keys.state_occupancy(site), self._on_state_occupancy)
        )
        self._decls.append(
            session.declare_queryable(keys.state_identity(site, "*"), self._on_state_identity)
        )
        self._decls.append(
            session.declare_queryable(keys.state_radio(site, "*"), self._on_state_radio)
        )
        self.presence = Presence(
            session, site=site, role=ROLE, ident=ident, snapshot=service.snapshot
        )
        self._closed = False

    # Zenoh callbacks: no work, no blocking ------------------------------------------------------
    def _on_sample(self, sample: zenoh.Sample) -> None:
        self.service.submit(str(sample.key_expr), sample.payload.to_bytes())

    # Queries are finalised on leaving ``with`` so the querier is answered at once.
    def _on_state_occupancy(self, query: zenoh.Query) -> None:
        with query:
            data = self.service.state_occupancy()
            if data is None:
                reply_error(query, "no occupancy published yet")
                return
            key = keys.state_occupancy(self.service.site.site)
            query.reply(key, data, encoding=self._encoding)

    def _on_state_identity(self, query: zenoh.Query) -> None:
        self._reply_each(query, self.service.state_identity("*"))

    def _on_state_radio(self, query: zenoh.Query) -> None:
        self._reply_each(query, self.service.state_radio("*"))

    def _reply_each(self, query: zenoh.Query, states: list[tuple[str, bytes]]) -> None:
        """Reply with each ``(key, payload)`` the query's key expression intersects."""
        with query:
            asked = zenoh.KeyExpr(str(query.key_expr))
            for key, data in states:
                if asked.intersects(zenoh.KeyExpr(key)):
                    query.reply(key, data, encoding=self._encoding)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.presence.close()
        for d in self._decls:
            undeclare(d)
        self._decls.clear()

    def __enter__(self) -> ServeNode:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
