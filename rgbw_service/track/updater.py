"""Kalman update with a position detection z = H s + v, v ~ N(0, r² I).

ν = z − H s⁻,   S = H P⁻ Hᵀ + R,   K = P⁻ Hᵀ S⁻¹
s = s⁻ + K ν,   P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ   (Joseph form)
"""

from __future__ import annotations

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.track.base import GaussianState

H = np.hstack([np.eye(2), np.zeros((2, 2))])
"""Measurement matrix: the detection is the position, shape (2, 4)."""


class PositionUpdater:
    """Kalman update with ground-plane detections.

    Parameters
    ----------
    r : detection noise standard deviation per axis, metres (the localizer's grid step and
        silhouette error: about 0.2 m)
    """

    def __init__(self, *, r: float = 0.2) -> None:
        if r <= 0:
            raise InputError(f"r: expected a positive standard deviation in metres, got {r}")
        self.r = float(r)
        self.R = self.r**2 * np.eye(2)

    def innovation(self, predicted: GaussianState) -> tuple[np.ndarray, np.ndarray]:
        # S = H P⁻ Hᵀ + R
        return predicted.mean[:2].copy(), predicted.cov[:2, :2] + self.R

    def update(self, predicted: GaussianState, z: np.ndarray) -> GaussianState:
        z = np.asarray(z, dtype=float).reshape(2)
        zhat, S = self.innovation(predicted)
        P = predicted.cov
        # K = P⁻ Hᵀ S⁻¹
        K = P[:, :2] @ np.linalg.inv(S)
        # s = s⁻ + K ν
        mean = predicted.mean + K @ (z - zhat)
        IKH = np.eye(4) - K @ H
        # Joseph form: P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ
        cov = IKH @ P @ IKH.T + K @ self.R @ K.T
        return GaussianState(t=predicted.t, mean=mean, cov=cov)
