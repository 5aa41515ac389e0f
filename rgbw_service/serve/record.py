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

**Clocks.** The buffer is flushed up to the newest capture time of the *slowest* active key,
less ``reorder_ms``: of the keys heard within the last :data:`ACTIVE_MS` (or ``2 × reorder_ms``,
whichever is longer) of the wall clock, the least of their newest capture times, leaving out
keys more than ``skew_ms`` behind the newest one (a publisher that far behind is broken: its
messages are late). With the newest capture time of all, one publisher whose clock was a few
seconds ahead (within ``skew_ms``) moved the horizon on by as much, and the others' messages,
arriving a little out of order, were dropped as late: 583 of 600 with a gateway 3 s ahead. A
publisher behind the others by less than ``skew_ms`` now delays the writing by as much, and
nothing is lost. A message stamped more than ``skew_ms`` (the live fuser's
:data:`~rgbw_service.stream.fuser.DEFAULT_SKEW_MS`, 10 s) after the recorder's clock is counted
as ``future``, logged (the first of each key) and not written: one publisher whose clock is an
hour ahead would otherwise move that horizon an hour on, so that every other message was written
at once in arrival order and any slightly out-of-order one was dropped as late (and a recording
in capture-time order cannot hold it without an hour-long gap either; the live fuser drops such
samples too, ``future_rss``). The recorder's clock is the wall clock, or, when the messages taken
in run ahead of it (``rgbw replay --retime --speed`` X > 1), the newest capture time taken in
plus the wall-clock time since it arrived; once that is more than ``skew_ms`` ahead of the
wall clock (only a replay faster than real time runs so), nothing is taken as ``future``: a
jump on is a pause of the replay. So past times (a replay with the recorded times) and capture
time running faster than the wall clock are recorded as before.

**A write that fails** (a full disk, a disk gone read-only, ``stream.msgpack`` removed) ends
the recording: the file is cut back to its whole records, so that it stays readable
(:class:`~rgbw_service.recording.writer.RecordingWriter`), ``written`` counts those, and
:attr:`Recorder.error` holds the failure. Every message taken after it, and every one still in
the reorder buffer or in the failed write, is counted as ``unwritten``; :meth:`Recorder.failure`
is the error to report (naming the file, the cause and what was not written). ``rgbw record``
stops then, prints its summary and exits with that error (code 2): the disk stays full, and
going on would drop every message silently.

