"""Orchestration: a scene's crowd, bodies, cameras and radio, as time-ordered messages.

:func:`generate` yields, in non-decreasing capture time, the foreground frames of every
camera, the RSS samples of every phone and one truth row per person inside the ground area
per frame; :func:`simulate` writes the same content as an ``rgbw.recording/1`` directory (plus
an optional ``meta.json``). Every random draw comes from one of several independent streams
spawned from the seed (crowd, bodies, phones, device ids, radio, one per camera), so that the
crowd and the clean silhouettes do not depend on the radio or on the degradation.
"""

from __future__ import annotations

import heapq
import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Protocol

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.recording.reader import TruthRow
from rgbw_service.recording.writer import RecordingWriter
from rgbw_service.sim.body import BodyShape, draw_body, render_silhouettes
from rgbw_service.sim.config import EPOCH_MS, SimConfig
from rgbw_service.sim.crowd import Crowd, CrowdState
from rgbw_service.sim.foreground import ForegroundDegrader
from rgbw_service.sim.ids import DeviceIds
from rgbw_service.sim.outsiders import Outsiders
from rgbw_service.sim.radio import Bodies, RadioChannel
from rgbw_service.site.default import default_site
from rgbw_service.site.grid import GroundGrid
from rgbw_service.site.model import Site
from rgbw_service.wire.codec import FgFrame, RssSample

META = "meta.json"
META_SCHEMA = "rgbw.sim/2"
SIMULATOR_VERSION = 2
"""The generator's version, written to ``meta.json``: the same config gives the same recording
within a version, not across versions (``docs/simulator.md``, "Versions")."""

SimItem = FgFrame | RssSample | TruthRow
"""What :func:`generate` yields."""


class ProgressLike(Protocol):
    def update(self, n: int = 1) -> None: ...


def resolve_site(config: SimConfig, site: Site | None) -> Site:
    """The site to simulate: ``site``, or the default site with ``config.antennas`` antennas."""
    if site is None:
        return default_site(antennas=config.antennas)
    if len(site.antennas) != config.antennas:
        raise InputError(
            f"antennas: expected the site to list config.antennas = {config.antennas} "
            f"antennas, got {len(site.antennas)} in site {site.site!r} "
            "(set SimConfig(antennas=...) to match the site)"
        )
    return site


class _Scene:
    """One run of the simulator: everything that has state."""

    def __init__(self, config: SimConfig, site: Site, *, radio: bool, degrade: bool) -> None:
        self.config = config
        self.site = site
        ss = np.random.SeedSequence(config.seed)
        s_crowd, s_body, s_phone, s_ids, s_radio, s_cams = ss.spawn(6)
        self.crowd = Crowd(
            site.ground,
            config.crowd,
            config.people,
            np.random.default_rng(s_crowd),
            calibration=config.calibration,
        )
        self._body_rng = np.random.default_rng(s_body)
        self._phone_rng = np.random.default_rng(s_phone)
        self._ids = DeviceIds(np.random.default_rng(s_ids))
        self.radio = (
            RadioChannel(site, config.radio, np.random.default_rng(s_radio)) if radio else None
        )
        self.degraders = (
            [
                ForegroundDegrader(cam, config.foreground, config.fps, np.random.default_rng(s))
                for cam, s in zip(site.cameras, s_cams.spawn(len(site.cameras)), strict=True)
            ]
            if degrade
            else None
        )
        self.grid = GroundGrid(site.ground)
        self.outsiders = (
            Outsiders(site, self.radio, config.outside, config.outsiders, config.seed, EPOCH_MS)
            if self.radio is not None and config.outsiders > 0
            else None
        )
        self.bodies: dict[int, BodyShape] = {}
        self.devices: dict[int, str | None] = {}
        self._initial = True

    def register(self, state: CrowdState, now_ms: float) -> None:
        """Give newcomers a body and, for a share ``w_fraction`` of them, a phone."""
        new = [int(i) for i in state.ids if int(i) not in self.bodies]
        if not new:
            return
        radius = {int(i): float(r) for i, r in zip(state.ids, state.radius, strict=True)}
        cfg = self.config
        if self.config.calibration:
            carries = [True] * len(new)
        elif self._initial:
            # exactly round(F · N) of the people present at the start carry a phone
            n_w = round(cfg.w_fraction * len(new))
            chosen = set(self._phone_rng.permutation(len(new))[:n_w].tolist())
            carries = [k in chosen for k in range(len(new))]
        else:
            carries = [bool(self._phone_rng.random() < cfg.w_fraction) for _ in new]
        self._initial = False
        for pid, phone in zip(new, carries, strict=True):
            self.bodies[pid] = draw_body(self._body_rng, radius[pid])
            device = self._ids.new() if phone else None
            self.devices[pid] = device
            if device is not None and self.radio is not None:
                self.radio.add_phone(device, pid, now_ms)

    def blockers(self, state: CrowdState) -> Bodies:
        return Bodies(
            ids=state.ids,
            xy=state.xy,
            heading=state.heading,
            radius=state.radius,
            height=np.array([self.bodies[int(i)].height for i in state.ids], dtype=float),
        )

    def clean(self, state: CrowdState, camera_index: int) -> np.ndarray:
        shapes = [self.bodies[int(i)] for i in state.ids]
        return render_silhouettes(
            self.site.cameras[camera_index],
            shapes,
            state.xy,
            state.heading,
            state.phase,
            state.speed,
        )


