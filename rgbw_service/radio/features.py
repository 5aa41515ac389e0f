"""The temporal feature vector of noise detection (paper §3.2, Eq. 4).

For one device, time step n is its n-th RSS sample (samples arrive at 2–5 Hz, irregularly).
The feature vector at step n gathers the corrected radii of *all* antennas at steps n, n−1, …,
n−L+1 (L = ``lags``; L = 1 is the variant without temporal features of Fig. 8):

    x(n) = {r̂_1(n), …, r̂_α(n), r̂_1(n−1), …, r̂_α(n−1), …}          (Eq. 4)

Missing samples are explicit. A reading is missing when the antenna did not hear the sample
(dropout or rejected reading), or when the lag reaches before the device's first sample or
further back than ``window_ms`` from step n. Each lag therefore contributes 2α numbers: the α
radii, a missing one replaced by the antenna's fill value (the median corrected radius of the
calibration data, stored in the model), then α indicators (1 = missing). The classifier thus
sees *that* a value is absent, never a silent zero. Radii are clipped to [0, ``r_max``] so that
a single absurd reading cannot dominate the standardisation.
"""

from __future__ import annotations

import numpy as np

from rgbw_service.errors import InputError


def feature_names(antennas: tuple[str, ...], lags: int) -> list[str]:
    """Names of the columns of :func:`temporal_features`, e.g. ``r̂[A1](t-1)``."""
    out: list[str] = []
    for k in range(lags):
        lag = "t" if k == 0 else f"t-{k}"
        out += [f"r̂[{a}]({lag})" for a in antennas]
        out += [f"missing[{a}]({lag})" for a in antennas]
    return out


def temporal_features(
    t: np.ndarray,
    r_hat: np.ndarray,
    *,
    lags: int,
    window_ms: int,
    fill: np.ndarray,
    r_max: float,
    start: np.ndarray | None = None,
) -> np.ndarray:
    """Eq. 4 feature vectors of one device's sample sequence.

    Parameters
    ----------
    t : ndarray of shape (n,), capture times in non-decreasing order, ms
    r_hat : ndarray of shape (n, α), corrected radii, metres; NaN where missing
    lags : L ≥ 1, the number of time steps per vector (1 = current time only)
    window_ms : lags older than this relative to the current step count as missing
    fill : ndarray of shape (α,), the value that stands in for a missing radius
    r_max : radii are clipped to [0, r_max], metres
    start : int ndarray of shape (n,), the row where row i's sequence begins (several devices'
        sequences stacked; lags never reach before it); None: one sequence starting at row 0

    Returns
    -------
    ndarray of shape (n, 2 · α · L); row n uses only rows ≤ n (causal).
    """
    t = np.asarray(t, dtype=np.int64)
    if t.ndim != 1:
        raise InputError(f"t: expected shape (n,), capture times in ms, got {t.shape}")
    R = np.asarray(r_hat, dtype=float)
    if R.ndim != 2 or R.shape[0] != t.shape[0]:
        raise InputError(f"r_hat: expected shape ({t.shape[0]}, α), got {R.shape}")
    n, alpha = R.shape
    fill = np.asarray(fill, dtype=float)
    if fill.shape != (alpha,):
        raise InputError(f"fill: expected shape ({alpha},), got {fill.shape}")
    if lags < 1:
        raise InputError(f"lags: expected ≥ 1, got {lags}")
    first = np.zeros(n, dtype=np.int64) if start is None else np.asarray(start, dtype=np.int64)
    if first.shape != (n,):
        raise InputError(f"start: expected shape ({n},), got {first.shape}")
    out = np.empty((n, 2 * alpha * lags))
    idx = np.arange(n)
    for k in range(lags):
        src = idx - k
        ok = src >= first
        srcc = np.where(ok, src, 0)
        ok &= (t - t[srcc]) <= window_ms
        vals = R[srcc]
        missing = ~ok[:, None] | ~np.isfinite(vals)
        col = 2 * alpha * k
        out[:, col : col + alpha] = np.where(missing, fill[None, :], np.clip(vals, 0.0, r_max))
        out[:, col + alpha : col + 2 * alpha] = missing
    return out
