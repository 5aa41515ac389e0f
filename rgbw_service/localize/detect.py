"""From the occupancy vector x on the ground grid to detections (the step that sets precision).

The solvers return x ≥ 0 over candidate points (atoms of every kind summed per point). A person
rarely gives one clean spike: the ℓ1 solutions split a person's unit of mass over neighbouring
points whose rectangles nearly coincide, and leave small coefficients that explain noise (a
shadow, a false blob, the part of a body outside the rectangle).

Extraction is a greedy non-maximum suppression on *mass*, not on peak values:

1. for every support point, its mass M_i = Σ x_j over the support points within ``radius``;
2. take the point with the largest mass; if that mass is below ``threshold``, stop;
3. emit the x-weighted centroid of the support within ``radius`` of it, and remove those points;
4. repeat.

``radius`` (0.4 m) is below the distance two people can stand apart (bodies of 0.4–0.5 m) and
above the spread of one person's split mass; ``threshold`` (default 0.5) rejects coefficients
that explain less than half a person's rectangle. Raising the threshold trades recall for
precision.
"""

from __future__ import annotations

import numpy as np

from rgbw_service.errors import InputError


def _clusters(
    points: np.ndarray,
    occupancy: np.ndarray,
    *,
    threshold: float,
    radius: float,
    support_tol: float,
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """The greedy suppression of the module text, after checking the arguments: the points
    and occupancy as float arrays, and the indices into them of each cluster it emits, by
    decreasing mass."""
    pts = np.asarray(points, dtype=float)
    x = np.asarray(occupancy, dtype=float).ravel()
    if pts.ndim != 2 or pts.shape != (x.size, 2):
        raise InputError(f"points, occupancy: shapes {pts.shape} and {x.shape} do not match")
    if not (radius > 0 and threshold >= 0):
        raise InputError(
            f"radius, threshold: expected radius > 0 and threshold ≥ 0, got {radius}, {threshold}"
        )
    if not np.all(np.isfinite(x)):
        raise InputError("occupancy: expected finite values (x ≥ 0), got NaN or infinite")
    on = np.flatnonzero(x > support_tol)
    if on.size == 0:
        return pts, x, []
    P, w = pts[on], x[on]
    near = np.hypot(P[:, None, 0] - P[None, :, 0], P[:, None, 1] - P[None, :, 1]) <= radius
    alive = np.ones(on.size, dtype=bool)
    out: list[np.ndarray] = []
    while alive.any():
        mass = (near & alive[None, :]) @ w
        mass[~alive] = -1.0
        i = int(np.argmax(mass))
        if mass[i] < threshold:
            break
        grp = near[i] & alive
        out.append(on[grp])
        alive &= ~grp
    return pts, x, out


def extract_detections(
    points: np.ndarray,
    occupancy: np.ndarray,
    *,
    threshold: float = 0.5,
    radius: float = 0.4,
    support_tol: float = 1e-6,
) -> np.ndarray:
    """Detections from an occupancy vector.

    Parameters
    ----------
    points : ndarray of shape (m, 2), candidate ground points, metres
    occupancy : ndarray of shape (m,), x summed over kinds (≥ 0)
    threshold : least cluster mass of a detection
    radius : clustering and suppression radius, metres
    support_tol : coefficients at or below this are ignored

    Returns
    -------
    ndarray of shape (k, 2): detections, metres, by decreasing mass
    """
    pts, x, groups = _clusters(
        points, occupancy, threshold=threshold, radius=radius, support_tol=support_tol
    )
    out = [(x[g] @ pts[g]) / x[g].sum() for g in groups]
    return np.asarray(out).reshape(-1, 2)


def detected_mass(
    points: np.ndarray,
    occupancy: np.ndarray,
    *,
    threshold: float = 0.5,
    radius: float = 0.4,
    support_tol: float = 1e-6,
) -> np.ndarray:
    """The part of ``occupancy`` that :func:`extract_detections` turns into detections (the
    coefficients of the clusters it emits; 0 elsewhere): ndarray of shape (m,)."""
    _, x, groups = _clusters(
        points, occupancy, threshold=threshold, radius=radius, support_tol=support_tol
    )
    out = np.zeros_like(x)
    for g in groups:
        out[g] = x[g]
    return out
