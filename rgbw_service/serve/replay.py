"""``rgbw replay``: publish a recording onto a bus with its original timing.

Record k (capture time t_k) is published at ``start + (t_k − t_0) / speed`` of the wall clock.
Payloads are ``pack(payload)`` of the recorded maps, so the first pass is byte for byte what was
recorded. With ``offset_ms`` every ``t`` is shifted by that much (:func:`retime_offset` makes the
first record "now", so that latency measurements make sense); with ``loop`` pass n shifts
times by n × the recording's span (plus one frame period), so that a live fuser sees time
moving forward.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from rgbw_service.errors import InputError
from rgbw_service.recording.reader import Recording
from rgbw_service.transport.publisher import Publisher
from rgbw_service.wire.codec import pack


@dataclass
class ReplayStats:
    published: int = 0
    passes: int = 0
    late_ms_max: float = 0.0  # the worst lag behind the schedule


def _records(rec: Recording) -> Iterator[tuple[str, int, dict[str, Any]]]:
    for _, key, payload in rec.iter_raw():
        t = payload.get("t")
        if not isinstance(t, int) or isinstance(t, bool):
            raise InputError(f"{rec.directory}: a record on {key!r} has no integer t")
        yield key, t, payload


def first_time(rec: Recording) -> int | None:
    """Capture time of the recording's first record (None when it is empty)."""
    first = next(_records(rec), None)
    return None if first is None else first[1]


def retime_offset(rec: Recording) -> int:
    """The offset that makes the recording's first record happen now (UNIX ms)."""
    t0 = first_time(rec)
    return 0 if t0 is None else time.time_ns() // 1_000_000 - t0


def replay(
    rec: Recording,
    publisher: Publisher,
    *,
    speed: float = 1.0,
    loop: bool = False,
    offset_ms: int = 0,
    max_passes: int | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    should_stop: Callable[[], bool] = lambda: False,
) -> ReplayStats:
    """Publish ``rec`` through ``publisher``; see the module docstring.

    ``speed`` ≤ 0 is refused; ``float("inf")`` publishes as fast as possible.
    """
    if not speed > 0:
        raise InputError(f"--speed: expected a positive factor, got {speed}")
    stats = ReplayStats()
    first = next(_records(rec), None)
    if first is None:
        return stats
    t0 = first[1]
    span = 0
    offset = int(offset_ms)
    while True:
        start = clock()
        last_t = t0
        for key, t, payload in _records(rec):
            due = start + (t - t0) / 1000.0 / speed
            wait = due - clock()
            if wait > 0 and speed != float("inf"):
                sleep(wait)
            else:
                stats.late_ms_max = max(stats.late_ms_max, -wait * 1000.0)
            if offset:
                payload = {**payload, "t": t + offset}
            publisher.put(key, pack(payload))
            stats.published += 1
            last_t = t
            if should_stop():
                return stats
        stats.passes += 1
        span = max(span, last_t - t0)
        if not loop or (max_passes is not None and stats.passes >= max_passes):
            return stats
        offset += span + 67
