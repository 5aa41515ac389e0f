"""Token-bucket rate limits keyed by token or source, with a bounded number of keys."""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass

MAX_KEY_CHARS = 64
"""A key longer than this is kept as a digest (:func:`bounded_key`)."""


def bounded_key(key: str) -> str:
    """``key`` itself, or a fixed-size digest of it when longer than :data:`MAX_KEY_CHARS`.

    Device ids come from the request path and have no length limit of their own (a request
    line may be some 16 KiB): kept as they are, ``max_tracked_sources`` rotating long ids would
    hold gigabytes. ``#`` is not a key-expression character, so a digest equals no short key.
    """
    if len(key) <= MAX_KEY_CHARS:
        return key
    return "#" + hashlib.blake2b(key.encode(), digest_size=16).hexdigest()


@dataclass
class _Bucket:
    level: float
    stamp: float


class RateLimiter:
    """One token bucket per key: ``rate`` units per second, holding at most ``burst``.

    Keys not seen for long are forgotten first once ``max_keys`` is reached (a forgotten key
    starts again with a full bucket); a long key is kept as a digest (:func:`bounded_key`).
    """

    def __init__(self, *, rate: float, burst: float, max_keys: int) -> None:
        self.rate = rate
        self.burst = burst
        self._max_keys = max_keys
        self._buckets: OrderedDict[str, _Bucket] = OrderedDict()

    def _bucket(self, key: str, now: float) -> _Bucket:
        key = bounded_key(key)
        b = self._buckets.get(key)
        if b is None:
            b = _Bucket(self.burst, now)
            self._buckets[key] = b
            if len(self._buckets) > self._max_keys:
                self._buckets.popitem(last=False)
        else:
            self._buckets.move_to_end(key)
            # level(now) = min(burst, level + rate · (now − stamp))
            b.level = min(self.burst, b.level + self.rate * max(0.0, now - b.stamp))
            b.stamp = now
        return b

    def acquire(self, key: str, cost: float, now: float) -> float:
        """Take ``cost`` units; return 0 when granted, else the seconds to wait (nothing taken).

        A cost above ``burst`` can never be granted: the wait is ``math.inf``.
        """
        b = self._bucket(key, now)
        if b.level >= cost:
            b.level -= cost
            return 0.0
        if cost > self.burst:
            return math.inf
        return (cost - b.level) / self.rate

    @staticmethod
    def retry_after(wait_s: float) -> int:
        """The ``Retry-After`` header value (whole seconds, at least 1) for a wait."""
        return max(1, math.ceil(wait_s))
