"""The RGB video of a simulated scene, to test the camera agent without a camera.

A room seen from the site's camera — a tiled floor and two painted walls with a door, a
whiteboard and a poster, ray-cast through the camera's ``P`` — with the simulated people drawn
in it as coloured, shaded body shapes: the very 3-D parts (``sim/body.py``) the clean
silhouettes are rasterised from, in the same poses as :func:`rgbw_service.sim.clean_masks`, so
the true silhouette of a video frame is exactly ``clean_masks``' frame at mask resolution.
Each person has their own clothes (top, trousers, sleeves, skin and hair colours). Lighting is
not clean: soft shadows at the feet (in the direction of the recording's shadows), a slow
global brightness drift with frame-to-frame flicker, vignetting, lens blur, sensor noise (read
noise plus shot noise that grows with the brightness) and, in a file, MJPG compression.

The output resolution is ``scale`` times the mask size (default 4: 640 × 480 for the default
site's 160 × 120 masks) and the camera matrix at that resolution is ``diag(s, s, 1) · P``, so
mask pixel (u, v) covers output pixels [s·u, s·u + s) × [s·v, s·v + s).

**Timing.** Video frame ``i`` shows recording frame ``k = i − lead_in`` at capture time
``EPOCH_MS + round(k · 1000 / fps)``; the ``lead_in`` first frames (k < 0, before the
recording's first frame) show the empty room, for a background model's learning period. A
camera agent with ``learning_frames = lead_in`` therefore publishes its j-th mask for recording
frame j.

Every random draw comes from the seed's stream 6 (``SeedSequence(seed, spawn_key=(6, …))``),
which the recording's six streams (0–5) never use: rendering a video changes nothing in the
recording, and the same config gives the same frames (and, in an ``.avi`` file, the same file
bytes; FFmpeg's ``.mkv`` muxer writes random UIDs into the header).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from rgbw_service.errors import InputError
from rgbw_service.sim.body import (
    N_PARTS,
    N_RING_POINTS,
    N_RINGS,
    BodyShape,
    body_points,
    render_points,
)
from rgbw_service.sim.config import EPOCH_MS, SimConfig
from rgbw_service.sim.crowd import CrowdState
from rgbw_service.sim.scene import ProgressLike, _Scene, resolve_site
from rgbw_service.sim.video_draw import (
    SHIFT,
    STREAM,
    _draw_outfit,
    _draw_part,
    _Outfit,
    _room,
    _shadow_light,
    _unit_noise,
    scaled_camera,
)
from rgbw_service.site.camera import project
from rgbw_service.site.model import Camera, Site

_MIN_DEPTH = 0.2  # as body.render_points: a person this close to the lens is not drawn


class VideoParams(BaseModel):
    """How the video looks: lighting, sensor and compression.

    Parameters
    ----------
    read_noise : sensor read noise, standard deviation in grey levels (0–255)
    shot_noise : shot-noise gain: the noise variance grows by this much per grey level, so a
        pixel of brightness I has noise sd ``sqrt(read_noise² + shot_noise · I)``
    drift : amplitude of the slow global brightness drift (share of the brightness)
    drift_period_s : period of the drift's sinusoidal part, seconds
    wander : standard deviation of its random part (an AR(1) process with a 2 s time constant)
    flicker : standard deviation of the independent frame-to-frame gain jitter
    shadow : darkening at the centre of a person's shadow, share of the floor's brightness
    blur_px : lens blur, Gaussian sigma in output pixels
    jpeg_quality : MJPG quality of the written file, 1–100
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    read_noise: float = Field(2.0, ge=0.0, le=30.0)
    shot_noise: float = Field(0.06, ge=0.0, le=2.0)
    drift: float = Field(0.04, ge=0.0, le=0.3)
    drift_period_s: float = Field(11.0, gt=0.0, le=3600.0)
    wander: float = Field(0.01, ge=0.0, le=0.2)
    flicker: float = Field(0.006, ge=0.0, le=0.1)
    shadow: float = Field(0.35, ge=0.0, le=0.9)
    blur_px: float = Field(0.7, ge=0.0, le=5.0)
    jpeg_quality: int = Field(90, ge=1, le=100)


