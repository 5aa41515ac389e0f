"""How far a device's W-only position is from the device: the radius the radio payload
publishes as ``error_m``, measured on the site's own labelled samples (docs/radio.md, "The
W-only position").

The W-only position is the centre of mass of the device's ring intersection (the paper's wᵢ,
§5.1; footnote 1). Its error does not follow from the rings: the corrected radii regress
towards the calibration walk's mean distance (§3.1), so positions are pulled towards the middle
of the area, by more the nearer the phone is to a wall, and nothing in the rings tells how near
it is (neither the intersection's size nor the radii predict the error). So the radius is one
number per site: the 95th percentile of ‖wᵢ − xᵢ‖₂ over the samples of a calibration walk that
covers the area, each sample's position computed by a model that was *not* fitted on it
(K-fold over time blocks: fit on K − 1 blocks, replay the K-th through the W pipeline).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rgbw_service.errors import InputError

if TYPE_CHECKING:
    from rgbw_service.radio.model import RadioModel
    from rgbw_service.radio.params import ModelParams
    from rgbw_service.radio.samples import LabelledSamples
    from rgbw_service.site.model import Site

log = logging.getLogger(__name__)

RADIUS_QUANTILE = 0.95
"""The share of W-only positions the radius holds."""
MIN_ERRORS = 100
"""Fewer held-out positions than this give no radius (a 95th percentile of fewer is noise)."""
MAX_SAMPLES = 3000
"""The radius is measured on at most this many samples, the newest (a self-calibration refit
may hold 20 000: this bounds the K more fits at a few seconds each)."""
DEFAULT_RADIUS_M = 3.5
"""The radius of a model that has none (a ``rgbw.radio-model/1`` file, or one fitted with
``radius_folds=0``), metres: the mean of those measured (5 folds) on the simulated indoor
calibration walks of the tuning seeds 500–503, 3.50 / 3.44 / 3.84 / 3.36 m (docs/radio.md).
Refit with ``rgbw calibrate`` for the site's own."""


@dataclass(frozen=True)
class PositionRadius:
    """A measured W-only position radius.

    Attributes
    ----------
    m : the radius, metres: ``quantile`` of the held-out errors
    quantile : the share of the held-out positions within ``m``
    samples : held-out positions it was measured on
    folds : K of the K-fold
    median_m : the median held-out error, metres
    """

    m: float
    quantile: float
    samples: int
    folds: int
    median_m: float


def w_only_errors(site: Site, model: RadioModel, samples: LabelledSamples) -> np.ndarray:
    """‖wᵢ − xᵢ‖₂ at each sample that gets a W-only position, metres: shape (k,), k ≤ n.

    The samples go through a fresh ``WPipeline(site, model)`` in time order, one frame per
    capture time holding that time's samples, so each position is the one the live pipeline
    gives at the first frame that holds the sample (its window's median radii, noise detection
    with the device's earlier samples as history). xᵢ is the sample's labelled position.
    """
    from rgbw_service.radio.pipeline import WPipeline
    from rgbw_service.stream.frames import FrameBundle

    wp = WPipeline(site, model)
    order = np.argsort(samples.t, kind="stable")
    mask = np.zeros((1, 1), dtype=bool)  # the W pipeline reads no pixels
    out: list[float] = []
    i = 0
    while i < len(order):
        t = int(samples.t[order[i]])
        j = i
        while j < len(order) and int(samples.t[order[j]]) == t:
            j += 1
        group = order[i:j]
        rss = tuple(samples.wire_sample(int(k)) for k in group)
        fw = wp.process(FrameBundle(t, "", mask, rss))
        positions = {o.device: o.position for o in fw.devices}
        for k in group:
            p = positions.get(samples.device[int(k)])
            if p is not None:
                out.append(float(np.hypot(p[0] - samples.xy[k, 0], p[1] - samples.xy[k, 1])))
        i = j
    return np.asarray(out, dtype=float)


def measure_position_radius(
    site: Site, samples: LabelledSamples, params: ModelParams, *, folds: int
) -> PositionRadius | None:
    """The K-fold W-only position radius of ``samples`` (None, and the reason logged at INFO,
    when the samples are too few for it).

    The samples are cut by capture time into ``folds`` blocks; each block's positions come from
    a model fitted (with ``params``, but without the SVMs' grid search) on the other blocks.
    The radius is the ``RADIUS_QUANTILE`` of all the blocks' errors. Only the newest
    :data:`MAX_SAMPLES` samples take part.
    """
    from rgbw_service.radio.model import MIN_SAMPLES, RadioModel

    if folds < 2:
        raise InputError(f"folds: expected an integer ≥ 2, got {folds}")
    # the folds skip the SVMs' grid search (their C and γ at the defaults): on the tuning walks
    # 500-503 that moved the radius by -0.14 to +0.14 m, and it costs a quarter of the time
    fit_params = dataclasses.replace(params, radius_folds=0, svc_grid=False)
    order = np.argsort(samples.t, kind="stable")[-MAX_SAMPLES:]
    blocks = np.array_split(order, folds)
    index = np.arange(len(samples))
    errors = []
    for k, block in enumerate(blocks):
        train = np.concatenate([b for j, b in enumerate(blocks) if j != k])
        if train.size < MIN_SAMPLES or block.size == 0:
            log.info(
                "W-only position radius not measured: %d samples in %d folds leave %d to fit "
                "on (at least %d needed)",
                order.size,
                folds,
                train.size,
                MIN_SAMPLES,
            )
            return None
        try:
            model = RadioModel(params=fit_params).fit(site, samples.subset(np.isin(index, train)))
        except InputError as exc:  # a fold the full fit does not depend on: no radius, no error
            log.info("W-only position radius not measured: fold %d of %d: %s", k + 1, folds, exc)
            return None
        errors.append(w_only_errors(site, model, samples.subset(np.isin(index, block))))
    e = np.concatenate(errors)
    if e.size < MIN_ERRORS:
        log.info(
            "W-only position radius not measured: %d held-out positions (at least %d needed)",
            e.size,
            MIN_ERRORS,
        )
        return None
    return PositionRadius(
        m=float(np.quantile(e, RADIUS_QUANTILE)),
        quantile=RADIUS_QUANTILE,
        samples=int(e.size),
        folds=folds,
        median_m=float(np.median(e)),
    )


def radius_m(model: RadioModel | None) -> float:
    """The W-only position radius of ``model``: its measured one, else
    :data:`DEFAULT_RADIUS_M`."""
    pr = None if model is None else model.position_radius_
    return DEFAULT_RADIUS_M if pr is None else pr.m
