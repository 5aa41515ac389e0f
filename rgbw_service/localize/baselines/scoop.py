"""SCOOP-style greedy set cover ([17]) on the foreground rectangles.

Occupancy is binary. Each step adds the rectangle that most improves the binary fit of the mask:
covering a foreground pixel not covered yet gains 1, covering a background pixel costs
``penalty``. The step stops when the best gain is below ``min_gain`` of the rectangle's area.
Gains are box sums of ``(uncovered F) − penalty · (1 − F)``, read from an integral image that is
updated after each pick, so a frame costs O(picks · (n_pixels + m)).
"""

from __future__ import annotations

import numpy as np

from rgbw_service.localize.dictionary import Dictionary
from rgbw_service.localize.observation import Observation


def scoop(
    dictionary: Dictionary,
    obs: Observation,
    *,
    penalty: float = 1.0,
    min_gain: float = 0.25,
    max_people: int = 60,
) -> np.ndarray:
    """Greedy binary occupancy: ndarray of shape (m,) with values in {0, 1}."""
    fg = dictionary.foreground
    F = obs.F.astype(np.float64)
    x = np.zeros(fg.size)
    score = F - penalty * (1.0 - F)  # pixel value of covering it now
    for _ in range(max_people):
        gain = fg.correlate(score)
        gain[x > 0] = -np.inf
        j = int(np.argmax(gain))
        if not gain[j] > min_gain * fg.area[j]:
            break
        x[j] = 1.0
        u0, v0, u1, v1 = (int(t) for t in fg.rects[j])
        blk = score[v0:v1, u0:u1]
        blk[blk > 0] = 0.0  # covered foreground gains nothing more; background keeps its cost
    return x