The recording directory is guarded by :mod:`rgbw_service.recording.output`.
"""

from __future__ import annotations

import heapq
import logging
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from rgbw_service.errors import InputError, PayloadError, RecordingError
from rgbw_service.recording.reader import check_input
from rgbw_service.recording.writer import RecordingWriter
from rgbw_service.site.model import Site
from rgbw_service.stream.fuser import DEFAULT_SKEW_MS
from rgbw_service.wire import keys
from rgbw_service.wire.codec import unpack

log = logging.getLogger(__name__)

_LOGGED_KEYS = 100
"""Keys whose first ``future`` (or ``late``) message is logged (the others are only counted),
so that a gateway ahead hearing many devices does not grow the set without bound."""

ACTIVE_MS = 2000
"""A key heard within this long of the wall clock (or ``2 × reorder_ms``) holds the flush
horizon back to its newest capture time (module docstring, *Clocks*)."""

_FORGET_MS = 60_000
"""Keys not heard for this long are forgotten (the per-key table stays small)."""


def _warn_once(logged: set[str], key: str, message: str, *args: object) -> None:
    """Log ``message`` (``key`` first among its arguments) for the first message of ``key``
    only, and for the first :data:`_LOGGED_KEYS` keys: one line per key, not per message."""
    if key not in logged and len(logged) < _LOGGED_KEYS:
        logged.add(key)
        log.warning(message, key, *args)


def wall_ms() -> int:
    """The wall clock, UNIX ms (the recorder's default clock)."""
    return time.time_ns() // 1_000_000


class Recorder:
    """Reorder and write bus messages into a recording directory (no truth file).

    ``skew_ms`` is how far ahead of the recorder's clock a capture time may be (see the module
    docstring); ``clock`` gives the wall clock, UNIX ms (injectable for tests).
    """

    def __init__(
        self,
        directory: str | Path,
        site: Site,
        *,
        reorder_ms: int = 2000,
        skew_ms: int = DEFAULT_SKEW_MS,
        clock: Callable[[], int] = wall_ms,
    ) -> None:
        if reorder_ms < 0:
            raise InputError(f"reorder_ms: expected 0 or more ms, got {reorder_ms}")
        if skew_ms <= 0:
            raise InputError(f"skew_ms: expected a positive number of ms, got {skew_ms}")
        self.site = site
        self.writer = RecordingWriter(directory, site, truth=False)
        self.reorder_ms = reorder_ms
        self.skew_ms = skew_ms
        self.clock = clock
        self.counters: Counter[str] = Counter()
        self._heap: list[tuple[int, int, str, bytes]] = []
        self._seq = 0
        self._written_t: int | None = None
        self._newest_t: int | None = None
        self._newest_at = 0  # the clock when the message at ``_newest_t`` arrived, ms
        self._future_keys: set[str] = set()  # keys whose first future message was logged
        self._late_keys: set[str] = set()  # keys whose first late message was logged
        self._keys: dict[str, tuple[int, int]] = {}  # key → (newest t, wall when it came)
        self._active_ms = max(ACTIVE_MS, 2 * reorder_ms)
        self._forgot_at = 0  # wall clock of the last pruning of ``_keys``
        self.error: RecordingError | None = None
        """The write failure that ended the recording (see the module docstring), or None."""

    def _now_ms(self, wall: int | None = None) -> int:
        """The recorder's clock, UNIX ms: the wall clock (``wall``, else :attr:`clock`), or the
        capture time the newest message taken in implies now when messages run ahead of it (a
        replay faster than real time)."""
        now = self.clock() if wall is None else wall
        if self._newest_t is None:
            return now
        return max(now, self._newest_t + now - self._newest_at)

    def add(self, key: str, payload: bytes) -> None:
        if self.error is not None:  # the recording has ended
            self.counters["unwritten"] += 1
            return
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
            _warn_once(
                self._late_keys,
                key,
                "not recorded: %s at t=%d is older than the written t=%d; further late ones of "
                "this key are only counted",
                t,
                self._written_t,
            )
            return
        wall = self.clock()
        now = self._now_ms(wall)
        # capture time already more than skew_ms ahead of the wall clock (only a replay faster
        # than real time runs so): the wall clock says nothing of a clock, and a jump on is a
        # pause of the replay
        if t > now + self.skew_ms and now - wall <= self.skew_ms:
            self.counters["future"] += 1
            _warn_once(
                self._future_keys,
                key,
                "not recorded: %s at t=%d is %d ms ahead of the recorder's clock (more than %d "
                "ms: a clock ahead); further ones of this key are only counted",
                t,
                t - now,
                self.skew_ms,
            )
            return
        self._seq += 1
        heapq.heappush(self._heap, (t, self._seq, key, payload))
        if self._newest_t is None or t >= self._newest_t:
            self._newest_t, self._newest_at = t, wall
        last = self._keys.get(key)
        self._keys[key] = (t if last is None else max(t, last[0]), wall)
        self._flush(self._horizon(wall) - self.reorder_ms)

    def _horizon(self, wall: int) -> int:
        """The newest capture time of the slowest active key (module docstring, *Clocks*)."""
        assert self._newest_t is not None
        if wall - self._forgot_at > _FORGET_MS:
            self._keys = {k: v for k, v in self._keys.items() if wall - v[1] <= _FORGET_MS}
            self._forgot_at = wall
        behind = self._newest_t - self.skew_ms
        slowest = self._newest_t
        for t, at in self._keys.values():
            if t < slowest and t >= behind and wall - at <= self._active_ms:
                slowest = t
        return slowest

    def _flush(self, upto: float) -> None:
        while self._heap and self._heap[0][0] <= upto:
            t, _, key, payload = heapq.heappop(self._heap)
            try:
                self.writer.write_raw(key, t, payload)
            except RecordingError as exc:
                self._failed(exc, taken=1)
                return
            self._written_t = t
            self.counters["written"] += 1

    def _failed(self, exc: RecordingError, *, taken: int) -> None:
        """End the recording on a failed write: ``written`` becomes what the file keeps; the
        rest of what was taken (``taken`` records handed to the writer but not yet counted, and
        the reorder buffer) is ``unwritten``."""
        lost = self.counters["written"] + taken - self.writer.records + len(self._heap)
        self.counters["written"] = self.writer.records
        if lost:
            self.counters["unwritten"] += lost
        self._heap.clear()
        self.error = exc

    def failure(self) -> RecordingError | None:
        """The error that ended the recording, with the count of messages not written."""
        if self.error is None:
            return None
        return RecordingError(
            f"{self.error}; {self.counters['unwritten']} messages received were not written "
            "(the recording stopped there)"
        )

    def close(self) -> None:
        """Write the reorder buffer and close the file; a failed write is kept in
        :attr:`error` (see the module docstring), not raised."""
        if self.error is None:
            self._flush(float("inf"))
        try:
            self.writer.close()
        except RecordingError as exc:
            if self.error is None:
                self._failed(exc, taken=0)
