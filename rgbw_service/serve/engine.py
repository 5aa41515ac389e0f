"""Engines: what the compute thread runs on each synchronised frame.

- :class:`LocalizerEngine` — localization only: people without tracks or devices.
- :class:`TrackingEngine` — localizer → tracker → device identity (the product): people with
  track ids and device ids, and each heard device's W-only position (:meth:`radio_positions`).
"""

from __future__ import annotations

import inspect
import logging
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from rgbw_service.methods.base import Localizer
from rgbw_service.radio.position_radius import radius_m
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire.codec import PersonOut, RadioOut

if TYPE_CHECKING:
    from rgbw_service.radio.pipeline import WPipeline
    from rgbw_service.track.identity.params import TemporalParams
    from rgbw_service.track.pipeline import TrackerConfig

log = logging.getLogger(__name__)


class LocalizerEngine:
    """People straight from a localizer's detections.

    Parameters
    ----------
    localizer : any registered localization method
    error_m : the error radius reported for every detection, metres: a fixed value, not a
        measured one (the default 1.0 is the evaluation's true-positive distance; the tracked
        output's radius is calibrated, ``docs/tracking.md``, "Error radius")
    confidence : the confidence reported for every detection
    """

    def __init__(self, localizer: Localizer, *, error_m: float = 1.0, confidence: float = 0.5):
        self.localizer = localizer
        self.error_m = error_m
        self.confidence = confidence

    def process(self, frame: FrameBundle) -> list[PersonOut]:
        det = np.asarray(self.localizer.localize(frame), dtype=float).reshape(-1, 2)
        return [
            PersonOut(x=float(x), y=float(y), confidence=self.confidence, error_m=self.error_m)
            for x, y in det
        ]


class EngineLocalizer:
    """An engine seen as a :class:`~rgbw_service.methods.base.Localizer`: the positions of the
    people it would publish, so ``rgbw eval --tracked`` scores exactly what rgbw-serve sends."""

    def __init__(self, engine: LocalizerEngine | TrackingEngine) -> None:
        self.engine = engine

    def localize(self, frame: FrameBundle) -> np.ndarray:
        people = self.engine.process(frame)
        return np.array([[p.x, p.y] for p in people], dtype=float).reshape(-1, 2)


class SharedW:
    """A W source that computes each frame's W once, whoever asks first (the localizer or the
    identity pipeline): both then see the same rings, and the noise detector's temporal state
    advances once per frame."""

    def __init__(self, w: Any) -> None:
        self.w = w
        self._t: int | None = None
        self._last: Any = None

    def process(self, frame: FrameBundle) -> Any:
        if self._t != frame.t:
            self._last = self.w.process(frame)
            self._t = frame.t
        return self._last

    @property
    def last(self) -> Any:
        """The last frame's W (None before the first frame)."""
        return self._last


