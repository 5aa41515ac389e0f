"""The W-only localization methods of ``rgbw eval`` (Table 1, "W only"; Fig. 8).

Each detects one point per device heard in the frame's window (people without a phone are
invisible to W-only methods):

- ``trilateration``: closed-form radii (Eq. 3) of ≥ 3 antennas, least squares ([27]);
- ``fingerprinting``: k nearest reference points of the calibration walk over RSS vectors;
- ``ring-only``: the full ring pipeline without RGB (corrected radii, temporal noise detection,
  error bounds, centre of mass of the ring intersection).

:class:`WOnlyLocalizer` also runs the intermediate Fig. 8 steps (``step=...``).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.methods.base import MethodInfo
from rgbw_service.methods.registry import register
from rgbw_service.radio.fingerprint import knn_locate
from rgbw_service.radio.model import RadioModel, load_model
from rgbw_service.radio.pipeline import FrameW, WPipeline
from rgbw_service.radio.samples import clean_sample, rss_matrix
from rgbw_service.radio.trilateration import trilaterate
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire.codec import RssSample

Step = Literal["closed-trilateration", "corrected-trilateration", "rings", "rings-current", "full"]
STEPS: tuple[Step, ...] = (
    "closed-trilateration",
    "corrected-trilateration",
    "rings",
    "rings-current",
    "full",
)
"""The five steps of Fig. 8, in the paper's order."""


def pipeline_for(site: Site, model: RadioModel | None, step: Step) -> WPipeline:
    """The :class:`WPipeline` configuration of one Fig. 8 step."""
    if step == "closed-trilateration":
        return WPipeline(site, None, correction=False, noise_detection=False)
    if step in ("corrected-trilateration", "rings"):
        return WPipeline(site, model, noise_detection=False)
    if step == "rings-current":
        return WPipeline(site, model, temporal=False)
    if step == "full":
        return WPipeline(site, model)
    raise InputError(f"step: expected one of {', '.join(STEPS)}, got {step!r}")


class WSource(Protocol):
    """Anything that gives a frame's W (a :class:`WPipeline`, or a wrapper that computes each
    frame's W once for several readers)."""

    def process(self, frame: FrameBundle) -> FrameW: ...


class WOnlyLocalizer:
    """Positions of the devices of each frame by one Fig. 8 step.

    ``positions(frame)`` gives device → (x, y); ``localize`` the points as an (k, 2) array.

    Parameters
    ----------
    site, model, step : the site, its radio model and the Fig. 8 step
    w_source : where the frames' W comes from; None: a pipeline of its own
        (:func:`pipeline_for`). A service that also runs the identity pipeline passes one
        shared source, configured as ``pipeline_for(site, model, step)``, so that W is
        computed once per frame.
    """

    def __init__(
        self,
        site: Site,
        model: RadioModel | None,
        step: Step = "full",
        *,
        w_source: WSource | None = None,
    ) -> None:
        self.site, self.step, self.model = site, step, model
        if w_source is None:
            w_source = pipeline_for(site, model, step)
        self.w: WSource = w_source
        self.pipeline = w_source if isinstance(w_source, WPipeline) else None
        g = site.ground
        self._box = (g.x_min, g.x_max, g.y_min, g.y_max)
        self.last: FrameW | None = None

    @property
    def counters(self) -> Mapping[str, int]:
        """The W pipeline's counters (a shared source's, when it keeps any)."""
        if self.pipeline is not None:
            return self.pipeline.counters
        src: Any = self.w
        while not hasattr(src, "counters") and hasattr(src, "w"):
            src = src.w  # a wrapper such as the service's SharedW
        return dict(getattr(src, "counters", {}))

    def shares_w(self) -> bool:
        """Whether this step's W is the one the identity pipeline reads (the full ring
        pipeline, ``WPipeline(site, model)``), so that a service may compute it once."""
        return self.step == "full" and self.model is not None

    def with_w_source(self, w_source: WSource) -> WOnlyLocalizer:
        """The same step, reading its W from ``w_source``."""
        return WOnlyLocalizer(self.site, self.model, self.step, w_source=w_source)

    def positions(self, frame: FrameBundle) -> dict[str, tuple[float, float]]:
        fw = self.w.process(frame)
        self.last = fw
        out: dict[str, tuple[float, float]] = {}
        trilat = self.step.endswith("trilateration")
        index = {a: j for j, a in enumerate(self.site.antenna_ids)}
        for d in fw.devices:
            if trilat:
                js = [index[a] for a in d.radii]
                pos = trilaterate(
                    self.site.antenna_xy[js], np.array(list(d.radii.values())), box=self._box
                )
            else:
                pos = d.position
            if pos is not None:
                out[d.device] = pos
        return out

    def localize(self, frame: FrameBundle) -> np.ndarray:
        pos = self.positions(frame)
        return np.array([pos[k] for k in sorted(pos)], dtype=float).reshape(-1, 2)


