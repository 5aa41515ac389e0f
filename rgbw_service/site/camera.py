"""Camera geometry: pinhole cameras, projection, and the person model's image rectangle.

Conventions (``docs/site.md``): ``P`` maps homogeneous world points (x, y, z, 1), metres, to
homogeneous pixels (u, v, 1) of the published mask; u grows to the right, v downwards, and
pixel (u, v) covers [u, u+1) × [v, v+1), so pixel centres sit at half-integers.
"""

from __future__ import annotations

import math

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.site.model import Camera, Ground, Person


def pinhole_P(
    *,
    x: float,
    y: float,
    z: float,
    yaw_deg: float,
    tilt_deg: float,
    hfov_deg: float,
    width: int,
    height: int,
) -> np.ndarray:
    """Projection matrix of an ideal pinhole camera (square pixels, centred principal point).

    Parameters
    ----------
    x, y, z : camera centre C in the world, metres (z is its height above the ground).
    yaw_deg : heading of the optical axis on the ground, degrees counter-clockwise from +x.
    tilt_deg : angle of the optical axis below the horizon, degrees (0 = horizontal).
    hfov_deg : horizontal field of view, degrees, in (0, 180).
    width, height : mask size in pixels.

    Returns
    -------
    ndarray of shape (3, 4)
        ``P = K [R | -R C]`` with ``K = [[f, 0, W/2], [0, f, H/2], [0, 0, 1]]`` and
        ``f = (W/2) / tan(hfov/2)``; rows of R are the camera's right, down and forward axes.
    """
    if not 0.0 < hfov_deg < 180.0:
        raise InputError(f"hfov_deg: expected a value in (0, 180) degrees, got {hfov_deg}")
    if width <= 0 or height <= 0:
        raise InputError(f"width, height: expected positive pixel counts, got {width}×{height}")
    if not -90.0 < tilt_deg < 90.0:
        raise InputError(f"tilt_deg: expected a value in (-90, 90) degrees, got {tilt_deg}")
    yaw, tilt = math.radians(yaw_deg), math.radians(tilt_deg)
    fwd = np.array(
        [math.cos(tilt) * math.cos(yaw), math.cos(tilt) * math.sin(yaw), -math.sin(tilt)]
    )
    right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])  # fwd × up, normalised
    down = np.cross(fwd, right)
    R = np.stack([right, down, fwd])
    C = np.array([x, y, z], dtype=float)
    f = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    K = np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])
    return np.asarray(K @ np.hstack([R, (-R @ C)[:, None]]))


def same_aspect(image: tuple[int, int], mask: tuple[int, int]) -> bool:
    """Whether a ``(width, height)`` image downsized to a ``(width, height)`` mask keeps its
    aspect ratio: the mask width the image's aspect gives at the mask height, within 1 pixel
    or 1 % of the width (rounding). The camera agent refuses frames that fail it, and
    ``rgbw site calibrate-camera`` a mask that fails it."""
    (W, H), (w, h) = image, mask
    return abs(w - h * W / H) <= max(1.0, 0.01 * w)


def normalized_P(P: np.ndarray) -> np.ndarray:
    """P scaled so that its third row gives the depth in metres (positive in front).

    A projection matrix is defined up to scale; we fix the scale with ‖m₃‖ = 1 and the sign with
    det(M) > 0, M the left 3×3 block, so that ``(P X)_3`` is the depth of X along the axis.
    """
    P = np.asarray(P, dtype=float)
    if P.shape != (3, 4):
        raise InputError(f"P: expected shape (3, 4), got {P.shape}")
    M = P[:, :3]
    s = np.sign(np.linalg.det(M)) / np.linalg.norm(M[2])
    return np.asarray(P * s)


