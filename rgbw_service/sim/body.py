"""Body shapes in 3-D and their silhouettes in a camera's mask.

A person is six convex parts, each the convex hull of three horizontal elliptical rings:
head (with the neck), torso (hips to shoulders), two legs and two arms. Legs and arms swing
with the gait phase and the walking speed. Heights, shoulder widths, torso depths and limb
thicknesses vary between people, so the silhouettes are not the dictionary's rectangles.
The clean silhouette mask of a frame is the union of every part's projection, rasterised with
``cv2.fillConvexPoly`` at mask resolution with sub-pixel precision.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rgbw_service.site.camera import project
from rgbw_service.site.model import Camera

N_PARTS = 6
N_RINGS = 3
N_RING_POINTS = 8
_SHIFT = 3  # fixed-point bits of cv2's sub-pixel polygon coordinates
_ANG = np.linspace(0.0, 2.0 * np.pi, N_RING_POINTS, endpoint=False)


@dataclass(frozen=True)
class BodyShape:
    """The build of one person, metres."""

    height: float
    half_width: float
    depth: float
    head_r: float
    leg_r: float
    arm_r: float


def draw_body(rng: np.random.Generator, radius: float) -> BodyShape:
    """A random build whose shoulders fit the collision disc of ``radius`` metres."""
    height = float(np.clip(rng.normal(1.72, 0.09), 1.50, 1.95))
    return BodyShape(
        height=height,
        half_width=float(radius - rng.uniform(0.01, 0.04)),
        depth=float(rng.uniform(0.09, 0.14)),
        head_r=float(rng.uniform(0.095, 0.11) * height / 1.72),
        leg_r=float(rng.uniform(0.065, 0.09)),
        arm_r=float(rng.uniform(0.035, 0.05)),
    )


def _rings(shape: BodyShape, phase: float, speed: float) -> np.ndarray:
    """Ring parameters in the body frame, ndarray of shape (N_PARTS, N_RINGS, 5).

    Each ring is ``(forward, left, z, semi-axis left, semi-axis forward)``.
    """
    h, w, dp = shape.height, shape.half_width, shape.depth
    hr, lr, ar = shape.head_r, shape.leg_r, shape.arm_r
    swing = 0.33 * min(speed / 1.3, 1.2) * h / 1.72 * np.sin(phase)
    hip, sho = 0.52 * h, 0.81 * h
    hip_off = 0.45 * w
    out = np.empty((N_PARTS, N_RINGS, 5))
    # head and neck
    out[0] = [
        [0.0, 0.0, 0.82 * h, 0.45 * hr, 0.45 * hr],
        [0.0, 0.0, h - hr, hr, hr],
        [0.0, 0.0, h - 0.15 * hr, 0.53 * hr, 0.53 * hr],
    ]
    # torso
    out[1] = [
        [0.0, 0.0, hip - 0.03 * h, 0.85 * w, dp],
        [0.0, 0.0, 0.67 * h, 0.88 * w, dp * 0.95],
        [0.0, 0.0, sho, w, dp * 1.05],
    ]
    # legs (left swings forward when sin(phase) > 0)
    for k, side in ((2, 1.0), (3, -1.0)):
        f = side * swing
        out[k] = [
            [0.0, side * hip_off, hip, lr, lr],
            [0.5 * f, side * hip_off, 0.28 * h, 0.85 * lr, 0.85 * lr],
            [f, side * hip_off, 0.04, 0.65 * lr, 1.2 * lr],
        ]
    # arms swing against the leg of the same side
    for k, side in ((4, 1.0), (5, -1.0)):
        f = -0.6 * side * swing
        lat = side * (w + ar * 0.6)
        out[k] = [
            [0.0, lat, sho - 0.02 * h, ar, ar],
            [0.5 * f, lat + side * 0.01, 0.62 * h, 0.9 * ar, 0.9 * ar],
            [f, lat + side * 0.02, 0.44 * h, 0.8 * ar, 0.8 * ar],
        ]
    return out


def body_points(
    shapes: list[BodyShape],
    xy: np.ndarray,
    heading: np.ndarray,
    phase: np.ndarray,
    speed: np.ndarray,
) -> np.ndarray:
    """World points of everyone's body parts.

    Parameters
    ----------
    shapes : one build per person (n of them)
    xy : ndarray of shape (n, 2), ground positions
    heading : ndarray of shape (n,), radians from +x
    phase, speed : ndarrays of shape (n,), gait phase (radians) and speed (m/s)

    Returns
    -------
    ndarray of shape (n, N_PARTS, N_RINGS * N_RING_POINTS, 3)
    """
    n = len(shapes)
    if n == 0:
        return np.zeros((0, N_PARTS, N_RINGS * N_RING_POINTS, 3))
    rings = np.stack(
        [_rings(s, float(p), float(v)) for s, p, v in zip(shapes, phase, speed, strict=True)]
    )
    c, s = np.cos(_ANG), np.sin(_ANG)
    fwd = rings[..., 0:1] + rings[..., 4:5] * s  # (n, P, R, K)
    left = rings[..., 1:2] + rings[..., 3:4] * c
    z = np.broadcast_to(rings[..., 2:3], fwd.shape)
    ch, sh = np.cos(heading)[:, None, None, None], np.sin(heading)[:, None, None, None]
    wx = xy[:, 0, None, None, None] + fwd * ch - left * sh
    wy = xy[:, 1, None, None, None] + fwd * sh + left * ch
    pts = np.stack([wx, wy, z], axis=-1)
    return pts.reshape(n, N_PARTS, N_RINGS * N_RING_POINTS, 3)


def render_points(camera: Camera, points: np.ndarray, *, min_depth: float = 0.2) -> np.ndarray:
    """Rasterise body parts as the union of their projected convex hulls.

    Parameters
    ----------
    camera : the camera (``P`` at mask resolution)
    points : ndarray of shape (n, N_PARTS, n_points, 3), from :func:`body_points`
    min_depth : a person with any point closer to the camera than this (metres) is not drawn
        (it would be a person standing on the lens)

    Returns
    -------
    ndarray of shape (camera.height, camera.width), bool
    """
    img = np.zeros((camera.height, camera.width), dtype=np.uint8)
    if points.shape[0] == 0:
        return img.astype(bool)
    n, parts, k, _ = points.shape
    uv, depth = project(camera.matrix, points.reshape(-1, 3))
    uv = uv.reshape(n, parts, k, 2)
    depth = depth.reshape(n, parts, k)
    ok = np.all(depth > min_depth, axis=(1, 2))
    lim = 4.0 * max(camera.width, camera.height)
    scale = float(1 << _SHIFT)
    for i in np.flatnonzero(ok):
        for j in range(parts):
            q = uv[i, j]
            if np.all(q[:, 0] < 0) or np.all(q[:, 0] >= camera.width):
                continue
            if np.all(q[:, 1] < 0) or np.all(q[:, 1] >= camera.height):
                continue
            q = np.clip(q, -lim, lim).astype(np.float32)
            hull = cv2.convexHull(q)
            # pixel (u, v) covers [u, u+1): cv2 draws pixel centres at integer coordinates
            fixed = np.round((hull - 0.5) * scale).astype(np.int32)
            cv2.fillConvexPoly(img, fixed, 1, lineType=cv2.LINE_8, shift=_SHIFT)
    return img.astype(bool)


def render_silhouettes(
    camera: Camera,
    shapes: list[BodyShape],
    xy: np.ndarray,
    heading: np.ndarray,
    phase: np.ndarray,
    speed: np.ndarray,
) -> np.ndarray:
    """The clean (undegraded) silhouette mask of people posed as given.

    Arguments as in :func:`body_points`; returns a bool ndarray of shape (H, W).
    """
    return render_points(camera, body_points(shapes, xy, heading, phase, speed))
