"""Engines: what the compute thread runs on each synchronised frame.

- :class:`LocalizerEngine` — localization only: people without tracks or devices.
- :class:`TrackingEngine` — localizer → tracker → device identity (the product): people with
  track ids and device ids.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rgbw_service.methods.base import Localizer
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire.codec import PersonOut


class LocalizerEngine:
    """People straight from a localizer's detections.

    Parameters
    ----------
    localizer : any registered localization method
    error_m : the error radius reported for every detection, metres (the evaluation's
        true-positive distance is a sensible value)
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
    """

    def __init__(
        self, site: Site, localizer: Localizer, w: SharedW, *, method: str = "temporal"
    ) -> None:
        from rgbw_service.track.pipeline import IdentityPipeline

        self.localizer = localizer
        self.w = w
        self.method = method
        self.pipeline = IdentityPipeline(site, w, methods=(method,))  # type: ignore[arg-type]
        self._pending: tuple[Localizer, Any] | None = None
        self._lock = threading.Lock()
        self.swaps = 0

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
        self._install()
        det = np.asarray(self.localizer.localize(frame), dtype=float).reshape(-1, 2)
        res = self.pipeline.step(frame, det)
        return [
            PersonOut(
                x=r.x,
                y=r.y,
                track=r.track,
                device=r.device,
                confidence=r.confidence,
                error_m=r.error_m,
                device_confidence=r.device_confidence if r.device is not None else None,
            )
            for r in res.records[self.method]
        ]


def _sharing_w(localizer: Localizer, w: SharedW) -> Localizer:
    """``localizer`` reading its W from ``w`` when it can (a W-only localizer of the full ring
    pipeline: ``shares_w()`` and ``with_w_source(w)``), else ``localizer`` itself."""
    shares = getattr(localizer, "shares_w", None)
    if callable(shares) and shares():
        shared: Localizer = localizer.with_w_source(w)  # type: ignore[attr-defined]
        return shared
    return localizer


def build_engine(
    site: Site,
    *,
    method: str,
    model: Path | None,
    identity: str | None = "temporal",
) -> LocalizerEngine | TrackingEngine:
    """The engine ``rgbw-serve`` runs: the localization ``method`` and, when a radio model is
    given and ``identity`` is not None, tracking and device identity on top.

    A W-only localizer of the full ring pipeline (``ring-only``) and the identity pipeline read
    one :class:`SharedW`: each frame's W is computed once."""
    from rgbw_service.methods import registry
    from rgbw_service.radio.model import load_model
    from rgbw_service.radio.pipeline import WPipeline

    localizer = registry.build(method, site, model)
    if identity is None or model is None:
        return LocalizerEngine(localizer)
    shared = SharedW(WPipeline(site, load_model(model, site)))
    return TrackingEngine(site, _sharing_w(localizer, shared), shared, method=identity)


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
        localizer = _sharing_w(registry.build(method, site, path), engine.w)
        engine.offer(localizer, WPipeline(site, model))

    return on_model
