"""Camera calibration: the projection matrix ``P`` from world ↔ pixel correspondences.

Two cases (``docs/site_tools.md``):

- **No intrinsics**: at least six points, not all on one plane. A normalised DLT (Hartley &
  Zisserman, Alg. 7.1) gives ``P``; OpenCV decomposes it (``decomposeProjectionMatrix``) and
  refines focal lengths, principal point and pose by minimising the reprojection error
  (``calibrateCamera`` with the DLT as the guess, no distortion). The better of the two is kept.
- **With intrinsics** ``K`` (e.g. from the field of view): at least four points, which may all
  lie on the ground; OpenCV's ``solvePnP`` (IPPE for coplanar points) gives the pose and
  ``P = K [R | t]``.

Degenerate input is refused with the reason: too few points, non-finite values, repeated
points, points on one line, coplanar points without intrinsics, pixels on one line, and points
on both sides of the camera; :func:`load_points` also refuses pixels outside the image. Pixel
coordinates are continuous: the centre of pixel column ``i`` is at ``u = i + 0.5``
(``docs/site.md``).
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from rgbw_service.errors import InputError, SiteError, format_validation_error
from rgbw_service.site.camera import normalized_P, project, same_aspect
from rgbw_service.site.model import StrictFloat, StrictInt

POINTS_SCHEMA = "rgbw.calib-points/1"
_FLAT = 1e-3  # relative singular value below which a point set counts as flat (line, plane)


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ImageSize(_Frozen):
    width: StrictInt = Field(gt=0, le=16384)
    height: StrictInt = Field(gt=0, le=16384)


class Intrinsics(_Frozen):
    """Pinhole intrinsics in pixels of the measurement image (no skew, no distortion)."""

    fx: StrictFloat = Field(gt=0.0)
    fy: StrictFloat = Field(gt=0.0)
    cx: StrictFloat
    cy: StrictFloat

    @property
    def K(self) -> np.ndarray:
        """ndarray of shape (3, 3)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_hfov(cls, hfov_deg: float, size: ImageSize) -> Intrinsics:
        """Square pixels, centred principal point, ``f = (W/2) / tan(hfov/2)``, as ``pinhole_P``."""
        if not 0.0 < hfov_deg < 180.0:
            raise InputError(f"hfov: expected a value in (0, 180) degrees, got {hfov_deg}")
        f = (size.width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
        return cls(fx=f, fy=f, cx=size.width / 2.0, cy=size.height / 2.0)


class Correspondence(_Frozen):
    world: tuple[StrictFloat, StrictFloat, StrictFloat] = Field(description="x, y, z in metres")
    pixel: tuple[StrictFloat, StrictFloat] = Field(description="u, v in pixels of the image")
    label: str | None = None


class PointsFile(_Frozen):
    """A points file, schema ``rgbw.calib-points/1``."""

    schema_: Literal["rgbw.calib-points/1"] = Field(alias="schema")
    image: ImageSize
    intrinsics: Intrinsics | None = None
    points: tuple[Correspondence, ...] = Field(min_length=1)

    @property
    def world(self) -> np.ndarray:
        """ndarray of shape (n, 3)."""
        return np.array([p.world for p in self.points], dtype=float)

    @property
    def pixels(self) -> np.ndarray:
        """ndarray of shape (n, 2)."""
        return np.array([p.pixel for p in self.points], dtype=float)


def load_points(path: str | Path) -> PointsFile:
    """Read and validate a points file; errors name the field (``points.3.pixel``)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SiteError(f"{p}: cannot read the points file: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise SiteError(
            f"{p}: not a UTF-8 text file (byte 0x{exc.object[exc.start]:02x} at offset "
            f"{exc.start}); a points file is UTF-8 JSON"
        ) from None
    except json.JSONDecodeError as exc:
        raise SiteError(f"{p}: not valid JSON: {exc.msg} at line {exc.lineno}") from None
    if isinstance(data, dict) and data.get("schema") != POINTS_SCHEMA:
        raise SiteError(f"{p}: schema: expected {POINTS_SCHEMA!r}, got {data.get('schema')!r}")
    try:
        pts = PointsFile.model_validate(data)
    except ValidationError as exc:
        raise SiteError(format_validation_error(exc, source=str(p))) from None
    W, H = pts.image.width, pts.image.height
    outside = [
        i for i, c in enumerate(pts.points) if not (0 <= c.pixel[0] <= W and 0 <= c.pixel[1] <= H)
    ]
    if outside:
        i = outside[0]
        more = f" (and {len(outside) - 1} more points outside)" if len(outside) > 1 else ""
        raise SiteError(
            f"{p}: points.{i}.pixel: expected (u, v) inside the image, 0 ≤ u ≤ {W} and "
            f"0 ≤ v ≤ {H} (image: {W}×{H}), got {list(pts.points[i].pixel)}{more}"
        )
    return pts


@dataclass(frozen=True)
class Calibration:
    """A calibrated camera.

    ``P`` is ndarray of shape (3, 4), scaled so that ``(P X)_3`` is the depth in metres;
    ``errors`` is ndarray of shape (n,), the reprojection error of each point in pixels.
    """

    P: np.ndarray
    errors: np.ndarray
    method: str

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.errors**2)))

    @property
    def max_error(self) -> float:
        return float(self.errors.max())


def _flatness(points: np.ndarray) -> np.ndarray:
    """Singular values of the centred points relative to the largest (1.0 first)."""
    s = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return s / s[0] if s[0] > 0 else np.zeros_like(s)


def _check_input(world: np.ndarray, pixels: np.ndarray, need: int) -> bool:
    """Refuse degenerate input; return whether the world points are coplanar."""
    n = len(world)
    if world.shape != (n, 3) or pixels.shape != (n, 2):
        raise InputError(
            f"points: expected world of shape (n, 3) and pixels of shape (n, 2), "
            f"got {world.shape} and {pixels.shape}"
        )
    if n < min(need, 4):
        raise InputError(f"points: at least {need} correspondences are needed here, got {n}")
    if not (np.isfinite(world).all() and np.isfinite(pixels).all()):
        raise InputError("points: every coordinate must be a finite number")
    spread = float(np.ptp(world, axis=0).max())
    for i, j in itertools.combinations(range(n), 2):
        if np.linalg.norm(world[i] - world[j]) <= 1e-6 * max(spread, 1e-9):
            raise InputError(f"points {i} and {j}: the same world point is given twice")
    w = _flatness(world)
    if w[1] < _FLAT:
        raise InputError(
            "points: the world points lie on one line; they cannot fix a camera "
            "(spread them over the floor and, without intrinsics, off it)"
        )
    if _flatness(pixels)[1] < _FLAT:
        raise InputError(
            "points: the pixels lie on one line (the camera sees the points edge-on, or the "
            "correspondences are wrong)"
        )
    return bool(w[2] < _FLAT)


def _errors(P: np.ndarray, world: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    uv, depth = project(P, world)
    behind = np.flatnonzero(depth <= 0)
    if behind.size:
        raise InputError(
            f"points {', '.join(map(str, behind[:8]))}: behind the camera for the best fit; "
            "check the correspondences (world and pixel of the same point, same order)"
        )
    return np.asarray(np.linalg.norm(uv - pixels, axis=1))


def _normalizer(x: np.ndarray) -> np.ndarray:
    """Similarity T with T·x̃ centred at 0 and mean distance √d (x of shape (n, d))."""
    d = x.shape[1]
    c = x.mean(axis=0)
    s = math.sqrt(d) / max(float(np.linalg.norm(x - c, axis=1).mean()), 1e-12)
    T = np.eye(d + 1)
    T[:d, :d] *= s
    T[:d, d] = -s * c
    return T


def dlt(world: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """Normalised DLT estimate of P from n ≥ 6 non-coplanar correspondences, shape (3, 4)."""
    Tw, Tp = _normalizer(world), _normalizer(pixels)
    Xn = (Tw @ np.column_stack([world, np.ones(len(world))]).T).T
    xn = (Tp @ np.column_stack([pixels, np.ones(len(pixels))]).T).T
    rows = []
    for X, (u, v, _) in zip(Xn, xn, strict=True):
        # u = p₁·X / p₃·X, v = p₂·X / p₃·X  ⇒  p₁·X − u p₃·X = 0, p₂·X − v p₃·X = 0
        rows.append(np.concatenate([X, np.zeros(4), -u * X]))
        rows.append(np.concatenate([np.zeros(4), X, -v * X]))
    _, s, Vt = np.linalg.svd(np.asarray(rows))
    if s[-2] <= 1e-9 * s[0]:
        raise InputError(
            "points: the correspondences do not fix a single camera (a degenerate "
            "configuration); add points spread in all three directions"
        )
    Pn = Vt[-1].reshape(3, 4)
    P = np.linalg.inv(Tp) @ Pn @ Tw
    if np.linalg.matrix_rank(P[:, :3], tol=1e-9 * float(np.abs(P).max())) < 3:
        raise InputError("points: the fitted P is degenerate (its left 3×3 block is singular)")
    return np.asarray(normalized_P(P))


def _refine(P: np.ndarray, world: np.ndarray, pixels: np.ndarray, size: ImageSize) -> np.ndarray:
    """Refine a DLT estimate with OpenCV (pinhole, no skew, no distortion)."""
    K, R = cv2.decomposeProjectionMatrix(P)[:2]
    K = K / K[2, 2]
    S = np.diag(np.sign(np.diag(K)))  # make the focal lengths positive
    K, R = K @ S, S @ R
    K[0, 1] = 0.0  # OpenCV models no skew
    flags = (
        cv2.CALIB_USE_INTRINSIC_GUESS
        | cv2.CALIB_ZERO_TANGENT_DIST
        | cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3
        | cv2.CALIB_FIX_K4 | cv2.CALIB_FIX_K5 | cv2.CALIB_FIX_K6
    )  # fmt: skip
    _, K2, _, rvecs, tvecs = cv2.calibrateCamera(
        [world.astype(np.float32)],
        [pixels.astype(np.float32)],
        (size.width, size.height),
        K.astype(np.float64),
        np.zeros(5),
        flags=flags,
    )
    R2, _ = cv2.Rodrigues(rvecs[0])
    return np.asarray(normalized_P(K2 @ np.hstack([R2, tvecs[0].reshape(3, 1)])))


def _pnp(world: np.ndarray, pixels: np.ndarray, K: np.ndarray, coplanar: bool) -> np.ndarray:
    if coplanar:
        flag = cv2.SOLVEPNP_IPPE
    elif len(world) >= 6:
        flag = cv2.SOLVEPNP_ITERATIVE
    else:
        flag = cv2.SOLVEPNP_EPNP
    ok, rvec, tvec = cv2.solvePnP(world, pixels, K, None, flags=flag)
    if not ok:
        raise InputError("points: OpenCV found no camera pose for these correspondences")
    rvec, tvec = cv2.solvePnPRefineLM(world, pixels, K, None, rvec, tvec)
    R, _ = cv2.Rodrigues(rvec)
    return np.asarray(normalized_P(K @ np.hstack([R, tvec.reshape(3, 1)])))


def calibrate_camera(
    world: np.ndarray,
    pixels: np.ndarray,
    *,
    size: ImageSize,
    intrinsics: Intrinsics | None = None,
) -> Calibration:
    """Compute ``P`` from correspondences (see the module docstring for the two cases).

    Parameters
    ----------
    world : ndarray of shape (n, 3), world points in metres.
    pixels : ndarray of shape (n, 2), their pixels (u, v) in an image of ``size``.
    size : the size of the image the pixels were measured in.
    intrinsics : the camera's intrinsics, if known.

    Raises
    ------
    InputError
        for degenerate input, naming the reason.
    """
    world = np.asarray(world, dtype=float)
    pixels = np.asarray(pixels, dtype=float)
    coplanar = _check_input(world, pixels, 4 if intrinsics is not None else 6)
    if intrinsics is not None:
        if coplanar and len(world) == 4:
            for tri in itertools.combinations(range(4), 3):
                if _flatness(world[list(tri)])[1] < _FLAT:
                    raise InputError(
                        f"points {', '.join(map(str, tri))}: three of four coplanar points lie "
                        "on one line; add points or move them apart"
                    )
        P = _pnp(world, pixels, intrinsics.K, coplanar)
        return Calibration(P, _errors(P, world, pixels), "solvePnP")
    if coplanar:
        raise InputError(
            "points: all points lie on one plane (e.g. the ground); they fix P only together "
            "with the camera's intrinsics (give the field of view or fx, fy, cx, cy), or add at "
            "least two points off that plane"
        )
    if len(world) < 6:
        raise InputError(
            f"points: at least 6 correspondences are needed without intrinsics, got {len(world)}"
        )
    for i in range(len(world)):  # a plane and one point off it leave P's third column free
        if _flatness(np.delete(world, i, axis=0))[2] < _FLAT:
            raise InputError(
                f"points: all but point {i} lie on one plane; without intrinsics at least two "
                "points off that plane are needed (or give the field of view or fx, fy, cx, cy)"
            )
    P0 = dlt(world, pixels)
    e0 = _errors(P0, world, pixels)
    try:
        P1 = _refine(P0, world, pixels, size)
        e1 = _errors(P1, world, pixels)
    except (cv2.error, InputError):
        return Calibration(P0, e0, "DLT")
    if float(np.sqrt(np.mean(e1**2))) < float(np.sqrt(np.mean(e0**2))):
        return Calibration(P1, e1, "DLT + OpenCV refinement")
    return Calibration(P0, e0, "DLT")


def mask_aspect_problem(image: ImageSize, mask: tuple[int, int]) -> str | None:
    """Why ``mask`` cannot be the image downsized (another aspect ratio), or None.

    The rule of the camera agent (``docs/camera.md``): the mask width that the image's aspect
    gives at the mask height within 1 pixel, or 1 % of the width; frames of another aspect are
    refused there, so a ``P`` stretched to such a mask would never be used.
    """
    W, H = image.width, image.height
    w, h = mask
    if same_aspect((W, H), (w, h)):
        return None
    fit = f"{w}x{max(1, round(w * H / W))}"
    return (
        f"expected a mask of the {W}×{H} image's aspect ratio ({W / H:.2f}, e.g. {fit}), "
        f"got {w}x{h} (aspect {w / h:.2f}); the camera agent refuses frames of another aspect"
    )


def rescale_P(P: np.ndarray, image: ImageSize, mask: tuple[int, int]) -> np.ndarray:
    """P for a mask of ``(width, height)`` pixels from P of the measurement image (of the same
    aspect ratio, :func:`mask_aspect_problem`)."""
    sx, sy = mask[0] / image.width, mask[1] / image.height
    return np.asarray(np.diag([sx, sy, 1.0]) @ np.asarray(P, dtype=float))
