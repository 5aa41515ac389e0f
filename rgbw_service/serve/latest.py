"""A small hand-over between threads that keeps only the newest items.

The fuser hands frames to the localizer through it: a slow localizer then works on the newest
frames instead of an ever-growing queue, and :attr:`LatestSlot.skipped` says how many frames it
never saw. A capacity of a few frames absorbs bursts (frames released together by the fuser)
without skipping while the worker keeps up on average; capacity 1 keeps only the newest.
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")


class LatestSlot(Generic[T]):
    """``put`` appends, dropping (and counting as skipped) the oldest item beyond ``capacity``;
    ``get`` takes the oldest item kept, so order is preserved."""

    def __init__(self, capacity: int = 3) -> None:
        if capacity < 1:
            raise ValueError(f"capacity: expected at least 1, got {capacity}")
        self._cond = threading.Condition()
        self._items: deque[T] = deque()
        self.capacity = capacity
        self._closed = False
        self.skipped = 0
        self.put_count = 0

    def put(self, item: T) -> None:
        with self._cond:
            self._items.append(item)
            if len(self._items) > self.capacity:
                self._items.popleft()
                self.skipped += 1
            self.put_count += 1
            self._cond.notify()

    def get(self, timeout: float | None = None) -> T | None:
        """The oldest item kept, waiting up to ``timeout`` s; None on time-out or when closed."""
        with self._cond:
            if not self._items and not self._closed:
                self._cond.wait(timeout)
            if not self._items:
                return None
            return self._items.popleft()

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def closed(self) -> bool:
        return self._closed
