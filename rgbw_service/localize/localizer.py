"""Streaming localizers: the dictionary built once per site, one call per frame.

:class:`SparseLocalizer` runs one of the sparse methods of Table 1 (``METHODS``) on every
:class:`FrameBundle`: it checks the frame, turns the RSS of its window into ring images with the
radio pipeline (RGB-W methods), solves, and extracts detections (:mod:`.detect`).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.localize.baselines import asp, o_lasso, rgbw_asp, scoop
from rgbw_service.localize.build import RadioBounds, build_dictionary
from rgbw_service.localize.cascade import cascade
from rgbw_service.localize.checks import check_min_support, check_noise
from rgbw_service.localize.completion import CompletionResult, rgbw_complete
from rgbw_service.localize.detect import extract_detections
from rgbw_service.localize.dictionary import DEFAULT_FILL, Dictionary
from rgbw_service.localize.observation import Observation, make_observation
from rgbw_service.radio.model import RadioModel
from rgbw_service.radio.pipeline import WPipeline
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle


@dataclass(frozen=True)
class Params:
    """Tunables shared by the sparse methods (documented in ``docs/localization.md``).

    Chosen on a development scene (seed 1, calibration seed 100) that no experiment uses;
    ``fill`` (κ) re-measured on calibration seed 5 with the camera-facing rectangles;
    ``device_ring_weight`` is the ``ring_weight`` of ``cascade-device`` (not tuned).
    ``complete_*`` are the ``rgbw-complete`` tunables (:mod:`.completion`), chosen on the
    development scenes of seeds 1 and 4 (calibration seed 2), which no experiment reports.
    """

    noise: float = 0.25
    ring_weight: float = 0.2
    fill: float = DEFAULT_FILL
    min_support: float = 0.15
    threshold: float = 0.5
    radius: float = 0.4
    device_ring_weight: float = 0.2
    complete_ring_weight: float = 1.0
    complete_hidden_support: float = 0.5
    complete_min_gain: float = 0.25
    complete_exclusion: float = 0.4
    complete_unit_at: Literal["w", "fit"] = "w"
    complete_w_merge: float = 0.0
    complete_w_near_foreground: float = 0.3

    def __post_init__(self) -> None:
        """Refuse impossible tunables at construction, not at the first frame."""
        check_noise(self.noise)
        check_min_support(self.min_support)
        if not (self.threshold >= 0 and self.radius > 0):
            raise InputError(
                "threshold, radius: expected threshold ≥ 0 and radius > 0, got "
                f"{self.threshold}, {self.radius}"
            )
        if self.complete_unit_at not in ("w", "fit"):
            raise InputError(
                f"complete_unit_at: expected 'w' or 'fit', got {self.complete_unit_at!r}"
            )


def _cascade(d: Dictionary, o: Observation, p: Params) -> np.ndarray:
    return cascade(d, o, noise=p.noise, min_support=p.min_support, rings="summed").occupancy


def _cascade_detected(d: Dictionary, o: Observation, p: Params) -> np.ndarray:
    return cascade(
        d,
        o,
        noise=p.noise,
        min_support=p.min_support,
        rings="summed",
        subtract="detected",
        threshold=p.threshold,
        radius=p.radius,
    ).occupancy


def _cascade_device(d: Dictionary, o: Observation, p: Params) -> np.ndarray:
    return cascade(d, o, noise=p.noise, min_support=p.min_support, rings="device").occupancy


def _complete(d: Dictionary, o: Observation, p: Params) -> CompletionResult:
    return rgbw_complete(
        d,
        o,
        noise=p.noise,
        min_support=p.min_support,
        hidden_support=p.complete_hidden_support,
        exclusion=p.complete_exclusion,
        min_gain=p.complete_min_gain,
        threshold=p.threshold,
        radius=p.radius,
        unit_at=p.complete_unit_at,
        w_merge=p.complete_w_merge,
        w_near_foreground=p.complete_w_near_foreground,
    )


METHODS: Mapping[str, tuple[bool, Callable[[Dictionary, Observation, Params], np.ndarray]]] = {
    "asp": (False, lambda d, o, p: asp(d, o, noise=p.noise, min_support=p.min_support)),
    "o-lasso": (False, lambda d, o, p: o_lasso(d, o, noise=p.noise, min_support=p.min_support)),
    "scoop": (False, lambda d, o, p: scoop(d, o)),
    "rgbw-asp": (True, lambda d, o, p: rgbw_asp(d, o, noise=p.noise, min_support=p.min_support)),
    "cascade": (True, _cascade),
    "cascade-device": (True, _cascade_device),
    "cascade-detected": (True, _cascade_detected),
    "rgbw-complete": (True, lambda d, o, p: _complete(d, o, p).occupancy),
}
"""name → (uses W, solver)."""

DIRECT: Mapping[str, Callable[[Dictionary, Observation, Params], CompletionResult]] = {
    "rgbw-complete": _complete,
}
"""Methods that return their detections themselves (:mod:`.completion`)."""


def _ring_weight(method: str, p: Params) -> float:
    """γ's ``ring_weight`` of ``method`` (most use ``Params.ring_weight``)."""
    if method == "cascade-device":
        return p.device_ring_weight
    if method == "rgbw-complete":
        return p.complete_ring_weight
    return p.ring_weight


