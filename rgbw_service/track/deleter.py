"""Track deletion: tentative tracks at their first miss, confirmed ones after a coasting time."""

from __future__ import annotations

from rgbw_service.errors import InputError
from rgbw_service.track.base import Track


class CoastingDeleter:
    """Ends a track that has had no detection for too long.

    Parameters
    ----------
    max_coast_ms : a confirmed track ends after this long without a detection, ms
    tentative_misses : a tentative track ends after this many consecutive misses
    """

    def __init__(self, *, max_coast_ms: int = 1500, tentative_misses: int = 2) -> None:
        if max_coast_ms <= 0 or tentative_misses < 1:
            raise InputError(
                f"max_coast_ms must be positive and tentative_misses ≥ 1, got {max_coast_ms}, "
                f"{tentative_misses}"
            )
        self.max_coast_ms = int(max_coast_ms)
        self.tentative_misses = int(tentative_misses)

    def delete(self, track: Track, t: int) -> bool:
        if not track.confirmed:
            return track.consecutive_misses >= self.tentative_misses
        return t - track.last_hit > self.max_coast_ms