@dataclass(frozen=True)
class VideoFrame:
    """One rendered frame.

    Attributes
    ----------
    index : the video frame's index (0 is the first lead-in frame, if any)
    frame : the recording frame shown (``index − lead_in``); negative in the lead-in
    t : capture time, UNIX ms: ``EPOCH_MS + round(frame · 1000 / fps)``
    image : ndarray of shape (scale · H, scale · W, 3), uint8, BGR (OpenCV's order)
    silhouette : ndarray of shape (H, W), bool: the true silhouettes at mask resolution,
        ``clean_masks``' frame (all False in the lead-in)
    coverage : ndarray of shape (H, W), float32 in [0, 1]: the share of each mask pixel the
        drawn bodies cover. ``clean_masks`` marks every pixel a body's outline touches, so
        ``silhouette`` is about half a pixel fatter on every side than ``coverage >= 0.5``
        (``docs/simulator.md``, "RGB video")
    """

    index: int
    frame: int
    t: int
    image: np.ndarray
    silhouette: np.ndarray
    coverage: np.ndarray


class _Renderer:
    """Draws frames of one camera: the room, then shadows, people, light and noise."""

    def __init__(
        self, config: SimConfig, site: Site, camera: Camera, scale: int, params: VideoParams
    ) -> None:
        self.config = config
        self.camera = camera
        self.hi = scaled_camera(camera, scale)
        self.scale = scale
        self.p = params
        root = np.random.SeedSequence(config.seed, spawn_key=(STREAM,))
        s_room, _, s_frames, s_light = root.spawn(4)
        self.room = _room(self.hi, site.ground, np.random.default_rng(s_room))
        self.rng = np.random.default_rng(s_frames)
        light_rng = np.random.default_rng(s_light)
        self.side_light = float(light_rng.uniform(-0.8, 0.8))
        self.drift_phase = float(light_rng.uniform(0.0, 2.0 * np.pi))
        self.shadow_dir = _shadow_light(config, site, camera)
        self.shadow_len = config.foreground.shadow_length
        self._wander = 0.0
        self._outfits: dict[int, _Outfit] = {}

    def _outfit(self, person: int) -> _Outfit:
        if person not in self._outfits:
            self._outfits[person] = _draw_outfit(self.config, person)
        return self._outfits[person]

    def _gain(self, frame: int) -> float:
        """Global brightness of the next frame (call once per frame, in order)."""
        p = self.p
        dt = 1.0 / self.config.fps
        rho = math.exp(-dt / 2.0)
        self._wander = rho * self._wander + math.sqrt(1 - rho * rho) * p.wander * float(
            self.rng.standard_normal()
        )
        t = frame * dt
        slow = p.drift * math.sin(2.0 * math.pi * t / p.drift_period_s + self.drift_phase)
        return 1.0 + slow + self._wander + p.flicker * float(self.rng.standard_normal())

    def _shadows(self, img: np.ndarray, state: CrowdState, shapes: list[BodyShape]) -> None:
        """Darken the floor around and behind each person's feet, softly, in place.

        The shadows are drawn and blurred at mask resolution (they are soft) and scaled up.
        """
        if self.p.shadow <= 0.0 or len(shapes) == 0:
            return
        cam = self.camera
        layer = np.zeros((cam.height, cam.width), np.uint8)
        ang = np.linspace(0.0, 2.0 * np.pi, 20, endpoint=False)
        c, s = np.cos(ang), np.sin(ang)
        d = self.shadow_dir
        nrm = np.array([-d[1], d[0]])
        lim = 4.0 * max(cam.width, cam.height)
        for xy, r, shape in zip(state.xy, state.radius, shapes, strict=True):
            L = self.shadow_len * shape.height
            centre = xy + (L / 2.0) * d
            a, b = L / 2.0 + float(r) * 0.6, float(r) + 0.05
            ground = centre[None, :] + (a * c)[:, None] * d[None, :] + (b * s)[:, None] * nrm
            uv, depth = project(cam.matrix, np.column_stack([ground, np.zeros(len(ground))]))
            if np.any(depth <= _MIN_DEPTH):
                continue
            q = np.clip(uv, -lim, lim).astype(np.float32)
            fixed = np.round((cv2.convexHull(q) - 0.5) * (1 << SHIFT)).astype(np.int32)
            cv2.fillConvexPoly(layer, fixed, 255, lineType=cv2.LINE_AA, shift=SHIFT)
        soft = cv2.GaussianBlur(layer.astype(np.float32) / 255.0, (0, 0), 1.5)
        big = cv2.resize(soft, (self.hi.width, self.hi.height), interpolation=cv2.INTER_LINEAR)
        img *= (1.0 - self.p.shadow * big)[..., None]

    def _people(
        self, img: np.ndarray, union: np.ndarray, state: CrowdState, points: np.ndarray
    ) -> None:
        """Draw everyone far to near, each part far to near, in place (``union``: the
        coverage of everyone's parts, (H, W) float32)."""
        cam = self.hi
        n = points.shape[0]
        uv, depth = project(cam.matrix, points.reshape(-1, 3))
        uv = uv.reshape(n, N_PARTS, -1, 2)
        depth = depth.reshape(n, N_PARTS, -1)
        rings = points.reshape(n, N_PARTS, N_RINGS, N_RING_POINTS, 3).mean(axis=3)
        ruv, _ = project(cam.matrix, rings.reshape(-1, 3))
        ruv = ruv.reshape(n, N_PARTS, N_RINGS, 2)
        _, feet_depth = project(cam.matrix, np.column_stack([state.xy, np.zeros(n)]))
        lim = 4.0 * max(cam.width, cam.height)
        for i in np.argsort(-feet_depth, kind="stable"):
            if not np.all(depth[i] > _MIN_DEPTH):
                continue
            q_all = uv[i].reshape(-1, 2)
            if (
                q_all[:, 0].max() < 0
                or q_all[:, 0].min() >= cam.width
                or q_all[:, 1].max() < 0
                or q_all[:, 1].min() >= cam.height
            ):
                continue
            look = self._outfit(int(state.ids[i]))
            colours = [look.skin, look.top, look.bottom, look.bottom, look.sleeves, look.sleeves]
            v_top = float(q_all[:, 1].min())
            v_span = float(q_all[:, 1].max()) - v_top
            # the hair line: a bit above the head's centre ring
            head = ruv[i, 0]
            v_hair = float(head[1, 1] + 0.2 * (head[2, 1] - head[1, 1]))
            for j in np.argsort(-depth[i].mean(axis=1), kind="stable"):
                q = np.clip(uv[i, j], -lim, lim).astype(np.float32)
                hull = cv2.convexHull(q).reshape(-1, 2).astype(np.float64)
                axis = (ruv[i, j, 0], ruv[i, j, 2])
                hair = (look.hair, v_hair) if j == 0 else None
                _draw_part(img, union, hull, axis, colours[j], self.side_light, v_top, v_span, hair)

    def render(
        self, index: int, frame: int, pose: tuple[CrowdState, list[BodyShape]] | None
    ) -> VideoFrame:
        """Frame ``index`` of the video, showing recording frame ``frame`` (``pose`` None: the
        empty room)."""
        p = self.p
        img = self.room.copy()
        h, w = self.camera.height, self.camera.width
        silhouette = np.zeros((h, w), bool)
        coverage = np.zeros((h, w), np.float32)
        if pose is not None and len(pose[1]):
            state, shapes = pose
            pts = body_points(shapes, state.xy, state.heading, state.phase, state.speed)
            silhouette = render_points(self.camera, pts)
            self._shadows(img, state, shapes)
            union = np.zeros((self.hi.height, self.hi.width), np.float32)
            self._people(img, union, state, pts)
            coverage = np.asarray(
                cv2.resize(union, (w, h), interpolation=cv2.INTER_AREA), np.float32
            )
        if p.blur_px > 0.0:
            img = cv2.GaussianBlur(img, (0, 0), p.blur_px)
        img *= np.float32(self._gain(index))
        # noise sd √(read² + shot · I); rounding and saturation as an 8-bit sensor does
        sd = cv2.sqrt(cv2.max(img, 0.0) * p.shot_noise + p.read_noise**2)
        img += _unit_noise(self.rng, img.shape) * sd
        out = cv2.convertScaleAbs(cv2.max(img, 0.0))  # rounds and saturates to 0–255
        return VideoFrame(
            index=index,
            frame=frame,
            t=self.config.frame_time(frame),
            image=out,
            silhouette=silhouette,
            coverage=np.asarray(coverage, np.float32),
        )


