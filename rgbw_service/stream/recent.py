"""A bounded set of the most recent keys, in memory allocated once (the fuser's duplicate filter).

A ``dict`` or ``set`` used as a FIFO of the last N keys (insert the new key, delete the oldest)
does not stay the same size: a deletion leaves a dummy slot, and when the dummies have used up
the table, the next insertion rebuilds it. At N = 50 000 that is a table of 5–9 MiB, grown once
at ~1.75 N insertions and then rebuilt every ~2.5 N (about every 4 minutes at 500 messages/s);
the allocator does not always place the new table where the old one was, so the process's
resident memory steps up at rebuilds long after the set is full. The keys it holds are kept
alive too (for the fuser, a tuple, a device string and an int per message: ~8 MiB at 50 000).

:class:`RecentKeys` keeps only the keys' hashes, in a ring (the oldest is forgotten when a new
one arrives at capacity), and finds them through an open-addressing index into that ring
(linear probing with backward-shift deletion, so no dummy slots). Both are allocated in the
constructor and never resized, and no key object is retained.

Two keys are taken as the same when their hashes are equal. For the fuser's keys
``("fg", camera, t)`` and ``("rss", device, antenna, t)`` (one per reading), two times of one
name do not collide (for a fixed prefix, CPython's tuple hash is one-to-one in a last item that
is an int below 2⁶¹); keys of two different prefixes collide with probability 2⁻⁶⁴ (string
hashes are randomised per process), so about one message in 10¹⁴ would be counted as a
duplicate of another at capacity 50 000.
"""

from __future__ import annotations

from array import array
from collections.abc import Hashable


class RecentKeys:
    """The last ``capacity`` distinct keys (by hash) added, for membership tests.

    Parameters
    ----------
    capacity : how many keys are remembered; adding one more forgets the oldest

    Memory is fixed at construction: the ring of ``capacity`` 64-bit hashes and an index of the
    next power of two ≥ 2 × ``capacity`` slots of 32 bits (load ≤ 1/2), 16–24 bytes per key of
    capacity in all (0.9 MiB for 50 000).
    """

    def __init__(self, capacity: int) -> None:
        if not 1 <= capacity < 2**30:
            raise ValueError(f"capacity: expected 1 to 2**30 - 1 keys, got {capacity}")
        self.capacity = int(capacity)
        size = 1 << max(3, (2 * self.capacity - 1).bit_length())
        self._mask = size - 1
        self._hashes = array("q", bytes(8 * self.capacity))  # ring of hashes, oldest at _next
        self._index = array("i", [-1]) * size  # slot → ring position (−1: empty)
        self._next = 0  # ring position of the next key added
        self._len = 0

    def __len__(self) -> int:
        return self._len

    def __contains__(self, key: Hashable) -> bool:
        return self._slot_of(hash(key)) >= 0

    def _slot_of(self, h: int) -> int:
        """The index slot of hash ``h``, or −1 when no remembered key has it."""
        index, hashes, mask = self._index, self._hashes, self._mask
        i = h & mask
        while (pos := index[i]) >= 0:
            if hashes[pos] == h:
                return i
            i = (i + 1) & mask
        return -1

    def add(self, key: Hashable) -> bool:
        """Remember ``key``; returns False (and changes nothing) if it is already remembered."""
        h = hash(key)
        if self._slot_of(h) >= 0:
            return False
        pos = self._next
        if self._len == self.capacity:
            self._forget(pos)
        else:
            self._len += 1
        index, mask = self._index, self._mask
        i = h & mask
        while index[i] >= 0:
            i = (i + 1) & mask
        index[i] = pos
        self._hashes[pos] = h
        self._next = (pos + 1) % self.capacity
        return True

    def _forget(self, pos: int) -> None:
        """Remove the key at ring position ``pos`` from the index (backward-shift deletion:
        the entries after it in its probe run move back, so no lookup crosses a hole)."""
        index, hashes, mask = self._index, self._hashes, self._mask
        i = hashes[pos] & mask
        while index[i] != pos:
            i = (i + 1) & mask
        j = i
        while True:
            j = (j + 1) & mask
            q = index[j]
            if q < 0:
                break
            # the entry at j may fill the hole at i when its home slot is not in (i, j]
            if (j - (hashes[q] & mask)) & mask >= (j - i) & mask:
                index[i] = q
                i = j
        index[i] = -1
