"""Kalman update with a position detection z = H s + v, v ~ N(0, r² I).

ν = z − H s⁻,   S = H P⁻ Hᵀ + R,   K = P⁻ Hᵀ S⁻¹
s = s⁻ + K ν,   P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ   (Joseph form)

The ``_many`` methods do the same for many states in stacked products: numpy's ``matmul`` and
``linalg.inv`` run the same BLAS/LAPACK call on every slice as on a single matrix, so each
state gets exactly the bits of the one-state methods (``tests/test_track_batch_equivalence.py``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rgbw_service.track.base import GaussianState
from rgbw_service.track.checks import positive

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
        self.r = positive("r", r, unit=" (a standard deviation in metres)")
        self.R = self.r**2 * np.eye(2)

    def innovation(self, predicted: GaussianState) -> tuple[np.ndarray, np.ndarray]:
        # S = H P⁻ Hᵀ + R
        return predicted.mean[:2].copy(), predicted.cov[:2, :2] + self.R

    def innovation_many(self, predicted: Sequence[GaussianState]) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`innovation` of every state: ndarrays of shape (n, 2) and (n, 2, 2)."""
        if not predicted:
            return np.zeros((0, 2)), np.zeros((0, 2, 2))
        mean = np.array([s.mean[:2] for s in predicted])
        # S = H P⁻ Hᵀ + R
        return mean, np.array([s.cov[:2, :2] for s in predicted]) + self.R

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

    def update_many(self, predicted: Sequence[GaussianState], z: np.ndarray) -> list[GaussianState]:
        """:meth:`update` of state i with detection ``z[i]`` (z of shape (n, 2)), batched."""
        if not predicted:
            return []
        z = np.asarray(z, dtype=float).reshape(len(predicted), 2)
        m = np.array([s.mean for s in predicted])
        P = np.array([s.cov for s in predicted])
        # S = H P⁻ Hᵀ + R;  K = P⁻ Hᵀ S⁻¹
        K = np.matmul(P[:, :, :2], np.linalg.inv(P[:, :2, :2] + self.R))
        # s = s⁻ + K ν
        mean = m + np.matmul(K, (z - m[:, :2])[:, :, None])[:, :, 0]
        IKH = np.eye(4) - np.matmul(K, H)
        # Joseph form: P = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ
        cov = np.matmul(np.matmul(IKH, P), IKH.transpose(0, 2, 1))
        cov += np.matmul(np.matmul(K, self.R), K.transpose(0, 2, 1))
        return [GaussianState(t=s.t, mean=mean[i], cov=cov[i]) for i, s in enumerate(predicted)]
