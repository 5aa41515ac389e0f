"""The last payload of each device, for a state queryable (``state/identity/<device>``,
``state/radio/<device>``).

A device is answered for ``ttl_ms`` after its last update, by the clock of the query against
the update's ``published`` time, also once frames stop; :meth:`LastPerDevice.sweep` forgets
older ones, so that memory stays bounded when phones change their addresses. Not thread-safe:
the :class:`~rgbw_service.serve.service.Service` holds its lock around every call.
"""

from __future__ import annotations

from collections.abc import Iterable


class LastPerDevice:
    """device → (published, UNIX ms by the service's clock; payload bytes)."""

    def __init__(self, ttl_ms: int) -> None:
        self.ttl_ms = int(ttl_ms)
        self._last: dict[str, tuple[int, bytes]] = {}

    def __len__(self) -> int:
        return len(self._last)

    def __contains__(self, device: object) -> bool:
        return device in self._last

    def update(self, published: int, payloads: Iterable[tuple[str, bytes]]) -> None:
        self._last.update((d, (published, data)) for d, data in payloads)

    def answer(self, now: int, device: str = "*") -> list[tuple[str, bytes]]:
        """``(device, payload)`` of ``device`` (``*``: every device) updated within ``ttl_ms``
        before ``now``."""
        horizon = now - self.ttl_ms
        return [
            (d, data)
            for d, (published, data) in list(self._last.items())
            if published >= horizon and (device == "*" or d == device)
        ]

    def sweep(self, now: int) -> None:
        """Forget the devices last updated more than ``ttl_ms`` before ``now``."""
        horizon = now - self.ttl_ms
        for d in [d for d, (published, _) in self._last.items() if published < horizon]:
            del self._last[d]
