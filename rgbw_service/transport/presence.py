"""Say who is alive and how it is doing: a liveliness token and a status queryable.

A program (``rgbw-serve``, the camera agent, the phone bridge) declares, for its ``role`` and
``id`` on a site:

- the liveliness token ``rgbw/<site>/alive/<role>/<id>`` — a liveliness subscriber with
  ``history=True`` on ``rgbw/<site>/alive/**`` sees who is up, and is told when one goes away;
- the queryable ``rgbw/<site>/status/<role>/<id>`` — a ``get`` receives one reply, a msgpack map
  (encoding ``application/msgpack``) built by :func:`status_payload`::

      {"t": <UNIX ms of the reply>, "site": str, "role": str, "id": str,
       "uptime_s": float, ...the snapshot's fields (counters, "health", ...)}

The snapshot comes from a callable that the worker keeps cheap: it must return a ready mapping
(e.g. a copy of counters under a short lock) without I/O or waiting, because it runs inside the
Zenoh callback. If it raises, the query gets an error reply with the reason as UTF-8 text
(``text/plain``).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping
from types import TracebackType
from typing import Any

import zenoh

from rgbw_service.transport._compat import undeclare
from rgbw_service.transport.encoding import MSGPACK, msgpack_encoding, reply_error
from rgbw_service.wire import keys
from rgbw_service.wire.codec import pack

log = logging.getLogger(__name__)

Snapshot = Callable[[], Mapping[str, Any]]


def status_payload(
    *, site: str, role: str, ident: str, uptime_s: float, snapshot: Mapping[str, Any], now_ms: int
) -> bytes:
    """msgpack bytes of a status reply (see the module docstring for the layout)."""
    body: dict[str, Any] = {
        "t": int(now_ms),
        "site": site,
        "role": role,
        "id": ident,
        "uptime_s": float(uptime_s),
    }
    body.update(snapshot)
    return pack(body)


def live_idents(session: zenoh.Session, site: str, role: str, timeout_s: float = 1.0) -> list[str]:
    """The ids of the programs of ``role`` on ``site`` whose liveliness token ``session`` can
    see now (sorted; waits at most ``timeout_s`` for the answers)."""
    prefix = keys.alive_all(site, role).removesuffix("*")
    found = set()
    for reply in session.liveliness().get(keys.alive_all(site, role), timeout=timeout_s):
        if reply.ok is not None:
            key = str(reply.ok.key_expr)
            if key.startswith(prefix):
                found.add(key.removeprefix(prefix))
    return sorted(found)


class Presence:
    """The liveliness token and status queryable of one program; a context manager.

    Parameters
    ----------
    session : an open Zenoh session (closed by its owner, not here).
    site, role, ident : key-expression chunks naming the program, e.g. ``"lab", "bridge", "b1"``.
    snapshot : returns the current status fields; must not block (see the module docstring).
    clock : wall clock in seconds (injectable for tests).
    """

    def __init__(
        self,
        session: zenoh.Session,
        *,
        site: str,
        role: str,
        ident: str,
        snapshot: Snapshot,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.site = site
        self.role = role
        self.ident = ident
        self.alive_key = keys.alive(site, role, ident)
        self.status_key = keys.status(site, role, ident)
        self._snapshot = snapshot
        self._clock = clock
        self._started = time.monotonic()
        self._encoding = msgpack_encoding()
        self._queryable = session.declare_queryable(self.status_key, self._on_query)
        self._token = session.liveliness().declare_token(self.alive_key)
        self._closed = False

    def _on_query(self, query: zenoh.Query) -> None:
        # Runs in a Zenoh thread: only read the ready snapshot, serialise it and reply. The
        # query is dropped on leaving ``with`` (finalising it for the querier), not whenever
        # the garbage collector gets to it.
        with query:
            try:
                payload = status_payload(
                    site=self.site,
                    role=self.role,
                    ident=self.ident,
                    uptime_s=time.monotonic() - self._started,
                    snapshot=self._snapshot(),
                    now_ms=round(self._clock() * 1000.0),
                )
            except Exception as exc:  # a broken snapshot must not kill the Zenoh thread
                reason = f"status snapshot failed: {exc}"
                log.warning("%s: %s", self.status_key, reason)
                reply_error(query, reason)
                return
            query.reply(self.status_key, payload, encoding=self._encoding)

    def close(self) -> None:
        """Withdraw the token and the queryable (idempotent)."""
        if self._closed:
            return
        self._closed = True
        undeclare(self._token)
        undeclare(self._queryable)

    def __enter__(self) -> Presence:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


__all__ = ["MSGPACK", "Presence", "Snapshot", "status_payload"]
