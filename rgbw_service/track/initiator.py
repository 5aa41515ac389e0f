"""Track initiation: a tentative track per unassigned detection, confirmed after M hits."""

from __future__ import annotations

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.track.base import GaussianState, Track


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
        if position_sd <= 0 or velocity_sd <= 0 or min_hits < 1:
            raise InputError(
                "position_sd and velocity_sd must be positive and min_hits ≥ 1, got "
                f"{position_sd}, {velocity_sd}, {min_hits}"
            )
        self.position_sd = float(position_sd)
        self.velocity_sd = float(velocity_sd)
        self.min_hits = int(min_hits)

    def initiate(self, t: int, detections: np.ndarray) -> list[GaussianState]:
        det = np.asarray(detections, dtype=float).reshape(-1, 2)
        cov = np.diag([self.position_sd**2] * 2 + [self.velocity_sd**2] * 2)
        return [
            GaussianState(t=t, mean=np.array([z[0], z[1], 0.0, 0.0]), cov=cov.copy()) for z in det
        ]

    def confirm(self, track: Track) -> bool:
        return track.hits >= self.min_hits