class TrackingEngine:
    """Localizer → tracker → device identity: people with track ids and devices.

    Parameters
    ----------
    site : the site
    localizer : the localization method (detections per frame)
    w : the W source of the identity pipeline (a :class:`SharedW` around a ``WPipeline``)
    method : the identity method, ``"temporal"`` (ours, default), ``"hungarian"`` or
        ``"greedy"``
    tracking : the tracker's parameters (default ``LOCALIZER_TRACKING``, those for a real
        localizer's detections; ``rgbw-serve --isolated-first`` changes one)
    params : the ``temporal`` parameters (default ``LOCALIZER_IDENTITY``; ``build_engine``
        passes ``identity_for(method)``, which gives rgbw-complete its own confidence map)
    """

    def __init__(
        self,
        site: Site,
        localizer: Localizer,
        w: SharedW,
        *,
        method: str = "temporal",
        tracking: TrackerConfig | None = None,
        params: TemporalParams | None = None,
    ) -> None:
        from rgbw_service.track.pipeline import (
            LOCALIZER_IDENTITY,
            LOCALIZER_TRACKING,
            IdentityPipeline,
        )

        self.localizer = localizer
        self.w = w
        self.method = method
        self.tracking = LOCALIZER_TRACKING if tracking is None else tracking
        self.params = LOCALIZER_IDENTITY if params is None else params

        def pipeline() -> IdentityPipeline:
            # live detections come from a real localizer: its tracker and identity parameters
            # (docs/tracking.md), as `rgbw eval --task identity` uses for a localizer
            return IdentityPipeline(
                site,
                w,
                methods=(method,),  # type: ignore[arg-type]
                tracker=self.tracking.build(),
                params=self.params,
            )

        self._new_pipeline = pipeline
        self.pipeline = pipeline()
        self._pending: tuple[Localizer, Any] | None = None
        self._lock = threading.Lock()
        self._t: int | None = None
        self.swaps = 0
        self.restarts = 0
        self._radio: list[RadioOut] = []

    def radio_positions(self) -> list[RadioOut]:
        """The W-only positions of the devices with a new RSS sample at the last frame
        :meth:`process` ran (one per sample; none for a device with fewer than two rings)."""
        return self._radio

    def offer(self, localizer: Localizer, w_pipeline: Any) -> None:
        """Hand over a localizer and a W pipeline built on a new radio model (from another
        thread); they replace the current ones before the next frame, together."""
        with self._lock:
            self._pending = (localizer, w_pipeline)

    def _install(self) -> None:
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is not None:
            self.localizer, self.w.w = pending
            self.swaps += 1

    def process(self, frame: FrameBundle) -> list[PersonOut]:
        """The people of a frame. Frames come in time order; a frame before the previous one
        (the fuser passes one on when the camera's clock was stepped back) starts the tracks
        and identities again, as a restart of the daemon would, except that track ids go on
        from the old ones (an LBS backend never sees one reused)."""
        self._install()
        if self._t is not None and frame.t < self._t:
            log.warning(
                "frame t=%d is before the previous frame's t=%d (the camera's clock was "
                "stepped back): tracks and identities start again",
                frame.t,
                self._t,
            )
            old = self.pipeline
            self.pipeline = self._new_pipeline()
            self.pipeline.tracker.continue_ids(old.tracker)
            self.restarts += 1
        self._t = frame.t
        self._radio = []
        det = np.asarray(self.localizer.localize(frame), dtype=float).reshape(-1, 2)
        res = self.pipeline.step(frame, det)
        self._radio = _radio_of(self.w.last, res.fresh, radius_m(getattr(self.w.w, "model", None)))
        return [
            PersonOut(
                x=r.x,
                y=r.y,
                track=r.track,
                device=r.device,
                confidence=r.confidence,
                error_m=r.error_m,
                device_confidence=r.device_confidence if r.device is not None else None,
                more_devices=tuple(zip(r.devices[1:], r.device_confidences[1:], strict=True)),
            )
            for r in res.records[self.method]
        ]


def _radio_of(fw: Any, fresh: Sequence[str], radius: float) -> list[RadioOut]:
    """Each fresh device's W-only position: the centre of mass of its rings' intersection,
    with the radio model's W-only position radius (``radio.position_radius``)."""
    new = set(fresh)
    return [
        RadioOut(o.device, float(o.position[0]), float(o.position[1]), radius, len(o.rings))
        for o in (fw.devices if fw is not None else ())
        if o.device in new and o.position is not None
    ]


_W_SETTINGS = (
    "correction",
    "noise_detection",
    "temporal",
    "window_ms",
    "aggregate",
    "levels",
    "fallback",
    "threshold",
)
"""The keyword settings of ``WPipeline``, kept under the same names as attributes."""


def _own_full_w(localizer: Localizer) -> WPipeline | None:
    """The full ring pipeline a sparse RGB-W localizer (``cascade``, ``rgbw-asp``, ...: a
    :class:`~rgbw_service.localize.localizer.SparseLocalizer`) runs itself, when it is the
    identity pipeline's, ``WPipeline(site, model)`` with the default settings; else None."""
    from rgbw_service.localize.localizer import SparseLocalizer
    from rgbw_service.radio.pipeline import WPipeline

    if not isinstance(localizer, SparseLocalizer):
        return None
    own = localizer.pipeline
    if type(own) is not WPipeline:
        return None
    sig = inspect.signature(WPipeline.__init__).parameters
    if any(getattr(own, name) != sig[name].default for name in _W_SETTINGS):
        return None
    return own


def _sharing_w(localizer: Localizer, w: SharedW) -> Localizer:
    """``localizer`` reading its W from ``w`` when it can, else ``localizer`` itself:

    - a W-only localizer of the full ring pipeline (``ring-only``: ``shares_w()`` and
      ``with_w_source(w)``) is rebuilt on ``w``;
    - a sparse RGB-W localizer whose own pipeline is the full ring pipeline
      (:func:`_own_full_w`) reads ``w`` instead; ``w`` then wraps that very pipeline (or the
      one offered with it on a model swap), so each frame's W is computed once, not twice,
      with the same bits (tested).
    """
    shares = getattr(localizer, "shares_w", None)
    if callable(shares) and shares():
        shared: Localizer = localizer.with_w_source(w)  # type: ignore[attr-defined]
        return shared
    if _own_full_w(localizer) is not None:
        localizer.pipeline = cast("WPipeline", w)  # type: ignore[attr-defined]
    return localizer


