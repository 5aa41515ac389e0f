"""Where rgbw programs put their msgpack payloads: the :class:`Publisher` protocol.

- :class:`MemoryPublisher` keeps every ``(key, payload)`` in a list, for tests.
- :class:`ZenohPublisher` declares one Zenoh publisher per key (kept in a bounded LRU, so a
  stream of new device ids cannot grow it without limit) and puts the bytes with encoding
  ``application/msgpack``. Its congestion control defaults to ``BLOCK`` and reliability to
  ``RELIABLE``: a payload handed to it is not dropped locally when the link is busy; the put
  waits instead, so callers on an event loop should call it from a worker thread. It also tells
  whether any subscriber matches a key (:class:`MatchingPublisher`): a put that none matches
  (no router, no subscriber) reaches no one.

Both are safe to call from several threads.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from types import TracebackType
from typing import Protocol, runtime_checkable

import zenoh

from rgbw_service.errors import InputError
from rgbw_service.transport._compat import is_matching, undeclare
from rgbw_service.transport.encoding import msgpack_encoding


@runtime_checkable
class Publisher(Protocol):
    """Puts payload bytes on a key expression."""

    def put(self, key: str, payload: bytes) -> None:
        """Publish ``payload`` on ``key``; returns once the transport has taken it."""
        ...

    def close(self) -> None:
        """Release what the publisher declared (idempotent)."""
        ...


@runtime_checkable
class MatchingPublisher(Publisher, Protocol):
    """A :class:`Publisher` that can tell whether anyone subscribes to a key."""

    def matching(self, key: str) -> bool | None:
        """Whether a subscriber matches ``key`` now; None before the first put on ``key``."""
        ...


class MemoryPublisher:
    """A :class:`Publisher` that records what it is given, in order, in :attr:`sent`."""

    def __init__(self) -> None:
        self.sent: list[tuple[str, bytes]] = []
        self._lock = threading.Lock()
        self.closed = False

    def put(self, key: str, payload: bytes) -> None:
        if self.closed:
            raise InputError("MemoryPublisher.put: the publisher is closed")
        with self._lock:
            self.sent.append((key, bytes(payload)))

    def close(self) -> None:
        self.closed = True


class ZenohPublisher:
    """A :class:`Publisher` on a Zenoh session (closed by its owner, not here).

    Parameters
    ----------
    session : an open Zenoh session.
    max_keys : how many declared publishers to keep; the least recently used is undeclared.
    congestion_control : ``zenoh.CongestionControl.BLOCK`` (default, nothing dropped locally)
        or ``DROP`` (never waits; may drop under congestion).
    """

    def __init__(
        self,
        session: zenoh.Session,
        *,
        max_keys: int = 4096,
        congestion_control: zenoh.CongestionControl | None = None,
    ) -> None:
        if max_keys < 1:
            raise InputError(f"max_keys: expected at least 1, got {max_keys}")
        self._session = session
        self._max_keys = max_keys
        self._cc = (
            zenoh.CongestionControl.BLOCK if congestion_control is None else congestion_control
        )
        self._encoding = msgpack_encoding()
        self._pubs: OrderedDict[str, zenoh.Publisher] = OrderedDict()
        self._lock = threading.Lock()
        self._closed = False

    def _publisher(self, key: str) -> zenoh.Publisher:
        with self._lock:
            if self._closed:
                raise InputError("ZenohPublisher.put: the publisher is closed")
            pub = self._pubs.get(key)
            if pub is not None:
                self._pubs.move_to_end(key)
                return pub
            pub = self._session.declare_publisher(
                key,
                encoding=self._encoding,
                congestion_control=self._cc,
                reliability=zenoh.Reliability.RELIABLE,
            )
            self._pubs[key] = pub
            if len(self._pubs) > self._max_keys:
                _, old = self._pubs.popitem(last=False)
                undeclare(old)
            return pub

    def put(self, key: str, payload: bytes) -> None:
        self._publisher(key).put(payload)

    def matching(self, key: str) -> bool | None:
        """Whether a subscriber matches ``key`` (Zenoh's matching status, about 1 µs)."""
        with self._lock:
            pub = self._pubs.get(key)
        return None if pub is None else is_matching(pub)

    @property
    def keys(self) -> tuple[str, ...]:
        """Keys with a declared publisher, least recently used first."""
        with self._lock:
            return tuple(self._pubs)

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            pubs = list(self._pubs.values())
            self._pubs.clear()
        for pub in pubs:
            undeclare(pub)

    def __enter__(self) -> ZenohPublisher:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
