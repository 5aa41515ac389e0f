"""Background-subtraction degradation of clean silhouettes.

A real foreground mask (e.g. a mixture-of-Gaussians background model followed by a
morphological clean-up) differs from the true silhouettes in known ways, applied here in
this order to every frame:

1. **Shadows at the feet** are flagged as foreground: an ellipse on the ground plane from
   each person's feet away from the light, of which a share ``shadow_prob`` of pixels fires.
2. **Holes inside bodies** (clothes that look like the background): discs erased at random
   foreground pixels, ``hole_rate`` per foreground pixel.
3. **Ragged boundaries**: each pixel on a silhouette's boundary flips with ``boundary_flip``.
4. **Pepper**: foreground pixels missed with ``miss_prob``.
5. **Morphological closing** (``close_px``): fills small gaps and merges nearby blobs, so
   people close in the image become one blob.
6. **Speckle**: background pixels firing with ``speckle_prob``.
7. **False blobs** (reflections, screens, moving foliage): ellipses born at ``blob_rate`` per
   second at random places, living an exponential ``blob_mean_s``, flickering.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rgbw_service.sim.config import ForegroundParams
from rgbw_service.site.camera import project
from rgbw_service.site.model import Camera

_SHIFT = 3
_ELLIPSE = np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False)


@dataclass
class _Blob:
    u: float
    v: float
    a: float
    b: float
    angle: float
    frames_left: int


class ForegroundDegrader:
    """Turns clean silhouette masks of one camera into realistic foreground masks.

    Parameters
    ----------
    camera : the camera whose masks are degraded
    params : degradation parameters
    fps : frame rate (false blobs are born and die in seconds)
    rng : this camera's own random stream
    """

    def __init__(
        self, camera: Camera, params: ForegroundParams, fps: float, rng: np.random.Generator
    ) -> None:
        self.camera = camera
        self.p = params
        self.fps = fps
        self.rng = rng
        light = rng.uniform(-np.pi, np.pi)  # azimuth the shadows point to, fixed per scene
        self.light = np.array([np.cos(light), np.sin(light)])
        self._blobs: list[_Blob] = []
        k = params.close_px
        self._kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)) if k > 1 else None
        self._k3 = np.ones((3, 3), np.uint8)

    def _shadows(self, feet: np.ndarray, heights: np.ndarray) -> np.ndarray:
        """Shadow layer, uint8 (H, W): ground ellipses behind each person's feet."""
        cam, p = self.camera, self.p
        img = np.zeros((cam.height, cam.width), np.uint8)
        if len(feet) == 0 or p.shadow_prob <= 0.0 or p.shadow_length <= 0.0:
            return img
        L = p.shadow_length * heights  # (n,)
        d, n = self.light, np.array([-self.light[1], self.light[0]])
        c, s = np.cos(_ELLIPSE), np.sin(_ELLIPSE)
        centre = feet + (L / 2.0)[:, None] * d[None, :]
        along = (L / 2.0 + 0.12)[:, None] * c[None, :]
        across = 0.2 * s[None, :]
        pts = centre[:, None, :] + along[..., None] * d + across[..., None] * n
        world = np.concatenate([pts, np.zeros((*pts.shape[:2], 1))], axis=-1)
        uv, depth = project(cam.matrix, world.reshape(-1, 3))
        uv = uv.reshape(len(feet), -1, 2)
        depth = depth.reshape(len(feet), -1)
        lim = 4.0 * max(cam.width, cam.height)
        for i in range(len(feet)):
            if np.any(depth[i] < 0.2):
                continue
            q = np.clip(uv[i], -lim, lim).astype(np.float32)
            hull = cv2.convexHull(q)
            fixed = np.round((hull - 0.5) * (1 << _SHIFT)).astype(np.int32)
            cv2.fillConvexPoly(img, fixed, 1, lineType=cv2.LINE_8, shift=_SHIFT)
        keep = self.rng.random(img.shape) < p.shadow_prob
        return np.asarray(img & keep.astype(np.uint8))

    def _holes(self, m: np.ndarray) -> None:
        p, rng = self.p, self.rng
        ys, xs = np.nonzero(m)
        if len(ys) == 0 or p.hole_rate <= 0.0:
            return
        k = int(rng.poisson(p.hole_rate * len(ys)))
        if k == 0:
            return
        pick = rng.integers(0, len(ys), size=k)
        radii = rng.uniform(0.6, p.hole_radius_px, size=k)
        for y, x, r in zip(ys[pick], xs[pick], radii, strict=True):
            cv2.circle(m, (int(x), int(y)), round(r), 0, thickness=-1)

    def _false_blobs(self, m: np.ndarray) -> None:
        p, rng, cam = self.p, self.rng, self.camera
        for _ in range(int(rng.poisson(p.blob_rate / self.fps))):
            a = rng.uniform(1.0, p.blob_max_px)
            self._blobs.append(
                _Blob(
                    u=rng.uniform(0, cam.width),
                    v=rng.uniform(0, cam.height),
                    a=a,
                    b=a * rng.uniform(0.4, 1.0),
                    angle=rng.uniform(0.0, 180.0),
                    frames_left=max(1, round(rng.exponential(p.blob_mean_s) * self.fps)),
                )
            )
        alive = []
        for b in self._blobs:
            if rng.random() < 0.85:  # flicker
                cv2.ellipse(
                    m,
                    (round(b.u), round(b.v)),
                    (max(1, round(b.a)), max(1, round(b.b))),
                    b.angle,
                    0,
                    360,
                    1,
                    thickness=-1,
                )
            b.frames_left -= 1
            if b.frames_left > 0:
                alive.append(b)
        self._blobs = alive

    def degrade(self, clean: np.ndarray, feet: np.ndarray, heights: np.ndarray) -> np.ndarray:
        """The foreground mask a background subtractor would output for this frame.

        Parameters
        ----------
        clean : bool ndarray of shape (H, W), the clean silhouettes
        feet : ndarray of shape (n, 2), ground points of the people (for their shadows)
        heights : ndarray of shape (n,), their heights, metres

        Returns
        -------
        bool ndarray of shape (H, W)
        """
        p, rng = self.p, self.rng
        m: np.ndarray = clean.astype(np.uint8) | self._shadows(feet, heights)
        self._holes(m)
        if p.boundary_flip > 0.0:
            edge = np.asarray(cv2.dilate(m, self._k3)) ^ np.asarray(cv2.erode(m, self._k3))
            flip = (rng.random(m.shape) < p.boundary_flip) & (edge > 0)
            m ^= flip.astype(np.uint8)
        if p.miss_prob > 0.0:
            m &= (rng.random(m.shape) >= p.miss_prob).astype(np.uint8)
        if self._kernel is not None:
            m = np.asarray(cv2.morphologyEx(m, cv2.MORPH_CLOSE, self._kernel))
        if p.speckle_prob > 0.0:
            m |= (rng.random(m.shape) < p.speckle_prob).astype(np.uint8)
        self._false_blobs(m)
        return np.asarray(m, dtype=bool)
