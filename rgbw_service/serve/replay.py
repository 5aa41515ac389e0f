"""``rgbw replay``: publish a recording onto a bus with its original timing.

Record k (capture time t_k) is published at ``start + (t_k − t_0) / speed`` of the wall clock.
Payloads are ``pack(payload)`` of the recorded maps, so the first pass is byte for byte what was
recorded. With ``offset_ms`` every time of a payload (``t``, and the ``published`` of recorded
outputs) is shifted by that much (:func:`retime_offset` makes the first record "now", so that
latency measurements make sense); with ``loop`` pass n shifts times by n × (the recording's span
+ :data:`LOOP_GAP_MS`), so that a live fuser sees time moving forward, and is published on the
same schedule (its record k at ``start + (t_k + shift − t_0) / speed``), so that capture time
keeps pace with the wall clock however many passes run.

Only the inputs are published by default: the outputs of rgbw-serve that ``rgbw record
--outputs`` wrote (``keys.is_output``) are skipped and counted (``skipped_outputs``), so that a
replay next to a running daemon does not put someone's old occupancy and identities onto the
live output keys; ``outputs=True`` publishes them too.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from rgbw_service.errors import InputError
from rgbw_service.recording.reader import Recording
from rgbw_service.transport.publisher import Publisher
from rgbw_service.wire import keys
from rgbw_service.wire.codec import pack

LOOP_GAP_MS = 67
"""Between the last record of a pass and the first of the next, ms of capture time (one frame
period at 15 fps)."""


@dataclass
class ReplayStats:
    published: int = 0
    passes: int = 0
    late_ms_max: float = 0.0  # the worst lag behind the schedule
    skipped_outputs: int = 0  # recorded outputs left out (``outputs=False``), over all passes


def _records(rec: Recording) -> Iterator[tuple[str, int, dict[str, Any]]]:
    for _, key, payload in rec.iter_raw():
        t = payload.get("t")
        if not isinstance(t, int) or isinstance(t, bool):
            raise InputError(f"{rec.directory}: a record on {key!r} has no integer t")
        yield key, t, payload


def first_record(rec: Recording, *, outputs: bool = False) -> tuple[str, int] | None:
    """Key and capture time of the first record :func:`replay` publishes (None: nothing)."""
    for key, t, _ in _records(rec):
        if outputs or not keys.is_output(key):
            return key, t
    return None


def first_time(rec: Recording, *, outputs: bool = False) -> int | None:
    """Capture time of the first record :func:`replay` publishes (None when there is none)."""
    first = first_record(rec, outputs=outputs)
    return None if first is None else first[1]


def retime_offset(rec: Recording, *, outputs: bool = False) -> int:
    """The offset that makes the first record :func:`replay` publishes happen now (UNIX ms)."""
    t0 = first_time(rec, outputs=outputs)
    return 0 if t0 is None else time.time_ns() // 1_000_000 - t0


def replay(
    rec: Recording,
    publisher: Publisher,
    *,
    speed: float = 1.0,
    loop: bool = False,
    offset_ms: int = 0,
    outputs: bool = False,
    max_passes: int | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], object] = time.sleep,
    should_stop: Callable[[], bool] = lambda: False,
) -> ReplayStats:
    """Publish ``rec`` through ``publisher``; see the module docstring.

    ``speed`` ≤ 0 is refused; ``float("inf")`` publishes as fast as possible. Recorded outputs
    are published only with ``outputs`` (else counted in ``skipped_outputs``).
    """
    if not speed > 0:
        raise InputError(f"--speed: expected a positive factor, got {speed}")
    stats = ReplayStats()
    first = first_record(rec, outputs=outputs)
    if first is None:  # nothing to publish: say how many outputs were left out
        stats.skipped_outputs = sum(not outputs and keys.is_output(k) for k, _, _ in _records(rec))
        return stats
    t0 = first[1]
    span = 0
    offset = int(offset_ms)
    start = clock()
    while True:
        shift = offset - int(offset_ms)  # of this pass, ms: 0 in the first
        last_t = t0
        for key, t, payload in _records(rec):
            if not outputs and keys.is_output(key):
                stats.skipped_outputs += 1
                continue
            due = start + (t + shift - t0) / 1000.0 / speed
            wait = due - clock()
            if wait > 0 and speed != float("inf"):
                sleep(wait)
                if should_stop():  # stopped while waiting (``sleep`` may be a stop event's wait)
                    return stats
            else:
                stats.late_ms_max = max(stats.late_ms_max, -wait * 1000.0)
            if offset:
                payload = _shifted(payload, offset)
            publisher.put(key, pack(payload))
            stats.published += 1
            last_t = t
            if should_stop():
                return stats
        stats.passes += 1
        span = max(span, last_t - t0)
        if not loop or (max_passes is not None and stats.passes >= max_passes):
            return stats
        offset += span + LOOP_GAP_MS


def _shifted(payload: dict[str, Any], offset: int) -> dict[str, Any]:
    """``payload`` with its times moved by ``offset`` ms: ``t``, and an output's ``published``
    (so that a consumer's lag ``published − t`` stays what was recorded)."""
    out = {**payload, "t": payload["t"] + offset}
    published = payload.get("published")
    if isinstance(published, int) and not isinstance(published, bool):
        out["published"] = published + offset
    return out
