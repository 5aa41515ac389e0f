"""Drawing pieces of the simulated RGB video (:mod:`rgbw_service.sim.video`): the people's
outfits, the room seen through the camera, noise fields, the foot shadows' light direction and
the anti-aliased body parts."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.sim.config import SimConfig
from rgbw_service.site.camera import camera_center, normalized_P
from rgbw_service.site.model import Camera, Ground, Site

STREAM = 6  # the seed's child stream of the video (the recording uses children 0–5)
SUPER = 4  # supersampling of the people's edges
SHIFT = 3  # fixed-point bits of cv2's sub-pixel polygon coordinates
_TILE_M = 0.5
_WALL_GAP_M = 1.6  # the room's far walls stand this far beyond the ground area (world + 0.6 m)


@dataclass(frozen=True)
class _Outfit:
    skin: np.ndarray  # BGR, floats 0–255
    hair: np.ndarray
    top: np.ndarray
    bottom: np.ndarray
    sleeves: np.ndarray


def _hsv(h: float, s: float, v: float) -> np.ndarray:
    """BGR floats of an HSV colour (h in [0, 1), s and v in [0, 1])."""
    px = np.array([[[round(h * 180) % 180, round(s * 255), round(v * 255)]]], np.uint8)
    return np.asarray(cv2.cvtColor(px, cv2.COLOR_HSV2BGR)[0, 0], dtype=np.float32)


_SKIN = np.array(
    [[189, 207, 241], [150, 180, 224], [120, 160, 198], [80, 120, 160], [50, 80, 110]],
    np.float32,
)
_HAIR = np.array([[20, 20, 25], [30, 45, 70], [40, 70, 110], [90, 150, 190], [150, 150, 150]])
_TROUSERS = np.array(
    [[110, 70, 40], [80, 50, 30], [30, 30, 30], [70, 70, 70], [110, 150, 170], [40, 60, 50]],
    np.float32,
)


def _draw_outfit(config: SimConfig, person: int) -> _Outfit:
    """The clothes of person ``person`` (the same whenever they appear; keyed by id)."""
    rng = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(STREAM, 1, person)))
    skin = _SKIN[rng.integers(len(_SKIN))] * rng.uniform(0.92, 1.08)
    hair = _HAIR[rng.integers(len(_HAIR))].astype(np.float32)
    top = _hsv(rng.random(), rng.uniform(0.1, 0.85), rng.uniform(0.2, 0.95))
    if rng.random() < 0.5:
        bottom = _TROUSERS[rng.integers(len(_TROUSERS))] * rng.uniform(0.85, 1.15)
    else:
        bottom = _hsv(rng.random(), rng.uniform(0.1, 0.7), rng.uniform(0.15, 0.8))
    sleeves = top if rng.random() < 0.6 else skin
    return _Outfit(
        skin=np.clip(skin, 0, 255).astype(np.float32),
        hair=hair,
        top=top,
        bottom=np.clip(bottom, 0, 255).astype(np.float32),
        sleeves=sleeves,
    )


def scaled_camera(camera: Camera, scale: int) -> Camera:
    """The camera at ``scale`` times its mask resolution: ``P`` becomes ``diag(s, s, 1) · P``."""
    if not isinstance(scale, int) or scale < 1:
        raise InputError(f"scale: expected a positive integer, got {scale!r}")
    if max(camera.width, camera.height) * scale > 4096:
        raise InputError(
            f"scale: {scale} × the mask size {camera.width}×{camera.height} exceeds 4096 pixels"
        )
    S = np.diag([float(scale), float(scale), 1.0])
    return Camera(
        id=camera.id,
        width=camera.width * scale,
        height=camera.height * scale,
        P=(S @ camera.matrix).tolist(),
    )


# -- the room ---------------------------------------------------------------------------------
def _far_walls(ground: Ground, centre: np.ndarray) -> tuple[float, float]:
    """The x and y of the room's two far walls: :data:`_WALL_GAP_M` beyond the ground area on
    the sides away from a camera at ``centre`` (x = y = 9.6 m for the default site)."""
    cx, cy = (ground.x_min + ground.x_max) / 2.0, (ground.y_min + ground.y_max) / 2.0
    wall_x = ground.x_max + _WALL_GAP_M if centre[0] <= cx else ground.x_min - _WALL_GAP_M
    wall_y = ground.y_max + _WALL_GAP_M if centre[1] <= cy else ground.y_min - _WALL_GAP_M
    return wall_x, wall_y


def _room(
    camera: Camera, ground: Ground, rng: np.random.Generator, *, supersample: int = 2
) -> np.ndarray:
    """The empty room as the camera sees it, float32 ndarray of shape (H, W, 3), BGR 0–255.

    Every pixel's ray (``supersample``² rays per pixel, averaged) hits the floor ``z = 0`` or
    one of the two far walls of :func:`_far_walls`, beyond the world's border; the wall
    features and the lamp are placed relative to the ground area, so that every site gets the
    same room around its ground. A ray that hits neither (the sky) stays black.
    """
    ss = supersample
    W, H = camera.width * ss, camera.height * ss
    Pn = normalized_P(np.diag([float(ss), float(ss), 1.0]) @ camera.matrix)
    C = camera_center(Pn)
    Minv = np.linalg.inv(Pn[:, :3])
    u, v = np.arange(W) + 0.5, np.arange(H) + 0.5
    # ray directions, (H, W) each: d = M⁻¹ (u, v, 1)
    d = [Minv[c, 0] * u[None, :] + Minv[c, 1] * v[:, None] + Minv[c, 2] for c in range(3)]
    wall_x, wall_y = _far_walls(ground, C)
    # only walls in front of the camera: the ray must head towards them (t > 0)
    sx, sy = math.copysign(1.0, wall_x - C[0]), math.copysign(1.0, wall_y - C[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(d[2] < -1e-9, -C[2] / d[2], np.inf)
        t_wx = np.where(sx * d[0] > 1e-9, (wall_x - C[0]) / d[0], np.inf)
        t_wy = np.where(sy * d[1] > 1e-9, (wall_y - C[1]) / d[1], np.inf)
    t = np.minimum(np.minimum(t_floor, t_wx), t_wy)
    t = np.where(np.isfinite(t), t, 1e3)
    hit = np.stack([C[c] + t * d[c] for c in range(3)], axis=-1)
    img = np.zeros((H, W, 3), np.float32)

    # floor: 0.5 m vinyl tiles, two tones in a checkerboard, each tile a little different,
    # dark grout lines, brighter under the ceiling lamp at the room's centre
    floor = (t == t_floor) & np.isfinite(t_floor)
    x, y = hit[floor, 0], hit[floor, 1]
    ix = np.floor(x / _TILE_M).astype(np.int64)
    iy = np.floor(y / _TILE_M).astype(np.int64)
    tile_var = rng.normal(1.0, 0.035, (64, 64))
    even = ((ix + iy) % 2 == 0)[:, None]
    base = np.where(even, [150.0, 158.0, 165.0], [128.0, 138.0, 148.0])
    fx, fy = x / _TILE_M - ix, y / _TILE_M - iy
    grout = np.minimum(np.minimum(fx, 1 - fx), np.minimum(fy, 1 - fy)) < 0.02
    lamp_x, lamp_y = (ground.x_min + ground.x_max) / 2.0, (ground.y_min + ground.y_max) / 2.0
    lamp = 0.78 + 0.28 * np.exp(-((x - lamp_x) ** 2 + (y - lamp_y) ** 2) / 40.0)
    gain = tile_var[ix % 64, iy % 64] * lamp * np.where(grout, 0.62, 1.0)
    img[floor] = base * gain[:, None]

    # walls: off-white paint, a dark skirting board, a door, a whiteboard, a poster
    origin = (ground.x_min, ground.y_min)  # the features' positions along the walls
    for wall_t, k, shade in ((t_wx, 1, 0.93), (t_wy, 0, 0.82)):
        m = (t == wall_t) & ~floor
        along, z = hit[m, k] - origin[k], hit[m, 2]
        col = np.array([196.0, 204.0, 212.0]) * shade * (1.0 - 0.05 * z / 3.0)[:, None]
        col[z < 0.1] = [60.0, 62.0, 66.0]
        if k == 1:
            door = (along > 2.2) & (along < 3.2) & (z < 2.1)
            col[door] = [45.0, 80.0, 120.0]
            jamb = door & ((along < 2.27) | (along > 3.13) | (z > 2.03))
            col[jamb] = [35.0, 55.0, 80.0]
            poster = (along > 5.2) & (along < 6.1) & (z > 1.1) & (z < 2.0)
            col[poster] = [60.0, 110.0, 190.0]
            col[poster & (z > 1.55)] = [150.0, 90.0, 40.0]
        else:
            board = (along > 3.0) & (along < 5.6) & (z > 0.9) & (z < 2.0)
            col[board] = [238.0, 240.0, 240.0]
            edge = board & ((along < 3.04) | (along > 5.56) | (z < 0.94) | (z > 1.96))
            col[edge] = [120.0, 120.0, 125.0]
        img[m] = col
    img = np.asarray(
        cv2.resize(img, (camera.width, camera.height), interpolation=cv2.INTER_AREA), np.float32
    )
    # low-frequency stains and fine grain, fixed in time
    h, w = camera.height, camera.width
    stains = rng.normal(1.0, 0.03, (max(h // 24, 2), max(w // 24, 2), 1)).astype(np.float32)
    img *= cv2.resize(stains, (w, h), interpolation=cv2.INTER_CUBIC)[..., None]
    img += rng.normal(0.0, 2.0, img.shape).astype(np.float32)
    # vignetting
    vv, uu = np.mgrid[0:h, 0:w]
    r2 = ((uu - w / 2) ** 2 + (vv - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    img *= (1.0 - 0.22 * r2).astype(np.float32)[..., None]
    return np.asarray(np.clip(img, 0.0, 255.0), dtype=np.float32)


# -- people -----------------------------------------------------------------------------------
def _unit_noise(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Zero-mean, unit-variance noise of ``shape``, float32: the sum of four uniform bytes
    (Irwin–Hall, nearly Gaussian, bounded at ±3.5 σ), twice as fast as ``standard_normal``."""
    n = math.prod(shape)
    b = np.frombuffer(rng.bytes(4 * n), np.uint8).reshape(4, n)
    acc = b[0].astype(np.int16)
    for row in b[1:]:
        acc += row
    # mean 4 · 127.5, variance 4 · (256² − 1) / 12
    out = (acc.astype(np.float32) - np.float32(510.0)) * np.float32(1.0 / math.sqrt(21845.0))
    return np.asarray(out.reshape(shape))


