"""Small synthetic RSS walks for tests and benchmarks (not the simulator: no crowd, no camera).

One or more phones wander the site's ground at ``rate_hz``. Each antenna's RSS follows the
site's own path-loss law (Eq. 2) on the 3-D distance (antenna height, phone at 1 m), plus
Gaussian shadowing, plus *bursts*: stretches of ``burst_len`` consecutive samples in which one
antenna reads ``burst_db`` dB low (a blocked path) — gross, temporally coherent outliers that
the noise classifier can learn. Readings drop out with probability ``drop``.
"""

from __future__ import annotations

import numpy as np

from rgbw_service.radio.pathloss import path_loss_rss
from rgbw_service.radio.samples import LabelledSamples
from rgbw_service.site.model import Site
from rgbw_service.wire.codec import RssSample

EPOCH_MS = 1_700_000_000_000


def synthetic_walk(
    site: Site,
    *,
    seconds: float = 120.0,
    devices: int = 1,
    rate_hz: float = 4.0,
    shadow_db: float = 2.0,
    burst_prob: float = 0.04,
    burst_len: int = 8,
    burst_db: float = 15.0,
    drop: float = 0.05,
    seed: int = 0,
) -> LabelledSamples:
    """Labelled samples of ``devices`` phones walking for ``seconds`` (see the module doc)."""
    rng = np.random.default_rng(seed)
    g = site.ground
    n = int(seconds * rate_hz)
    alpha = len(site.antennas)
    axyz = np.array([[a.x, a.y, a.z] for a in site.antennas], dtype=float)
    rss0 = np.array([a.rss0 for a in site.antennas])
    beta = np.array([a.beta for a in site.antennas])
    ts, devs, rss_rows, xys = [], [], [], []
    for dv in range(devices):
        # a smooth random walk bouncing off the walls, ~1 m/s
        pos = rng.uniform([g.x_min, g.y_min], [g.x_max, g.y_max])
        heading = rng.uniform(0, 2 * np.pi)
        burst = np.zeros(alpha, dtype=int)
        for k in range(n):
            heading += rng.normal(0.0, 0.4)
            step = np.array([np.cos(heading), np.sin(heading)]) / rate_hz
            nxt = pos + step
            if not (g.x_min < nxt[0] < g.x_max and g.y_min < nxt[1] < g.y_max):
                heading += np.pi
                nxt = np.clip(pos - step, [g.x_min, g.y_min], [g.x_max, g.y_max])
            pos = nxt
            d3 = np.linalg.norm(axyz - np.array([pos[0], pos[1], 1.0]), axis=1)
            rss = path_loss_rss(d3, rss0, beta) + rng.normal(0.0, shadow_db, alpha)
            start = (burst == 0) & (rng.random(alpha) < burst_prob)
            burst[start] = burst_len
            rss = rss - burst_db * (burst > 0)
            burst = np.maximum(burst - 1, 0)
            rss[rng.random(alpha) < drop] = np.nan
            ts.append(EPOCH_MS + round((k + rng.uniform(0, 0.3)) * 1000.0 / rate_hz))
            devs.append(f"dev{dv}")
            rss_rows.append(np.clip(rss, -119.0, -1.0))
            xys.append(pos.copy())
    return LabelledSamples(
        site.antenna_ids,
        np.array(ts, dtype=np.int64),
        tuple(devs),
        np.array(rss_rows).reshape(-1, alpha),
        np.array(xys).reshape(-1, 2),
    )


def to_rss_samples(samples: LabelledSamples) -> list[RssSample]:
    """The wire samples of labelled samples, in time order (NaN readings left out)."""
    wire = (samples.wire_sample(int(i)) for i in np.argsort(samples.t, kind="stable"))
    return [s for s in wire if s.rss]