class FingerprintLocalizer:
    """k-NN fingerprinting against the calibration walk's reference points (in the model)."""

    def __init__(self, site: Site, model: RadioModel, *, k: int = 3, window_ms: int = 1000) -> None:
        if model.ref_xy_.shape[0] == 0:
            raise InputError("model: holds no fingerprint reference points")
        self.site, self.model, self.k, self.window_ms = site, model, k, window_ms
        self.counters: Counter[str] = Counter()

    def positions(self, frame: FrameBundle) -> dict[str, tuple[float, float]]:
        by_dev: dict[str, list[RssSample]] = {}
        for s in frame.rss:
            if s.t > frame.t - self.window_ms:
                kept = clean_sample(s, self.site.antenna_ids, self.counters)
                if kept is not None:
                    by_dev.setdefault(s.device, []).append(kept)
        devs = sorted(by_dev)
        if not devs:
            return {}
        with np.errstate(all="ignore"):
            q = np.array(
                [_nanmedian_cols(rss_matrix(by_dev[d], self.site.antenna_ids)) for d in devs]
            )
        est = knn_locate(q, self.model.ref_xy_, self.model.ref_rss_, k=self.k)
        return {
            d: (float(e[0]), float(e[1]))
            for d, e in zip(devs, est, strict=True)
            if np.isfinite(e[0])
        }

    def localize(self, frame: FrameBundle) -> np.ndarray:
        pos = self.positions(frame)
        return np.array([pos[k] for k in sorted(pos)], dtype=float).reshape(-1, 2)


def _nanmedian_cols(m: np.ndarray) -> np.ndarray:
    """Column medians ignoring NaN; NaN for an all-NaN column. Shape (α,)."""
    out = np.full(m.shape[1], np.nan)
    for j in range(m.shape[1]):
        v = m[np.isfinite(m[:, j]), j]
        if v.size:
            out[j] = float(np.median(v))
    return out


def _model(site: Site, path: Path | None) -> RadioModel:
    if path is None:
        raise InputError("--model: this method needs a fitted radio model (rgbw calibrate)")
    return load_model(path, site)


def _trilateration(site: Site, path: Path | None) -> WOnlyLocalizer:
    return WOnlyLocalizer(site, None, "closed-trilateration")


def _fingerprinting(site: Site, path: Path | None) -> FingerprintLocalizer:
    return FingerprintLocalizer(site, _model(site, path))


def _ring_only(site: Site, path: Path | None) -> WOnlyLocalizer:
    return WOnlyLocalizer(site, _model(site, path), "full")


register(
    MethodInfo(
        "trilateration",
        "W only: least squares on closed-form radii of ≥ 3 antennas ([27])",
        False,
        _trilateration,
        "W only",
    )
)
register(
    MethodInfo(
        "fingerprinting",
        "W only: k-NN over RSS vectors against the calibration walk's reference points",
        True,
        _fingerprinting,
        "W only",
    )
)
register(
    MethodInfo(
        "ring-only",
        "W only: ring images (corrected radii, temporal noise detection, bounds), no RGB",
        True,
        _ring_only,
        "W only",
    )
)
