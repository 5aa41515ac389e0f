"""Track initiation: a tentative track per unassigned detection, confirmed after M hits."""

from __future__ import annotations

import numpy as np

from rgbw_service.track.base import GaussianState, Track
from rgbw_service.track.checks import integer, positive


class MOfNInitiator:
    """Starts a track at each unassigned detection, at rest with a broad velocity prior.

    Parameters
    ----------
    position_sd : initial position standard deviation, metres
    velocity_sd : initial velocity standard deviation, m/s (walking speeds: about 1)
    min_hits : hits a tentative track needs to be confirmed
    """

    def __init__(
        self, *, position_sd: float = 0.2, velocity_sd: float = 1.0, min_hits: int = 3
    ) -> None:
        self.position_sd = positive("position_sd", position_sd, unit=" (m)")
        self.velocity_sd = positive("velocity_sd", velocity_sd, unit=" (m/s)")
        self.min_hits = integer("min_hits", min_hits, minimum=1)

    def initiate(self, t: int, detections: np.ndarray) -> list[GaussianState]:
        det = np.asarray(detections, dtype=float).reshape(-1, 2)
        cov = np.diag([self.position_sd**2] * 2 + [self.velocity_sd**2] * 2)
        return [
            GaussianState(t=t, mean=np.array([z[0], z[1], 0.0, 0.0]), cov=cov.copy()) for z in det
        ]

    def confirm(self, track: Track) -> bool:
        return track.hits >= self.min_hits