def project(P: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project world points.

    Parameters
    ----------
    P : ndarray of shape (3, 4)
    X : ndarray of shape (n, 3), world points in metres

    Returns
    -------
    uv : ndarray of shape (n, 2), pixel coordinates (meaningful where depth > 0)
    depth : ndarray of shape (n,), metres along the optical axis (≤ 0 behind the camera)
    """
    Pn = normalized_P(P)
    X = np.asarray(X, dtype=float).reshape(-1, 3)
    h = X @ Pn[:, :3].T + Pn[:, 3]
    depth = h[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = h[:, :2] / depth[:, None]
    return uv, depth


def camera_center(P: np.ndarray) -> np.ndarray:
    """The camera centre C (the right null vector of P), ndarray of shape (3,)."""
    Pn = normalized_P(P)
    return np.asarray(-np.linalg.solve(Pn[:, :3], Pn[:, 3]))


def box_corners(xy: np.ndarray, person: Person, camera_xy: np.ndarray) -> np.ndarray:
    """Corners of the person model standing at each ground point.

    The model is a vertical rectangle ("billboard") of width ``person.width`` and height
    ``person.height`` centred on the point and facing the camera: perpendicular, on the ground,
    to the line from the camera centre's ground point ``camera_xy`` (shape (2,)). A standing
    person seen from any side is about that wide, so its image is the rectangle a silhouette
    fills best (a box's diagonal would be √2 too wide). Returns an ndarray of shape (n, 4, 3).
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    d = xy - np.asarray(camera_xy, dtype=float).reshape(1, 2)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    d = np.where(norm > 1e-9, d / np.maximum(norm, 1e-9), np.array([[1.0, 0.0]]))
    side = np.column_stack([-d[:, 1], d[:, 0]]) * (person.width / 2.0)  # (n, 2)
    out = np.empty((len(xy), 4, 3))
    for k, (s, z) in enumerate(((-1, 0.0), (1, 0.0), (-1, person.height), (1, person.height))):
        out[:, k, :2] = xy + s * side
        out[:, k, 2] = z
    return out


def person_rects(camera: Camera, person: Person, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Image rectangles of the person model at ground points (the foreground atoms of §4.2).

    The rectangle is the bounding box of the projected corners of the person model (a
    camera-facing vertical rectangle, :func:`box_corners`), turned into whole pixels (every
    pixel it overlaps) and clipped to the image.

    Parameters
    ----------
    camera : the camera (its ``P`` at mask resolution)
    person : the person model
    xy : ndarray of shape (n, 2), ground points in metres

    Returns
    -------
    rects : ndarray of shape (n, 4), int: ``u0, v0, u1, v1`` half-open pixel bounds
        (columns u0..u1-1, rows v0..v1-1); all zero where not visible.
    visible : ndarray of shape (n,), bool: every corner is in front of the camera and the
        clipped rectangle is not empty.
    """
    corners = box_corners(xy, person, camera_center(camera.matrix)[:2])
    n, k = corners.shape[:2]
    uv, depth = project(camera.matrix, corners.reshape(-1, 3))
    uv = uv.reshape(n, k, 2)
    depth = depth.reshape(n, k)
    front = np.all(depth > 1e-3, axis=1)
    rects = np.zeros((n, 4), dtype=np.int64)
    if not front.any():
        return rects, front
    uvf = uv[front]
    lo = np.floor(uvf.min(axis=1))
    hi = np.ceil(uvf.max(axis=1))
    W, H = camera.width, camera.height
    u0 = np.clip(lo[:, 0], 0, W)
    v0 = np.clip(lo[:, 1], 0, H)
    u1 = np.clip(hi[:, 0], 0, W)
    v1 = np.clip(hi[:, 1], 0, H)
    r = np.column_stack([u0, v0, u1, v1]).astype(np.int64)
    nonempty = (r[:, 2] > r[:, 0]) & (r[:, 3] > r[:, 1])
    visible = front.copy()
    visible[front] = nonempty
    r[~nonempty] = 0
    rects[front] = r
    return rects, visible


def person_rect(
    camera: Camera, person: Person, x: float, y: float
) -> tuple[int, int, int, int] | None:
    """The image rectangle of the person model standing at (x, y), or None if not visible."""
    rects, vis = person_rects(camera, person, np.array([[x, y]]))
    if not vis[0]:
        return None
    u0, v0, u1, v1 = (int(v) for v in rects[0])
    return u0, v0, u1, v1


def feet_in_image(camera: Camera, xy: np.ndarray) -> np.ndarray:
    """Whether each ground point projects inside the image, in front of the camera.

    ``xy`` has shape (n, 2); returns a bool ndarray of shape (n,).
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    uv, depth = project(camera.matrix, np.column_stack([xy, np.zeros(len(xy))]))
    with np.errstate(invalid="ignore"):
        inside = (
            (depth > 1e-3)
            & (uv[:, 0] >= 0)
            & (uv[:, 0] < camera.width)
            & (uv[:, 1] >= 0)
            & (uv[:, 1] < camera.height)
        )
    return np.asarray(inside)


def ground_coverage(camera: Camera, ground: Ground) -> float:
    """Share of the ground grid's cell centres whose foot point the camera sees, in [0, 1]."""
    from rgbw_service.site.grid import GroundGrid

    return float(feet_in_image(camera, GroundGrid(ground).points).mean())
