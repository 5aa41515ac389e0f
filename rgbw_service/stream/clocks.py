"""Which devices' RSS comes with a wrong clock: the fuser's counters say *how many* samples were
late, expired or from the future; this says *whose*, for the status queryable.

A gateway publishing straight to Zenoh with a clock a few seconds behind loses most of its
samples as ``expired_rss`` (too old for any frame to come) or ``late_rss`` (its frames already
released), one a few seconds ahead as ``future_rss``: the counters grow, and nothing names the
gateway. :class:`ClockWatch` keeps, per device, the samples of the last ``horizon_ms`` that were
dropped or late for their clock and how far their capture time was from the camera's timeline
when they arrived (``offset_ms``: negative behind, positive ahead; a sample on time shows only
its network delay, a few tens of ms behind). A gateway relays many devices: all of them then
show about the same offset.

Bounded and clock-free: arrival times are passed in, at most ``max_devices`` devices are kept
(the least recently noted is dropped first). A lock guards the state: the ingest thread notes,
the status queryable reports.
"""

from __future__ import annotations

import threading
from collections import OrderedDict, deque
from dataclasses import dataclass, field
from typing import Any

from rgbw_service.errors import InputError

REASONS = ("late", "expired", "future")
"""Why a sample is noted: the fuser's ``late_rss``, ``expired_rss`` and ``future_rss``."""


@dataclass
class _Device:
    offset_ms: int | None = None  # of the newest noted sample with a known timeline
    events: deque[tuple[int, str]] = field(default_factory=deque)  # (arrival, reason), oldest first


class ClockWatch:
    """Devices whose RSS was late, expired or from the future, over the last ``horizon_ms``.

    Parameters
    ----------
    horizon_ms : how far back (arrival time) the samples count, ms
    max_devices : how many devices are kept at most
    """

    def __init__(self, *, horizon_ms: int = 60_000, max_devices: int = 1000) -> None:
        if horizon_ms <= 0:
            raise InputError(f"horizon_ms: expected a positive number of ms, got {horizon_ms}")
        if max_devices < 1:
            raise InputError(f"max_devices: expected 1 or more, got {max_devices}")
        self.horizon_ms = horizon_ms
        self.max_devices = max_devices
        self._devices: OrderedDict[str, _Device] = OrderedDict()  # least recently noted first
        self._lock = threading.Lock()

    def _prune(self, d: _Device, now_ms: int) -> None:
        while d.events and d.events[0][0] <= now_ms - self.horizon_ms:
            d.events.popleft()

    def note(self, device: str, reason: str, offset_ms: int | None, arrival_ms: int) -> None:
        """A sample of ``device`` arrived at ``arrival_ms`` and was ``reason`` (one of
        :data:`REASONS`); ``offset_ms``: its capture time minus the camera's timeline then
        (None while the fuser knows no timeline)."""
        if reason not in REASONS:
            raise InputError(f"reason: expected one of {', '.join(REASONS)}, got {reason!r}")
        with self._lock:
            d = self._devices.pop(device, None) or _Device()
            self._devices[device] = d
            d.events.append((arrival_ms, reason))
            if offset_ms is not None:
                d.offset_ms = int(offset_ms)
            self._prune(d, arrival_ms)
            while len(self._devices) > self.max_devices:
                self._devices.popitem(last=False)

    def report(self, now_ms: int, *, top: int = 10) -> list[dict[str, Any]]:
        """The ``top`` devices with the most noted samples within the horizon of ``now_ms``:
        ``{"device", "samples", "late", "expired", "future", "offset_ms", "last_ms_ago"}``
        (``offset_ms`` None while no timeline was known), most samples first (then the
        newest); devices with none left are forgotten."""
        rows: list[dict[str, Any]] = []
        with self._lock:
            for dev in list(self._devices):
                d = self._devices[dev]
                self._prune(d, now_ms)
                if not d.events:
                    del self._devices[dev]
                    continue
                kinds = [r for _, r in d.events]
                row: dict[str, Any] = {"device": dev, "samples": len(kinds)}
                row.update({r: kinds.count(r) for r in REASONS})
                row["offset_ms"] = d.offset_ms
                row["last_ms_ago"] = max(0, now_ms - d.events[-1][0])
                rows.append(row)
        rows.sort(key=lambda r: (-r["samples"], r["last_ms_ago"], r["device"]))
        return rows[:top]
