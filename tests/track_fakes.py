"""Synthetic stand-ins for the tracker and identity tests: walkers, a noisy detector model,
and ring observations around the true distances (tests only; experiments use a localizer)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rgbw_service.radio.rings import Ring
from rgbw_service.track.identity.base import Observation

ANTENNAS = {"A1": (0.0, 0.0), "A2": (8.0, 0.0), "A3": (8.0, 8.0), "A4": (0.0, 8.0)}
FPS = 15.0


@dataclass
class Walkers:
    """People walking to random goals in [lo, hi]² at 1–1.5 m/s, frames at 15 fps."""

    n: int
    seed: int = 0
    lo: float = 1.0
    hi: float = 7.0

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.xy = self.rng.uniform(self.lo, self.hi, (self.n, 2))
        self.goal = self.rng.uniform(self.lo, self.hi, (self.n, 2))
        self.speed = self.rng.uniform(1.0, 1.5, self.n)

    def step(self) -> np.ndarray:
        d = self.goal - self.xy
        dist = np.linalg.norm(d, axis=1)
        arrived = dist < 0.3
        self.goal[arrived] = self.rng.uniform(self.lo, self.hi, (int(arrived.sum()), 2))
        v = d / np.maximum(dist, 1e-9)[:, None] * self.speed[:, None]
        self.xy = self.xy + v / FPS
        return self.xy.copy()


def noisy_detections(
    xy: np.ndarray,
    rng: np.random.Generator,
    *,
    sd: float = 0.1,
    miss: float = 0.05,
    false_alarms: float = 0.1,
) -> np.ndarray:
    """Truth (n, 2) with Gaussian noise, misses and Poisson false alarms: shape (k, 2)."""
    kept = xy[rng.random(len(xy)) >= miss]
    det = kept + rng.normal(0.0, sd, kept.shape)
    fa = rng.uniform(0.0, 8.0, (rng.poisson(false_alarms), 2))
    return np.vstack([det, fa]).reshape(-1, 2)


def observation(
    device: str, xy: np.ndarray, rng: np.random.Generator, *, sd: float = 0.1, half: float = 0.5
) -> Observation:
    """Rings around the true distances to the four antennas (log-normal radius noise)."""
    rings = []
    for a, (ax, ay) in ANTENNAS.items():
        d = float(np.hypot(xy[0] - ax, xy[1] - ay))
        r = d * float(np.exp(rng.normal(0.0, sd)))
        rings.append(Ring(a, ax, ay, max(r - half, 0.0), r + half))
    return Observation(device, tuple(rings), (float(xy[0]), float(xy[1])))
