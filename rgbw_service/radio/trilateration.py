"""Least-squares trilateration from radii to ≥ 3 antennas (the W-only baseline of [27]).

The position p minimises Σ_j (‖p − a_j‖ − r_j)² over the antennas a_j (ground x, y) with a
radius r_j. It starts from the linear solution of the differenced circle equations

    2 (a_j − a_α)·p = r_α² − r_j² + ‖a_j‖² − ‖a_α‖²,    j = 1 … α−1,

and refines it by Gauss–Newton. The result is clipped to the site's ground area, where people
can be.
"""

from __future__ import annotations

import numpy as np

from rgbw_service.errors import InputError

MIN_ANTENNAS = 3


def trilaterate(
    anchors: np.ndarray,
    radii: np.ndarray,
    *,
    box: tuple[float, float, float, float] | None = None,
    iterations: int = 10,
) -> tuple[float, float] | None:
    """The least-squares position from ``anchors`` (k, 2) and ``radii`` (k,), metres.

    ``box = (x_min, x_max, y_min, y_max)`` clips the answer. None when k < 3 or the anchors are
    collinear.
    """
    A = np.asarray(anchors, dtype=float).reshape(-1, 2)
    r = np.asarray(radii, dtype=float).ravel()
    if A.shape[0] != r.shape[0]:
        raise InputError(f"anchors, radii: expected (k, 2) and (k,), got {A.shape}, {r.shape}")
    ok = np.isfinite(r)
    A, r = A[ok], r[ok]
    if A.shape[0] < MIN_ANTENNAS:
        return None
    M = 2.0 * (A[:-1] - A[-1])
    v = r[-1] ** 2 - r[:-1] ** 2 + (A[:-1] ** 2).sum(1) - (A[-1] ** 2).sum()
    if np.linalg.matrix_rank(M) < 2:
        return None
    p = np.linalg.lstsq(M, v, rcond=None)[0]
    for _ in range(iterations):
        diff = p - A
        dist = np.maximum(np.linalg.norm(diff, axis=1), 1e-9)
        res = dist - r
        J = diff / dist[:, None]
        step = np.linalg.lstsq(J, -res, rcond=None)[0]
        p = p + step
        if float(np.linalg.norm(step)) < 1e-6:
            break
    if box is not None:
        p = np.array([np.clip(p[0], box[0], box[1]), np.clip(p[1], box[2], box[3])])
    return float(p[0]), float(p[1])
