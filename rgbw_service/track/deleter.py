"""Track deletion: tentative tracks after a few consecutive misses, confirmed ones after a
coasting time."""

from __future__ import annotations

from rgbw_service.track.base import Track
from rgbw_service.track.checks import integer


class CoastingDeleter:
    """Ends a track that has had no detection for too long.

    Parameters
    ----------
    max_coast_ms : a confirmed track ends after this long without a detection, ms
    tentative_misses : a tentative track ends after this many consecutive misses
    """

    def __init__(self, *, max_coast_ms: int = 1500, tentative_misses: int = 2) -> None:
        self.max_coast_ms = integer("max_coast_ms", max_coast_ms, minimum=1, unit=" (ms)")
        self.tentative_misses = integer("tentative_misses", tentative_misses, minimum=1)

    def delete(self, track: Track, t: int) -> bool:
        if not track.confirmed:
            return track.consecutive_misses >= self.tentative_misses
        return t - track.last_hit > self.max_coast_ms