def poses(
    config: SimConfig, site: Site | None = None
) -> Iterator[tuple[CrowdState, list[BodyShape]]]:
    """Everyone's state and build at each recording frame, as :func:`clean_masks` sees them.

    Yields ``config.n_frames`` pairs ``(state, shapes)``, ``shapes[i]`` the build of
    ``state.ids[i]``; ``render_silhouettes(camera, shapes, state.xy, state.heading,
    state.phase, state.speed)`` is exactly ``clean_masks``' frame (tested).
    """
    s = resolve_site(config, site)
    scene = _Scene(config, s, radio=False, degrade=False)
    state = scene.crowd.state()
    scene.register(state, float(EPOCH_MS))
    dt = 1.0 / config.fps
    for k in range(config.n_frames):
        yield state, [scene.bodies[int(i)] for i in state.ids]
        if k + 1 < config.n_frames:
            scene.crowd.step(dt)
            new = scene.crowd.state()
            scene.register(new, float(config.frame_time(k)))
            state = new


def video_frames(
    config: SimConfig,
    site: Site | None = None,
    *,
    camera: str | None = None,
    scale: int = 4,
    lead_in: int = 0,
    params: VideoParams | None = None,
) -> Iterator[VideoFrame]:
    """The frames of the scene's RGB video, in memory.

    Parameters
    ----------
    config : the simulation (the same config as the recording's)
    site : the site; the default site with ``config.antennas`` antennas when None
    camera : the camera's id (default: the site's first)
    scale : output resolution / mask resolution, a positive integer
    lead_in : empty-room frames before the recording's first frame (a background model's
        learning period)
    params : lighting, noise and compression (default :class:`VideoParams`)

    Yields
    ------
    VideoFrame
        ``lead_in + config.n_frames`` frames; images of shape (scale · H, scale · W, 3).
    """
    if lead_in < 0:
        raise InputError(f"lead_in: expected a number of frames ≥ 0, got {lead_in}")
    s = resolve_site(config, site)
    cam = s.camera(camera)
    renderer = _Renderer(config, s, cam, scale, params or VideoParams())
    for i in range(lead_in):
        yield renderer.render(i, i - lead_in, None)
    for k, pose in enumerate(poses(config, s)):
        yield renderer.render(lead_in + k, k, pose)


