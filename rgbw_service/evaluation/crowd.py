"""How crowded a recording is: the truth people's spacing and walking speed.

The paper's Table 3 was recorded with people "1 to 2 meters away from each other" (§6.3);
these numbers say where a scene stands against that, and they need only the truth, so the same
figures can be measured on a real recording.

    spacing : per frame and person, the distance to the nearest other person (m)
    speed   : per person and pair of consecutive truth frames, |Δxy| / Δt (m/s); a person
              is *moving* at speeds above ``STANDING_M_S``
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from rgbw_service.recording.reader import TruthFrame

STANDING_M_S = 0.2
"""Below this speed a person counts as standing, m/s."""


@dataclass(frozen=True)
class CrowdStats:
    """Nearest-neighbour spacing (10th / 50th / 90th percentile, m), the median speed of the
    moving people (m/s), the share of person-frames standing, and the counts behind them."""

    spacing_p10: float
    spacing_median: float
    spacing_p90: float
    moving_speed_median: float
    standing_share: float
    spacings: int
    speeds: int


def crowd_stats(scenes: Iterable[Iterable[TruthFrame]]) -> CrowdStats:
    """:class:`CrowdStats` pooled over scenes, each its truth frames in time order (nan where
    nothing was measured)."""
    nn: list[np.ndarray] = []
    speed: list[float] = []
    for frames in scenes:
        last: dict[int, tuple[int, np.ndarray]] = {}
        for tf in frames:
            # a person listed once per device they carry counts once
            person, first = np.unique(np.asarray(tf.person, dtype=np.int64), return_index=True)
            xy = np.asarray(tf.xy, dtype=float).reshape(-1, 2)[first]
            if len(xy) > 1:
                d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
                np.fill_diagonal(d, np.inf)
                nn.append(d.min(axis=1))
            for p, x in zip(person, xy, strict=True):
                prev = last.get(int(p))
                if prev is not None and tf.t > prev[0]:
                    dt = (tf.t - prev[0]) / 1000.0
                    speed.append(float(np.linalg.norm(x - prev[1])) / dt)
                last[int(p)] = (tf.t, x)
    s = np.concatenate(nn) if nn else np.zeros(0)
    v = np.asarray(speed)
    moving = v[v > STANDING_M_S]
    nan = float("nan")
    return CrowdStats(
        spacing_p10=float(np.percentile(s, 10)) if len(s) else nan,
        spacing_median=float(np.median(s)) if len(s) else nan,
        spacing_p90=float(np.percentile(s, 90)) if len(s) else nan,
        moving_speed_median=float(np.median(moving)) if len(moving) else nan,
        standing_share=float(np.mean(v <= STANDING_M_S)) if len(v) else nan,
        spacings=len(s),
        speeds=len(v),
    )
