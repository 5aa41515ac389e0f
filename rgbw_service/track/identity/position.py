r"""The W-position evidence of the ``temporal`` identity (``position_weight`` β > 0).

The device's latest W-only position wᵢ (centre of mass of its rings, at most ``position_ms``
old) scored under every track on the relative scale of the chain scores; it is the β term of
M_ij in :mod:`.temporal`'s docstring:

.. math:: \beta \left[\log \mathcal N(t_j; w_i, \sigma_w^2 I)
          - \log \tfrac1J \textstyle\sum_{j'} \mathcal N(t_{j'}; w_i, \sigma_w^2 I)\right]
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from rgbw_service.track.identity.base import track_positions
from rgbw_service.track.identity.numeric import logsumexp
from rgbw_service.track.identity.params import TemporalParams
from rgbw_service.track.tracker import TrackState


def position_evidence(
    p: TemporalParams,
    positions: Mapping[str, tuple[int, tuple[float, float]]],
    t: int,
    devices: Sequence[str],
    tracks: Sequence[TrackState],
) -> np.ndarray | float:
    """β [log N(t_j; w_i, σ_w²) − log mean_j′ N(t_j′; w_i, σ_w²)], (D, J); 0 when β = 0.

    ``positions``: device → (time heard, UNIX ms; wᵢ), the devices' latest W positions.
    """
    if p.position_weight <= 0 or not tracks:
        return 0.0
    txy = track_positions(tracks)  # (J, 2)
    out = np.zeros((len(devices), len(tracks)))
    rows, w = [], []
    for i, dev in enumerate(devices):
        tw = positions.get(dev)
        if tw is not None and t - tw[0] <= p.position_ms:
            rows.append(i)
            w.append(tw[1])
    if rows:
        # log N(t_j; w_i, σ_w² I) up to a constant, (n, J)
        d2 = np.sum((txy[None, :, :] - np.asarray(w)[:, None, :]) ** 2, axis=2)
        ll = -0.5 * d2 / p.position_sd**2
        norm = logsumexp(ll, axis=1, keepdims=True) - np.log(len(tracks))
        out[rows] = p.position_weight * (ll - norm)
    return out
