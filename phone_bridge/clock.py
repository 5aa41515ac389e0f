"""Clocks (injectable) and the per-source clock-offset estimate.

The offset of a source (a phone, or a gateway that stamps its readings) is
``o = server receive time − source time``. Each batch gives one observation: with the optional
``sent`` field (the client's clock when it sent the request), ``o = t_recv − sent``; without
it, ``o = t_recv − max(t)`` over the batch's samples (their age adds to it). The estimate is the
median of the last ``window`` observations, robust to a few slow requests; one observation
beyond correction is kept only when the one before it was too (:class:`OffsetEstimator`). See
:class:`ClockPolicy` for what is done with it.
"""

from __future__ import annotations

import statistics
import time
from collections import OrderedDict, deque
from dataclasses import dataclass
from typing import Protocol

from phone_bridge.ratelimit import bounded_key


class Clock(Protocol):
    """Wall time in UNIX milliseconds and a monotonic time in seconds."""

    def now_ms(self) -> int:
        """The server's wall clock, UNIX milliseconds."""
        ...

    def monotonic(self) -> float:
        """Seconds from an arbitrary origin that never go backwards."""
        ...


class SystemClock:
    """The machine's clocks."""

    def now_ms(self) -> int:
        return time.time_ns() // 1_000_000

    def monotonic(self) -> float:
        return time.monotonic()


class FakeClock:
    """A clock that moves only when told to (tests, benchmarks)."""

    def __init__(self, now_ms: int = 1_700_000_000_000) -> None:
        self.ms = int(now_ms)
        self.mono = 0.0

    def now_ms(self) -> int:
        return self.ms

    def monotonic(self) -> float:
        return self.mono

    def advance(self, seconds: float) -> None:
        """Move both clocks forward."""
        self.ms += round(seconds * 1000.0)
        self.mono += seconds


class _Source:
    """One source's kept observations, and whether its newest one was beyond ``outlier_ms``."""

    __slots__ = ("last_out", "obs")

    def __init__(self, window: int) -> None:
        self.obs: deque[int] = deque(maxlen=window)
        self.last_out = False


class OffsetEstimator:
    """Median of the last ``window`` offset observations of each source (bounded LRU of sources,
    a long source name kept as a digest: :func:`~phone_bridge.ratelimit.bounded_key`).

    With ``outlier_ms``, an observation beyond ±``outlier_ms`` (a clock the policy would not
    correct) is kept only when the source's previous one was beyond too: one absurd request (a
    clock a day off once, ``sent: 0``) is judged with the recent ones but leaves the estimate as
    it was (it would otherwise be half of a new source's median of two and get its next, good
    request rejected too), while a clock that stays off takes the estimate over as before.
    """

    def __init__(self, *, window: int, max_sources: int, outlier_ms: int | None = None) -> None:
        self._window = window
        self._max_sources = max_sources
        self._outlier_ms = outlier_ms
        self._obs: OrderedDict[str, _Source] = OrderedDict()

    def observe(self, source: str, offset_ms: int) -> int:
        """Take one observation and return the source's estimate with it (ms)."""
        source = bounded_key(source)
        src = self._obs.get(source)
        if src is None:
            src = _Source(self._window)
            self._obs[source] = src
            if len(self._obs) > self._max_sources:
                self._obs.popitem(last=False)
        else:
            self._obs.move_to_end(source)
        offset_ms = int(offset_ms)
        out = self._outlier_ms is not None and abs(offset_ms) > self._outlier_ms
        after_out, src.last_out = src.last_out, out
        if out and not after_out:
            recent = list(src.obs)[1:] if len(src.obs) == self._window else list(src.obs)
            return round(statistics.median([*recent, offset_ms]))
        src.obs.append(offset_ms)
        return round(statistics.median(src.obs))

    def estimate(self, source: str) -> int | None:
        """The current estimate, or None for a source without a kept observation."""
        src = self._obs.get(bounded_key(source))
        return None if src is None or not src.obs else round(statistics.median(src.obs))


@dataclass(frozen=True)
class Correction:
    """What to do with a batch's timestamps: add ``shift_ms``, or reject with ``reason``."""

    shift_ms: int
    reason: str | None = None


@dataclass(frozen=True)
class ClockPolicy:
    """Turn an offset estimate into a correction, and judge each corrected timestamp.

    ``|estimate| ≤ tolerance_ms``: no shift (delay, not skew). ``≤ max_skew_ms``: shift every
    timestamp by the estimate. Beyond: every sample of the batch is rejected.
    """

    tolerance_ms: int
    max_skew_ms: int
    max_age_ms: int
    max_ahead_ms: int

    def correction(self, estimate_ms: int) -> Correction:
        if abs(estimate_ms) <= self.tolerance_ms:
            return Correction(0)
        if abs(estimate_ms) <= self.max_skew_ms:
            return Correction(estimate_ms)
        return Correction(
            0,
            f"the device clock is {abs(estimate_ms) / 1000:.1f} s "
            f"{'behind' if estimate_ms > 0 else 'ahead of'} the server's "
            f"(median of recent requests); at most ±{self.max_skew_ms / 1000:g} s is corrected",
        )

    def check(self, t_ms: int, now_ms: int) -> str | None:
        """None when a corrected timestamp is acceptable, else the reason."""
        age = now_ms - t_ms
        if age > self.max_age_ms:
            return f"timestamp is {age / 1000:.1f} s old; at most {self.max_age_ms / 1000:g} s"
        if -age > self.max_ahead_ms:
            return (
                f"timestamp is {-age / 1000:.1f} s ahead of the server clock; "
                f"at most {self.max_ahead_ms / 1000:g} s"
            )
        return None
