"""What the W pipeline keeps of each device, and the one r̂ per antenna of its window.

:class:`DeviceState` holds a device's readings still in the window (times, corrected radii and
SVM decision values) and the history of Eq. 4; :func:`window_radii` turns the windows of many
devices into one r̂ per antenna each: the median (or the newest) of the clean readings, with
the ``fallback`` of :class:`~rgbw_service.radio.pipeline.WPipeline`.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from rgbw_service.radio.wdata import DeviceW

MIN_RINGS = 2
"""A device needs rings of this many antennas for a position (and for ``fallback``)."""


@dataclass
class DeviceState:
    """What :class:`~rgbw_service.radio.pipeline.WPipeline` keeps of one device.

    ``t``, ``r``, ``score`` are the readings not yet out of the window, in time order: times
    (k,), corrected radii (k, α) and SVM decision values (k, α); ``base`` is the serial number
    of row 0 (rows are numbered from the device's first reading on, so that a window's rows
    are named by a pair of serials). ``hist_t``, ``hist_r`` are the last L−1 readings of Eq. 4
    (times, and radii rows of shape (α,)). ``key`` names the rows of ``cached``, the device's
    last answer, and ``note`` the counter it added.
    """

    n_antennas: int
    last_t: int = -(2**62)
    hist_t: list[int] = field(default_factory=list)
    hist_r: list[np.ndarray] = field(default_factory=list)
    t: list[int] = field(default_factory=list)
    r: np.ndarray = field(init=False)
    score: np.ndarray = field(init=False)
    base: int = 0
    key: tuple[int, int] | None = None
    cached: DeviceW | None = None
    note: str | None = None

    def __post_init__(self) -> None:
        self.r = np.zeros((0, self.n_antennas))
        self.score = np.zeros((0, self.n_antennas))

    def window(self, t: int, window_ms: int) -> int:
        """Drop the readings at or before ``t − window_ms``; the number of rows at or before
        ``t`` (the window (t − window, t] is rows [0, that))."""
        lo = bisect_right(self.t, t - window_ms)
        if lo:
            self.t = self.t[lo:]
            self.r, self.score = self.r[lo:], self.score[lo:]
            self.base += lo
        return bisect_right(self.t, t)


def window_radii(
    states: list[tuple[DeviceState, int]],
    n_antennas: int,
    *,
    threshold: float,
    fallback: bool,
    aggregate: Literal["median", "latest"],
) -> np.ndarray:
    """One radius per antenna per device (NaN: none clean) from the first ``n`` readings
    of each (state, n): ndarray of shape (n_devices, α).

    A reading is clean when its SVM decision value is at most ``threshold``; ``fallback`` and
    ``aggregate`` are those of :class:`~rgbw_service.radio.pipeline.WPipeline`.
    """
    D, A = len(states), n_antennas
    kmax = max((n for _, n in states), default=0)
    if kmax == 0:
        return np.full((D, A), np.nan)
    R = np.full((D, kmax, A), np.nan)
    S = np.full((D, kmax, A), np.inf)
    for i, (st, n) in enumerate(states):
        R[i, :n], S[i, :n] = st.r[:n], st.score[:n]
    S = np.where(np.isfinite(R), S, np.inf)
    clean = threshold >= S  # (D, k, α)
    if fallback:
        for d in np.flatnonzero(np.count_nonzero(clean.any(axis=1), axis=1) < MIN_RINGS):
            if states[d][1] == 0:
                continue
            # Too few clean antennas: also trust the least suspicious readings of the
            # antennas with the lowest noise score, until MIN_RINGS antennas are left.
            c, Si = clean[d], S[d]
            best = Si.min(axis=0)
            for j in np.argsort(best, kind="stable"):
                if np.count_nonzero(c.any(axis=0)) >= MIN_RINGS or not np.isfinite(best[j]):
                    break
                c[:, j] |= Si[:, j] == best[j]
    count = clean.sum(axis=1)  # (D, α)
    if aggregate == "latest":
        last = kmax - 1 - np.argmax(clean[:, ::-1, :], axis=1)
        out = np.take_along_axis(R, last[:, None, :], axis=1)[:, 0, :]
    else:
        # median of the clean readings: the middle one, or the mean of the two middle ones
        V = np.sort(np.where(clean, R, np.nan), axis=1)  # NaN last
        lo = np.take_along_axis(V, np.maximum(count - 1, 0)[:, None, :] // 2, axis=1)[:, 0]
        hi = np.take_along_axis(V, (count // 2)[:, None, :], axis=1)[:, 0]
        out = np.where(count % 2 == 1, lo, (lo + hi) / 2)
    return np.where(count > 0, out, np.nan)