def build_engine(
    site: Site,
    *,
    method: str,
    model: Path | None,
    identity: str | None = "temporal",
    tracking: TrackerConfig | None = None,
) -> LocalizerEngine | TrackingEngine:
    """The engine ``rgbw-serve`` runs: the localization ``method`` and, when a radio model is
    given and ``identity`` is not None, tracking and device identity on top.

    The localizer (``ring-only``, or a sparse RGB-W method such as ``cascade``) and the identity
    pipeline read one :class:`SharedW` when they run the same ring pipeline: each frame's W is
    then computed once."""
    from rgbw_service.methods import registry
    from rgbw_service.radio.model import load_model
    from rgbw_service.radio.pipeline import WPipeline
    from rgbw_service.track.detectors import identity_for

    localizer = registry.build(method, site, model)
    if identity is None or model is None:
        return LocalizerEngine(localizer)
    own = _own_full_w(localizer)  # a sparse localizer's own pipeline: no second one to build
    shared = SharedW(own if own is not None else WPipeline(site, load_model(model, site)))
    return TrackingEngine(
        site,
        _sharing_w(localizer, shared),
        shared,
        method=identity,
        tracking=tracking,
        params=identity_for(method),
    )


def model_swapper(
    site: Site, engine: TrackingEngine, *, method: str, directory: Path
) -> Callable[[Any], None]:
    """The ``on_model`` of :class:`~rgbw_service.serve.selfcal.SelfCalibration`: save the
    refitted model (``directory/selfcal-N.rgbw``, so it survives a restart), build the
    localizer and W pipeline on it (in the refit thread), and offer them to the engine.

    A localizer that shares the engine's W reads the engine's :class:`SharedW`, whose pipeline
    the engine replaces by the new one when it installs the pair: both swap together."""
    from rgbw_service.methods import registry
    from rgbw_service.radio.pipeline import WPipeline

    count = [0]

    def on_model(model: Any) -> None:
        count[0] += 1
        directory.mkdir(parents=True, exist_ok=True)
        path = directory / f"selfcal-{count[0]}.rgbw"
        model.save(path)
        localizer = registry.build(method, site, path)
        own = _own_full_w(localizer)
        pipeline = own if own is not None else WPipeline(site, model)
        engine.offer(_sharing_w(localizer, engine.w), pipeline)

    return on_model


def warm_up(
    make_engine: Callable[[], LocalizerEngine | TrackingEngine],
    site: Site,
    *,
    camera: str | None = None,
    frames: int = 8,
) -> float:
    """Run a throwaway engine from ``make_engine`` (built like the daemon's) on a few
    synthetic frames — person-sized blobs (a few, then a crowd, then speckle that no crowd
    explains), seen with and without
    devices heard by every antenna — so that the daemon's first real frames do not pay for what is
    loaded on first use (numba's cached kernels, first calls into scipy); returns the seconds
    spent.

    The daemon's own engine is not touched: its tracks, W state and counters start clean."""
    from rgbw_service.wire.codec import RssSample

    start = time.perf_counter()
    engine = make_engine()
    cam = site.camera(camera)
    h, w = cam.height, cam.width
    rng = np.random.default_rng(0)
    masks = []
    for n_blobs in (4, 12):  # a few people, then a crowd (the solvers' other branches)
        mask = np.zeros((h, w), dtype=bool)
        for _ in range(n_blobs):
            bh, bw = int(rng.integers(h // 6, h // 3)), int(rng.integers(w // 24, w // 10))
            y, x = int(rng.integers(h // 3, h - bh)), int(rng.integers(0, w - bw))
            mask[y : y + bh, x : x + bw] = True
        masks.append(mask)
    # and a mask no set of people explains (speckle): the BPDN paths of o-lasso-like methods
    # end at their least-squares point, whose solver is compiled on first use (≈ 20 s cold)
    masks.append(rng.random((h, w)) < 0.3)
    t0 = 1_000_000  # 1970: far from any live time
    for k in range(frames):
        t = t0 + 67 * k
        heard = 3 if k % 2 == 0 else 0  # with devices (all steps), then the camera alone
        rss = tuple(
            RssSample(
                t=t - 20 * j,
                device=f"warm-up-{j}",
                rss={a: -70.0 - 3 * j for a in site.antenna_ids},
            )
            for j in range(heard)
        )
        engine.process(FrameBundle(t, cam.id, masks[(k // 2) % len(masks)], rss))
    return time.perf_counter() - start