def write_video(
    frames: Iterable[VideoFrame],
    path: str | Path,
    *,
    fps: float,
    jpeg_quality: int = 90,
    progress: ProgressLike | None = None,
) -> Path:
    """Write frames to an MJPG video file (use ``.avi``) and return its path.

    Parameters
    ----------
    frames : the frames, all of the same size (e.g. from :func:`video_frames`)
    path : the file; its directory is created
    fps : the file's frame rate
    jpeg_quality : MJPG quality, 1–100
    progress : ``progress.update(1)`` is called once per frame written
    """
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer: cv2.VideoWriter | None = None
    try:
        for frame in frames:
            if writer is None:
                h, w = frame.image.shape[:2]
                fourcc = cv2.VideoWriter.fourcc(*"MJPG")
                writer = cv2.VideoWriter(str(out), fourcc, float(fps), (w, h))
                if not writer.isOpened():
                    raise InputError(
                        f"path: OpenCV cannot write an MJPG video to {str(out)!r} (use .avi)"
                    )
                writer.set(cv2.VIDEOWRITER_PROP_QUALITY, float(jpeg_quality))
            writer.write(frame.image)
            if progress is not None:
                progress.update(1)
    finally:
        if writer is not None:
            writer.release()
    if writer is None:
        raise InputError("frames: expected at least one frame to write")
    return out


def render_video(
    config: SimConfig,
    path: str | Path,
    *,
    site: Site | None = None,
    camera: str | None = None,
    scale: int = 4,
    lead_in: int = 0,
    params: VideoParams | None = None,
    progress: ProgressLike | None = None,
) -> Path:
    """Write the scene's RGB video to ``path`` (MJPG; use ``.avi``) and return the path.

    Arguments as in :func:`video_frames`; the file has ``lead_in + config.n_frames`` frames of
    (scale · H, scale · W) pixels at ``config.fps``. ``progress.update(1)`` is called once per
    frame written. Same config and arguments → the same frames, and the same bytes in an
    ``.avi`` file (an ``.mkv`` file's header holds random UIDs).
    """
    p = params or VideoParams()
    frames = video_frames(config, site, camera=camera, scale=scale, lead_in=lead_in, params=p)
    return write_video(frames, path, fps=config.fps, jpeg_quality=p.jpeg_quality, progress=progress)
