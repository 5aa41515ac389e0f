"""RSS fingerprinting (a W-only baseline of Table 1): k nearest reference points.

Reference points are collected in the calibration walk: the walk's labelled samples are binned
into square cells of ``cell_m``; a cell with at least ``min_samples`` samples becomes a
reference point at the mean true position of its samples, with the per-antenna median RSS as its
fingerprint (NaN when the antenna never heard a sample there). A query RSS vector is compared to
every fingerprint by the root-mean-square dB difference over the antennas both have; the
estimate is the mean position of the ``k`` nearest reference points.
"""

from __future__ import annotations

import warnings

import numpy as np

from rgbw_service.errors import InputError


def reference_points(
    xy: np.ndarray, rss: np.ndarray, *, cell_m: float = 0.5, min_samples: int = 2
) -> tuple[np.ndarray, np.ndarray]:
    """Build the fingerprint database.

    Parameters
    ----------
    xy : ndarray of shape (n, 2), true positions of the calibration samples, metres
    rss : ndarray of shape (n, α), their RSS, dBm, NaN where missing
    cell_m : side of the binning cell, metres
    min_samples : cells with fewer samples are dropped

    Returns
    -------
    ref_xy : ndarray of shape (m, 2); ref_rss : ndarray of shape (m, α), NaN where unheard
    """
    xy = np.asarray(xy, dtype=float)
    rss = np.asarray(rss, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2 or rss.ndim != 2 or rss.shape[0] != xy.shape[0]:
        raise InputError(f"xy, rss: expected shapes (n, 2), (n, α), got {xy.shape}, {rss.shape}")
    cells = np.floor(xy / cell_m).astype(np.int64)
    keys, inverse, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    ref_xy, ref_rss = [], []
    for c in range(len(keys)):
        if counts[c] < min_samples:
            continue
        sel = inverse == c
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN column → NaN
            ref_rss.append(np.nanmedian(rss[sel], axis=0))
        ref_xy.append(xy[sel].mean(axis=0))
    alpha = rss.shape[1]
    return (
        np.array(ref_xy, dtype=float).reshape(-1, 2),
        np.array(ref_rss, dtype=float).reshape(-1, alpha),
    )


def knn_locate(
    query: np.ndarray, ref_xy: np.ndarray, ref_rss: np.ndarray, *, k: int = 3, min_shared: int = 2
) -> np.ndarray:
    """Positions of RSS queries by their k nearest fingerprints.

    Parameters
    ----------
    query : ndarray of shape (q, α), dBm, NaN where missing
    ref_xy, ref_rss : the database of :func:`reference_points`, shapes (m, 2) and (m, α)
    k : neighbours averaged
    min_shared : a reference point is comparable only if it shares this many antennas

    Returns
    -------
    ndarray of shape (q, 2), NaN rows where no reference point is comparable.
    """
    Q = np.asarray(query, dtype=float)
    if Q.ndim != 2 or Q.shape[1] != ref_rss.shape[1]:
        raise InputError(f"query: expected shape (q, {ref_rss.shape[1]}), got {Q.shape}")
    out = np.full((Q.shape[0], 2), np.nan)
    if ref_xy.shape[0] == 0:
        return out
    diff = Q[:, None, :] - ref_rss[None, :, :]  # (q, m, α)
    both = np.isfinite(diff)
    shared = both.sum(axis=2)
    sq = np.where(both, diff, 0.0) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        dist = np.sqrt(sq.sum(axis=2) / shared)
    dist[shared < min_shared] = np.inf
    kk = min(k, ref_xy.shape[0])
    nearest = np.argsort(dist, axis=1)[:, :kk]
    for i in range(Q.shape[0]):
        sel = nearest[i][np.isfinite(dist[i, nearest[i]])]
        if sel.size:
            out[i] = ref_xy[sel].mean(axis=0)
    return out
