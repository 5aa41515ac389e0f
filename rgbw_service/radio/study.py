"""The numbers of Figs. 2 and 8 from a fitted model and held-out recordings.

Fig. 2: radius error (estimate − true ground distance, metres) per stage — closed form (Eq. 3),
corrected (§3.1), and corrected readings kept by the temporal noise classifier (§3.2, at the
pipeline's ``NOISE_THRESHOLD``) — per
true-distance bin, over every (sample, antenna) reading of the held-out sessions.

Fig. 8: W-only localization error per step (:data:`rgbw_service.radio.methods.STEPS`): for each
frame and each device heard, the distance between the step's position and the carrier's true
position at the frame time. Steps may leave a device without a position (fewer than 3 radii
for trilateration, fewer than 2 clean rings for the ring steps); the share of device-frames
with a position is reported as ``coverage``, and the error is also given on the device-frames
every step localizes (``common_mean_m``), so that no step looks better by abstaining.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rgbw_service.evaluation.radius import DEFAULT_BINS_M, binned_error_stats, error_stats
from rgbw_service.evaluation.runner import iter_frames, paired_truth
from rgbw_service.radio.methods import STEPS, Step, WOnlyLocalizer, pipeline_for
from rgbw_service.radio.model import RadioModel
from rgbw_service.radio.pipeline import NOISE_THRESHOLD
from rgbw_service.radio.samples import LabelledSamples, device_sequences
from rgbw_service.recording.reader import Recording, TruthFrame
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle

PAPER_FIG2_MEAN_M = {"closed_form": -1.2, "corrected": -0.6, "noise_detection": 0.2}
PAPER_FIG8_FULL_M = 0.81
STAGES = ("closed_form", "corrected", "noise_detection")


def stage_errors(
    model: RadioModel, site: Site, samples: LabelledSamples
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per stage, (estimate − truth, truth) of every reading kept at that stage, shapes (n,)."""
    d = samples.true_radius(site)
    r = model.closed_form(samples.rss)
    rh = model.correct_all(r)
    noisy = np.zeros_like(rh, dtype=bool)
    for _, idx in device_sequences(samples):
        X = model.features(samples.t[idx], rh[idx], temporal=True)
        noisy[idx] = model.noise_scores(X, temporal=True) > NOISE_THRESHOLD
    ok = np.isfinite(r)
    keep = ok & ~noisy
    return {
        "closed_form": (r[ok] - d[ok], d[ok]),
        "corrected": (rh[ok] - d[ok], d[ok]),
        "noise_detection": (rh[keep] - d[keep], d[keep]),
    }


def fig2_numbers(
    model: RadioModel,
    site: Site,
    samples: LabelledSamples,
    bins: tuple[float, ...] = DEFAULT_BINS_M,
) -> dict[str, Any]:
    """Fig. 2 statistics of held-out samples: per stage, overall and per distance bin."""
    out: dict[str, Any] = {"readings": int(np.isfinite(samples.rss).sum()), "stages": {}}
    for stage, (err, true) in stage_errors(model, site, samples).items():
        per_bin = [
            {"lo_m": lo, "hi_m": hi, **st.as_dict()}
            for lo, hi, st in binned_error_stats(err + true, true, bins)
        ]
        out["stages"][stage] = {
            "overall": error_stats(err).as_dict(),
            "mae_m": float(np.mean(np.abs(err))) if err.size else float("nan"),
            "paper_mean_m": PAPER_FIG2_MEAN_M[stage],
            "bins": per_bin,
        }
    return out


@dataclass
class StepTally:
    """Per-step accumulation of device-frame errors (NaN: the step gave no position)."""

    errors: list[float]

    def summary(self, common: np.ndarray) -> dict[str, float | int]:
        e = np.asarray(self.errors, dtype=float)
        got = np.isfinite(e)
        return {
            "device_frames": int(e.size),
            "localized": int(got.sum()),
            "coverage": float(got.mean()) if e.size else float("nan"),
            "mean_m": float(e[got].mean()) if got.any() else float("nan"),
            "median_m": float(np.median(e[got])) if got.any() else float("nan"),
            "common_mean_m": float(e[common].mean()) if common.any() else float("nan"),
        }


def _truth_of(tf: TruthFrame) -> dict[str, np.ndarray]:
    return {dev: tf.xy[i] for i, dev in enumerate(tf.device) if dev is not None}


def fig8_numbers(
    model: RadioModel,
    recordings: Sequence[Recording],
    steps: Sequence[Step] = STEPS,
    *,
    levels: int = 1,
) -> dict[str, Any]:
    """Fig. 8 statistics over held-out recordings (see the module docstring)."""
    tallies = {s: StepTally([]) for s in steps}
    counters: dict[str, dict[str, int]] = {s: {} for s in steps}
    for rec in recordings:
        frames: list[tuple[FrameBundle, TruthFrame]] = list(paired_truth(iter_frames(rec), rec))
        for step in steps:
            w = pipeline_for(rec.site, model, step)
            w.levels = levels
            loc = WOnlyLocalizer(rec.site, model, step, w_source=w)
            for fb, tf in frames:
                pos = loc.positions(fb)
                truth = _truth_of(tf)
                for dev in fb.devices:
                    if dev not in truth:
                        continue
                    p = pos.get(dev)
                    err = (
                        float("nan")
                        if p is None
                        else float(np.hypot(*(np.asarray(p) - truth[dev])))
                    )
                    tallies[step].errors.append(err)
            for k, v in loc.counters.items():
                counters[step][k] = counters[step].get(k, 0) + v
    E = np.array([tallies[s].errors for s in steps], dtype=float)
    common = np.all(np.isfinite(E), axis=0) if E.size else np.zeros(0, dtype=bool)
    return {
        "steps": {s: tallies[s].summary(common) for s in steps},
        "common_device_frames": int(common.sum()),
        "paper_full_m": PAPER_FIG8_FULL_M,
        "counters": counters,
    }