class SparseLocalizer:
    """One sparse method on a site's stream of frames.

    Parameters
    ----------
    site : the site
    method : a key of ``METHODS``
    model : the fitted radio model (required by the RGB-W methods)
    params : tunables
    camera : camera id (default: the site's first)
    """

    def __init__(
        self,
        site: Site,
        method: str,
        model: RadioModel | None = None,
        *,
        params: Params | None = None,
        camera: str | None = None,
    ) -> None:
        if method not in METHODS:
            raise InputError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
        self.uses_w, self._solve = METHODS[method]
        if self.uses_w and model is None:
            raise InputError(f"method {method!r} needs a fitted radio model (rgbw calibrate)")
        self.site, self.method = site, method
        self.params = params or Params()
        self.camera = site.camera(camera)
        step = site.ground.step
        bounds = RadioBounds(model, min_width=step) if self.uses_w and model else None
        self.dictionary = build_dictionary(
            site,
            bounds,
            camera=self.camera.id,
            ring_weight=_ring_weight(method, self.params),
            fill=self.params.fill,
        )
        self.pipeline = WPipeline(site, model) if self.uses_w and model else None
        self.counters: Counter[str] = Counter()

    def observe(self, frame: FrameBundle) -> Observation:
        """The frame's :class:`Observation` (runs the radio pipeline for RGB-W methods)."""
        if frame.camera != self.camera.id:
            raise InputError(
                f"frame of camera {frame.camera!r}; this localizer is for {self.camera.id!r}"
            )
        if self.pipeline is None:
            return make_observation(self.dictionary, frame.mask, n_heard=len(frame.devices))
        fw = self.pipeline.process(frame)
        ants = [tuple(r.antenna for r in d.rings) for d in fw.devices]
        silent = sum(1 for a in ants if not a)
        if silent:
            self.counters["device-frame: no clean antenna (left to step 3)"] += silent
        imgs = [d.image for d in fw.devices]
        pos = [d.position for d in fw.devices]
        return make_observation(
            self.dictionary, frame.mask, fw.image, ants, len(frame.devices), imgs, pos
        )

    def occupancy(self, frame: FrameBundle) -> np.ndarray:
        """x summed per candidate point: ndarray of shape (m,)."""
        return self._solve(self.dictionary, self.observe(frame), self.params)

    def localize(self, frame: FrameBundle) -> np.ndarray:
        """Detections of the frame: ndarray of shape (k, 2), metres."""
        direct = DIRECT.get(self.method)
        if direct is not None:
            return direct(self.dictionary, self.observe(frame), self.params).detections
        x = self.occupancy(frame)
        return extract_detections(
            self.dictionary.foreground.xy,
            x,
            threshold=self.params.threshold,
            radius=self.params.radius,
        )
