"""Error-bound targets for the support vector regressions of Eq. 5 (paper §3.3).

The SVRs learn B_l(r̂) and B_h(r̂), the range the true radius falls in given a corrected radius.
Their training targets are local empirical quantiles: for each training reading, the q_lo and
q_hi quantiles of the true distance among the ``k`` readings of the same antenna whose corrected
radius is nearest. The SVR then smooths these into functions of r̂ (the spread grows with
distance, Fig. 2d).
"""

from __future__ import annotations

import numpy as np

from rgbw_service.errors import InputError


def local_quantile_targets(
    r_hat: np.ndarray, d: np.ndarray, *, quantiles: tuple[float, float], k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local quantiles of the true distance around each corrected radius.

    Parameters
    ----------
    r_hat : ndarray of shape (n,), corrected radii, metres
    d : ndarray of shape (n,), true distances, metres
    quantiles : (q_lo, q_hi) in (0, 1), q_lo < q_hi
    k : neighbourhood size (clipped to n)

    Returns
    -------
    (x, lo, hi), each of shape (n,): the readings sorted by r̂ and their two targets.
    """
    r_hat = np.asarray(r_hat, dtype=float).ravel()
    d = np.asarray(d, dtype=float).ravel()
    q_lo, q_hi = quantiles
    if not 0.0 < q_lo < q_hi < 1.0:
        raise InputError(f"quantiles: expected 0 < lo < hi < 1, got {quantiles}")
    n = r_hat.size
    if n == 0 or d.shape != r_hat.shape:
        raise InputError(f"r_hat, d: expected equal non-empty shapes, got {r_hat.shape}, {d.shape}")
    order = np.argsort(r_hat, kind="stable")
    x, y = r_hat[order], d[order]
    k = int(min(max(k, 1), n))
    # A window of k consecutive readings (in r̂ order) around each one: sliding quantiles.
    start = np.clip(np.arange(n) - k // 2, 0, n - k)
    windows = y[start[:, None] + np.arange(k)[None, :]]
    lo = np.quantile(windows, q_lo, axis=1)
    hi = np.quantile(windows, q_hi, axis=1)
    return x, lo, hi
