"""Constant-velocity Kalman prediction (white-noise acceleration model).

With Δ = t₁ − t₀ in seconds and the state s = (x, y, vx, vy),

    s⁻ = F s,        F = [[I, Δ I], [0, I]]
    P⁻ = F P Fᵀ + Q, Q = q [[Δ³/3 I, Δ²/2 I], [Δ²/2 I, Δ I]]

where q (m²/s³) is the spectral density of the acceleration noise.

:meth:`ConstantVelocityPredictor.predict_many` predicts many states in one stacked product:
numpy's ``matmul`` runs the same BLAS call on every (4, 4) slice as on a single matrix, so each
state gets exactly the bits :meth:`~ConstantVelocityPredictor.predict` gives it
(``tests/test_track_batch_equivalence.py``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.track.base import GaussianState
from rgbw_service.track.checks import positive


def transition(dt: float) -> np.ndarray:
    """The transition matrix F for a step of ``dt`` seconds: ndarray of shape (4, 4)."""
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    return F


def process_noise(dt: float, q: float) -> np.ndarray:
    """The process noise Q for a step of ``dt`` seconds: ndarray of shape (4, 4)."""
    Q = np.zeros((4, 4))
    Q[0, 0] = Q[1, 1] = dt**3 / 3.0
    Q[0, 2] = Q[2, 0] = Q[1, 3] = Q[3, 1] = dt**2 / 2.0
    Q[2, 2] = Q[3, 3] = dt
    return q * Q


class ConstantVelocityPredictor:
    """Kalman prediction under constant velocity.

    Parameters
    ----------
    q : acceleration noise spectral density, m²/s³ (pedestrians: about 1)
    max_speed : the speed estimate is clipped to this, m/s (a person does not run at 10 m/s;
        clipping keeps a coasting track from flying off after a bad update)
    """

    def __init__(self, *, q: float = 1.0, max_speed: float = 2.5) -> None:
        self.q = positive("q", q, unit=" (m²/s³)")
        self.max_speed = positive("max_speed", max_speed, unit=" (m/s)")

    def predict(self, state: GaussianState, t: int) -> GaussianState:
        dt = (t - state.t) / 1000.0
        if dt < 0:
            raise InputError(f"predict: t={t} is before the state's t={state.t}")
        if dt == 0:
            return state
        F = transition(dt)
        mean = F @ state.mean
        speed = float(np.hypot(mean[2], mean[3]))
        if speed > self.max_speed:
            mean[2:] *= self.max_speed / speed
        # P⁻ = F P Fᵀ + Q
        cov = F @ state.cov @ F.T + process_noise(dt, self.q)
        return GaussianState(t=t, mean=mean, cov=cov)

    def predict_many(self, states: Sequence[GaussianState], t: int) -> list[GaussianState]:
        """:meth:`predict` of every state, batched over the states of each time (same bits)."""
        out: list[GaussianState | None] = [None] * len(states)
        by_t: dict[int, list[int]] = {}
        for i, s in enumerate(states):
            by_t.setdefault(s.t, []).append(i)
        for t0, idx in by_t.items():
            dt = (t - t0) / 1000.0
            if dt < 0:
                raise InputError(f"predict: t={t} is before the state's t={t0}")
            if dt == 0:
                for i in idx:
                    out[i] = states[i]
                continue
            F = transition(dt)
            # s⁻ = F s (one matrix-vector product per state)
            mean = np.matmul(F, np.array([states[i].mean for i in idx])[:, :, None])[:, :, 0]
            speed = np.hypot(mean[:, 2], mean[:, 3])
            for fast in np.flatnonzero(speed > self.max_speed).tolist():
                mean[fast, 2:] *= self.max_speed / float(speed[fast])
            # P⁻ = F P Fᵀ + Q
            cov = np.matmul(np.matmul(F, np.array([states[i].cov for i in idx])), F.T)
            cov += process_noise(dt, self.q)
            for k, i in enumerate(idx):
                out[i] = GaussianState(t=t, mean=mean[k], cov=cov[k])
        return [s for s in out if s is not None]