def _run(
    config: SimConfig,
    site: Site,
    *,
    radio: bool = True,
    degrade: bool = True,
    truth: bool = True,
    on_frame: Callable[[], None] | None = None,
) -> Iterator[SimItem]:
    scene = _Scene(config, site, radio=radio, degrade=degrade)
    crowd = scene.crowd
    dt = 1.0 / config.fps
    state = crowd.state()
    scene.register(state, float(EPOCH_MS))
    for k in range(config.n_frames):
        t = config.frame_time(k)
        for ci, cam in enumerate(site.cameras):
            mask = scene.clean(state, ci)
            if scene.degraders is not None:
                heights = np.array([scene.bodies[int(i)].height for i in state.ids])
                mask = scene.degraders[ci].degrade(mask, state.xy, heights)
            yield FgFrame(t=t, camera=cam.id, mask=mask)
        if truth:
            inside = scene.grid.contains(state.xy)
            for pid, (x, y), ok in zip(state.ids, state.xy, inside, strict=True):
                if ok:
                    yield TruthRow(t, int(pid), float(x), float(y), scene.devices[int(pid)])
        t_next = config.frame_time(k + 1) if k + 1 < config.n_frames else config.end_time
        if scene.radio is not None or k + 1 < config.n_frames:
            crowd.step(dt)
            new = crowd.state()
            scene.register(new, float(t))
            if scene.radio is not None:
                before, after = scene.blockers(state), scene.blockers(new)
                heard = scene.radio.samples(t, t_next, before, after)
                out = scene.outsiders
                if out is not None:  # their own stream: the crowd's phones are unchanged
                    ob = out.bodies(before)
                    out.step(dt)
                    extra = out.samples(t, t_next, ob, out.bodies(after))
                    heard = list(heapq.merge(heard, extra, key=lambda s: s.t))
                yield from heard
            state = new
        if on_frame is not None:
            on_frame()


def generate(config: SimConfig, site: Site | None = None) -> Iterator[SimItem]:
    """The simulated recording in memory, in non-decreasing capture time.

    Parameters
    ----------
    config : the simulation
    site : the site; the default site with ``config.antennas`` antennas when None

    Yields
    ------
    FgFrame | RssSample | TruthRow
        for each frame: one degraded foreground frame per camera, then one truth row per
        person inside the ground area (``device`` None for people without a phone), then
        the RSS samples until the next frame.
    """
    yield from _run(config, resolve_site(config, site))


def clean_masks(config: SimConfig, site: Site | None = None) -> Iterator[FgFrame]:
    """The clean (undegraded) silhouette masks of the frames :func:`generate` yields.

    Same config and site → the same people in the same poses as in :func:`generate`, with no
    shadows, holes, speckle or false blobs: the reference a camera agent's masks are compared
    against.
    """
    for item in _run(config, resolve_site(config, site), radio=False, degrade=False, truth=False):
        if isinstance(item, FgFrame):
            yield item


META_FIELDS = (
    "preset",
    "people",
    "w_fraction",
    "antennas",
    "seconds",
    "fps",
    "seed",
    "calibration",
    "outsiders",
)
"""The settings written to ``meta.json``: what a user chose, never the channel's or the
crowd's hidden parameters (a method reading meta.json must learn nothing the real world hides)."""


def meta_json(config: SimConfig) -> str:
    """The text of ``meta.json``: ``{"schema": "rgbw.sim/2", "simulator": 2, "epoch_ms": …,
    "config": {…}}`` with the user-facing settings only (:data:`META_FIELDS`)."""
    dumped = config.model_dump(mode="json")
    data = {
        "schema": META_SCHEMA,
        "simulator": SIMULATOR_VERSION,
        "epoch_ms": EPOCH_MS,
        "config": {k: dumped[k] for k in META_FIELDS},
    }
    return json.dumps(data, indent=2) + "\n"


def simulate(
    config: SimConfig,
    out_dir: str | Path,
    *,
    site: Site | None = None,
    progress: ProgressLike | None = None,
) -> Path:
    """Write a simulated recording (``rgbw.recording/1``) to ``out_dir`` and return its path.

    ``progress.update(1)`` is called once per frame (``config.n_frames`` in all).
    """
    s = resolve_site(config, site)
    out = Path(out_dir)
    with RecordingWriter(out, s) as writer:
        (out / META).write_text(meta_json(config), encoding="utf-8")
        on_frame = progress.update if progress is not None else None
        for item in _run(config, s, on_frame=on_frame):
            if isinstance(item, TruthRow):
                writer.write_truth(item.t, item.person, item.x, item.y, item.device)
            else:
                writer.write(item)
    return out
