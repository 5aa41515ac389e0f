"""The chain states of :class:`~.temporal.TemporalIdentity` in arrays: one row per device, one
column per tracklet (beyond the paper; the model is in :mod:`.temporal`).

Arrays: the score S (D, K), the θ filter's mean m (D, K, A, 2) and covariance P (D, K, A, 2, 2),
the last update time (D, K), whether the state exists (D, K), and per row the time the device
was last heard. S is 0 where there is no state; column 0 never holds one and keeps the prior
(m₀, P₀) that fresh states are copied from. Rows and columns are found through ``_row``
(device → row) and ``_col`` (tracklet → column) only: the rows of forgotten devices and the
columns of forgotten tracklets are reused, the arrays double when full and shrink to twice
what is live when less than a quarter is, so a burst of devices or tracklets does not keep
them at their largest.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class ChainArrays:
    """Row and column bookkeeping of the chain states (see the module text).

    Parameters
    ----------
    m0 : ndarray of shape (A, 2), the θ prior mean per antenna
    P0 : ndarray of shape (A, 2, 2), its covariance
    """

    _score: np.ndarray
    _m: np.ndarray
    _P: np.ndarray
    _t: np.ndarray
    _has: np.ndarray
    _last_t: np.ndarray

    def __init__(self, m0: np.ndarray, P0: np.ndarray) -> None:
        self._m0, self._P0 = m0, P0
        self._row: dict[str, int] = {}  # device → row
        self._rows = 0  # rows ever used (the forgotten ones are in _free_rows)
        self._free_rows: list[int] = []
        self._col: dict[int, int] = {}  # tracklet → column
        self._free: list[int] = []  # columns of forgotten tracklets
        self._alloc(8, 16)

    def _alloc(self, rows: int, cols: int) -> None:
        """(Re)allocate the state arrays for ``rows`` devices × ``cols`` tracklets, keeping
        what they hold."""
        A = self._m0.shape[0]
        old: np.ndarray | None = getattr(self, "_has", None)
        score = np.zeros((rows, cols), order="F")  # see TemporalIdentity._start_batch
        m = np.zeros((rows, cols, A, 2))
        P = np.zeros((rows, cols, A, 2, 2))
        t = np.zeros((rows, cols), dtype=np.int64)
        has = np.zeros((rows, cols), dtype=bool)
        last = np.zeros(rows, dtype=np.int64)
        if old is not None:
            r, c = old.shape
            score[:r, :c], m[:r, :c], P[:r, :c] = self._score, self._m, self._P
            t[:r, :c], has[:r, :c], last[:r] = self._t, self._has, self._last_t
        m[:, 0], P[:, 0] = self._m0, self._P0  # column 0: no state, the prior of a fresh one
        self._score, self._m, self._P, self._t, self._has = score, m, P, t, has
        self._last_t = last  # row → last time heard (the ``t`` of a fresh chain)

    def _device_row(self, device: str) -> int:
        row = self._row.get(device)
        if row is None:
            if self._free_rows:
                row = self._free_rows.pop()
            else:
                row, self._rows = self._rows, self._rows + 1
                if row >= self._has.shape[0]:
                    self._alloc(2 * self._has.shape[0], self._has.shape[1])
            self._row[device] = row
            self._has[row], self._score[row] = False, 0.0  # states a sweep may have left
        return row

    def _compact_rows(self) -> None:
        """Give the memory of forgotten devices back: keep the live rows, in their order, in
        arrays of twice their number (at least 8). Rows are found through ``_row`` only, so the
        states, scores and assignments are the same; without this, a burst of device ids (phones
        changing addresses, or junk) kept the arrays at their largest size for good."""
        live = sorted(self._row.items(), key=lambda item: item[1])
        keep = np.array([row for _, row in live], dtype=np.intp)
        self._score, self._m, self._P = self._score[keep], self._m[keep], self._P[keep]
        self._t, self._has, self._last_t = self._t[keep], self._has[keep], self._last_t[keep]
        self._row = {dev: i for i, (dev, _) in enumerate(live)}
        self._rows, self._free_rows = len(live), []
        self._alloc(max(8, 2 * len(live)), self._has.shape[1])

    def _compact_cols(self) -> None:
        """Give the memory of forgotten tracklets back, as :meth:`_compact_rows` does for
        devices: keep column 0 and the live columns, in their order, in arrays of twice their
        number (at least 16). A burst of tracklets (a crowd of phantoms, or many devices each
        placed by a W-only localizer) otherwise kept the arrays at their largest for good."""
        live = sorted(self._col.items(), key=lambda item: item[1])
        keep = np.array([0] + [col for _, col in live], dtype=np.intp)
        self._score, self._m, self._P = self._score[:, keep], self._m[:, keep], self._P[:, keep]
        self._t, self._has = self._t[:, keep], self._has[:, keep]
        self._col = {k: i + 1 for i, (k, _) in enumerate(live)}
        self._free = []
        self._alloc(self._has.shape[0], max(16, 2 * len(keep)))

    def _tracklet_col(self, tracklet: int) -> int:
        col = self._col.get(tracklet)
        if col is None:
            if self._free:
                col = self._free.pop()
            else:
                col = len(self._col) + 1  # column 0 stays empty (no state, score 0)
                if col >= self._has.shape[1]:
                    self._alloc(self._has.shape[0], 2 * self._has.shape[1])
            self._col[tracklet] = col
        return col

    def _release_row(self, device: str) -> None:
        """Give back the row of a forgotten device (reused by the next new one)."""
        row = self._row.pop(device, None)
        if row is not None:
            self._has[row], self._score[row] = False, 0.0
            self._free_rows.append(row)

    def _shrink_rows(self) -> None:
        """:meth:`_compact_rows` when fewer than a quarter of the rows are live."""
        if self._has.shape[0] > 8 and 4 * len(self._row) < self._has.shape[0]:
            self._compact_rows()

    def _shrink_cols(self) -> None:
        """:meth:`_compact_cols` when fewer than a quarter of the columns are live."""
        if self._has.shape[1] > 16 and 4 * (len(self._col) + 1) < self._has.shape[1]:
            self._compact_cols()

    def forget_ids(self, ids: Sequence[int]) -> None:
        """Drop every device's state on the tracklets ``ids``."""
        for k in ids:
            col = self._col.pop(k, None)
            if col is not None:
                self._has[:, col] = False
                self._score[:, col] = 0.0
                self._free.append(col)