def _shadow_light(config: SimConfig, site: Site, camera: Camera) -> np.ndarray:
    """Unit (2,) ground direction the shadows point to: the recording's degradation draws it
    first from its camera's stream (``ForegroundDegrader``), so the video's shadows fall the
    same way as the recorded masks' shadows."""
    ci = [c.id for c in site.cameras].index(camera.id)
    s_cams = np.random.SeedSequence(config.seed).spawn(6)[5]
    rng = np.random.default_rng(s_cams.spawn(len(site.cameras))[ci])
    a = rng.uniform(-np.pi, np.pi)
    return np.array([math.cos(a), math.sin(a)])


def _coverage(poly: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Share of each pixel a convex polygon covers, float32 ndarray of ``shape`` (h, w).

    ``poly`` (k, 2) in pixel coordinates (pixel (u, v) covers [u, u+1) × [v, v+1)). cv2's
    polygon fill marks every pixel the outline touches (about half a pixel too fat on every
    side, with or without ``LINE_AA``), so the polygon is filled at :data:`SUPER` times the
    resolution and area-averaged: the excess shrinks to 1/(2·SUPER) pixel.
    """
    h, w = shape
    fine = np.zeros((h * SUPER, w * SUPER), np.uint8)
    fixed = np.round((poly * SUPER - 0.5) * (1 << SHIFT)).astype(np.int32)
    cv2.fillConvexPoly(fine, fixed, 1, lineType=cv2.LINE_8, shift=SHIFT)
    return np.asarray(
        cv2.resize(fine.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA), np.float32
    )


def _draw_part(
    img: np.ndarray,
    union: np.ndarray,
    hull: np.ndarray,
    axis: tuple[np.ndarray, np.ndarray],
    colour: np.ndarray,
    light: float,
    v_top: float,
    v_span: float,
    hair: tuple[np.ndarray, float] | None = None,
) -> None:
    """Blend one shaded convex part into ``img`` (H, W, 3) float32 and its coverage into
    ``union`` (H, W) float32 (pixel-wise maximum), in place.

    ``hull`` is the part's projected convex hull, ndarray of shape (k, 2); ``axis`` two image
    points on its long axis. Shading is Lambertian on a cylinder around the axis lit from the
    side at angle ``light`` (radians), plus a little less light towards the feet; ``hair``
    ``(colour, v)`` paints the rows above ``v``.
    """
    H, W = img.shape[:2]
    u0 = max(math.floor(float(hull[:, 0].min())) - 1, 0)
    u1 = min(math.ceil(float(hull[:, 0].max())) + 1, W)
    v0 = max(math.floor(float(hull[:, 1].min())) - 1, 0)
    v1 = min(math.ceil(float(hull[:, 1].max())) + 1, H)
    if u1 <= u0 or v1 <= v0:
        return
    alpha = _coverage(hull - [u0, v0], (v1 - v0, u1 - u0))
    np.maximum(union[v0:v1, u0:u1], alpha, out=union[v0:v1, u0:u1])
    alpha = alpha[..., None]
    uu, vv = np.meshgrid(np.arange(u0, u1) + 0.5, np.arange(v0, v1) + 0.5)
    p0, p1 = axis
    a = p1 - p0
    n = float(np.hypot(a[0], a[1]))
    a = np.array([0.0, 1.0]) if n < 1e-6 else a / n
    # signed distance across the axis, as a share of the part's half-width
    d = a[0] * (vv - p0[1]) - a[1] * (uu - p0[0])
    half = float(np.abs(a[0] * (hull[:, 1] - p0[1]) - a[1] * (hull[:, 0] - p0[0])).max())
    theta = np.arcsin(np.clip(d / max(half, 0.5), -1.0, 1.0))
    shade = 0.55 + 0.5 * np.maximum(np.cos(theta - light), 0.0)
    shade *= 1.0 - 0.15 * np.clip((vv - v_top) / max(v_span, 1.0), 0.0, 1.0)
    patch = colour[None, None, :] * shade[..., None].astype(np.float32)
    if hair is not None:
        hair_col, v_hair = hair
        above = vv < v_hair
        patch[above] = hair_col * shade[above][:, None]
    region = img[v0:v1, u0:u1]
    region += alpha * (patch - region)
