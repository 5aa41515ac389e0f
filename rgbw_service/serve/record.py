"""``rgbw record``: write what travels on the bus as a recording.

Messages arrive out of order; a recording must be in non-decreasing capture time. The recorder
keeps a reorder buffer of ``reorder_ms`` (by capture time) and writes records in time order,
copying the wire bytes verbatim (so replay → record gives back the same stream). A message older
than what was already written is counted as ``late`` and logged, never written out of order. A
message that readers would refuse is counted as ``invalid`` and not written, so that one bad
publisher cannot make the rest of a recording unreadable: a payload without an integer ``t`` ≥ 0,
and an input (foreground or RSS) that fails :func:`~rgbw_service.recording.reader.check_input`
(its key, layout, or a mask of another size than the site's camera). Recorded outputs are checked
for ``t`` only, as readers do.

The recording directory is guarded by :mod:`rgbw_service.recording.output`.
"""

from __future__ import annotations

import heapq
import logging
from collections import Counter
from pathlib import Path

from rgbw_service.errors import InputError, PayloadError
from rgbw_service.recording.reader import check_input
from rgbw_service.recording.writer import RecordingWriter
from rgbw_service.site.model import Site
from rgbw_service.wire import keys
from rgbw_service.wire.codec import unpack

log = logging.getLogger(__name__)


class Recorder:
    """Reorder and write bus messages into a recording directory (no truth file)."""

    def __init__(self, directory: str | Path, site: Site, *, reorder_ms: int = 2000) -> None:
        if reorder_ms < 0:
            raise InputError(f"reorder_ms: expected 0 or more ms, got {reorder_ms}")
        self.site = site
        self.writer = RecordingWriter(directory, site, truth=False)
        self.reorder_ms = reorder_ms
        self.counters: Counter[str] = Counter()
        self._heap: list[tuple[int, int, str, bytes]] = []
        self._seq = 0
        self._written_t: int | None = None
        self._newest_t: int | None = None

    def add(self, key: str, payload: bytes) -> None:
        try:
            p = unpack(payload)
            if not isinstance(p, dict):
                raise PayloadError("payload: expected a map")
            t = p.get("t")
            if not isinstance(t, int) or isinstance(t, bool) or t < 0:
                raise PayloadError("t: expected an integer ≥ 0 (capture time, UNIX ms)")
            if not keys.is_output(key):
                check_input(self.site, key, p)
        except PayloadError as exc:
            self.counters["invalid"] += 1
            log.warning("not recorded (%s): %s", key, exc)
            return
        if self._written_t is not None and t < self._written_t:
            self.counters["late"] += 1
            log.warning(
                "not recorded: %s at t=%d is older than the written t=%d", key, t, self._written_t
            )
            return
        self._seq += 1
        heapq.heappush(self._heap, (t, self._seq, key, payload))
        self._newest_t = t if self._newest_t is None else max(self._newest_t, t)
        self._flush(self._newest_t - self.reorder_ms)

    def _flush(self, upto: float) -> None:
        while self._heap and self._heap[0][0] <= upto:
            t, _, key, payload = heapq.heappop(self._heap)
            self.writer.write_raw(key, t, payload)
            self._written_t = t
            self.counters["written"] += 1

    def close(self) -> None:
        self._flush(float("inf"))
        self.writer.close()
