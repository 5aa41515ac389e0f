"""Scoring the identity methods on a recording (``rgbw eval --task identity``, experiments).

Detections come from a registered localization method (``--detector``, default ``cascade``),
cached per recording, or from noisy truth, which is *not* a localizer (:mod:`.detectors`). The
summaries of a run are in :mod:`.summaries`, the ``--param`` overrides in :mod:`.overrides`;
their names are importable from here as before.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.evaluation.identity import AnchorAssignment, assignment_accuracy
from rgbw_service.recording.reader import Recording, TruthFrame
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.track.detectors import NOISY_TRUTH as NOISY_TRUTH
from rgbw_service.track.detectors import NoisyTruthDetector as NoisyTruthDetector
from rgbw_service.track.detectors import check_detector as check_detector
from rgbw_service.track.detectors import identity_for as identity_for
from rgbw_service.track.detectors import is_noisy_truth as is_noisy_truth
from rgbw_service.track.detectors import noisy_truth as noisy_truth
from rgbw_service.track.detectors import tracking_for as tracking_for
from rgbw_service.track.identity.params import TemporalParams
from rgbw_service.track.overrides import split_override as split_override
from rgbw_service.track.overrides import with_overrides as with_overrides
from rgbw_service.track.pipeline import (
    CLEAN_IDENTITY,
    IdentityPipeline,
    IdentityRun,
    Method,
    TrackerConfig,
    match_tracks,
    recording_frames,
    run_identity,
)
from rgbw_service.track.summaries import AFTER_MS as AFTER_MS
from rgbw_service.track.summaries import CURVE_EDGES_S as CURVE_EDGES_S
from rgbw_service.track.summaries import accuracy_curve as accuracy_curve
from rgbw_service.track.summaries import identity_summary as identity_summary
from rgbw_service.track.summaries import same_track_runs as same_track_runs
from rgbw_service.track.summaries import same_track_summary as same_track_summary
from rgbw_service.track.summaries import tracked_summary as tracked_summary

CACHE_VERSION = 1


def detections_path(cache_dir: Path, recording: Recording, detector: str, model: Path) -> Path:
    """Where the detections of ``detector`` on ``recording`` (with radio ``model``) are kept."""
    return cache_dir / f"det-{recording.directory.name}-{detector}-{model.stem}.npz"


def localize_recording(
    recording: Recording,
    *,
    detector: str,
    model: Path,
    cache_dir: Path | None = None,
    progress: Callable[[], None] | None = None,
) -> dict[int, np.ndarray]:
    """Frame time (UNIX ms) → the localizer's detections, ndarray of shape (k, 2), metres.

    With ``cache_dir`` the detections are read from, or written to, one ``.npz`` per
    (recording, detector, model): identity experiments then re-run without the localizer.
    Delete the file (or the directory) after changing a localizer. ``progress`` is called once
    per localized frame.
    """
    from rgbw_service.evaluation.runner import iter_frames
    from rgbw_service.methods import registry

    path = None if cache_dir is None else detections_path(cache_dir, recording, detector, model)
    if path is not None and path.exists():
        with np.load(path) as z:
            if int(z["version"]) == CACHE_VERSION:
                t, off, xy = z["t"], z["offsets"], z["xy"]
                return {int(t[i]): xy[off[i] : off[i + 1]] for i in range(len(t))}
    loc = registry.build(detector, recording.site, model, flag="--detector")
    out = {}
    for fb in iter_frames(recording):
        out[fb.t] = np.asarray(loc.localize(fb), dtype=float).reshape(-1, 2)
        if progress is not None:
            progress()
    ts = sorted(out)
    sizes = [len(out[k]) for k in ts]
    if path is not None and not sum(sizes):
        warnings.warn(f"{detector} found nobody in {recording.directory}: not cached", stacklevel=2)
    elif path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(
            tmp,
            version=CACHE_VERSION,
            t=np.array(ts, dtype=np.int64),
            offsets=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
            xy=np.vstack([out[k] for k in ts]) if ts else np.zeros((0, 2)),
        )
        tmp.replace(path)
    return out


def run_recording(
    recording: Recording,
    *,
    model: Path,
    detector: str = "cascade",
    methods: Sequence[Method] = ("greedy", "hungarian", "temporal"),
    params: TemporalParams | None = None,
    seed: int = 0,
    cache_dir: Path | None = None,
    tracking: TrackerConfig | None = None,
    progress: Callable[[], None] | None = None,
) -> IdentityRun:
    """Run the identity methods on a recording with the given detector and radio model.

    ``tracking`` and ``params`` default to :data:`CLEAN_TRACKING` and
    :data:`CLEAN_IDENTITY` for noisy truth, :data:`LOCALIZER_TRACKING` and
    :data:`LOCALIZER_IDENTITY` for a localizer. ``progress`` is called once per frame localized
    (a localizer without cached detections) and once per frame tracked.
    """
    from rgbw_service.radio.model import load_model
    from rgbw_service.radio.pipeline import WPipeline

    site = recording.site
    if not recording.has_truth:
        raise InputError(f"{recording.directory}: the identity task needs truth.csv")
    radio = load_model(model, site)
    # built (and so checked) before the localizer's long run
    pipe = IdentityPipeline(
        site,
        WPipeline(site, radio),
        methods=methods,
        params=params or identity_for(detector),
        tracker=(tracking or tracking_for(detector)).build(),
    )
    if is_noisy_truth(detector):
        detect: Any = noisy_truth(detector, seed=seed)
    else:
        by_t = localize_recording(
            recording, detector=detector, model=model, cache_dir=cache_dir, progress=progress
        )

        def detect(frame: FrameBundle, truth: TruthFrame) -> np.ndarray:
            return by_t[frame.t]

    frames = recording_frames(recording)
    return run_identity(frames if progress is None else _ticking(frames, progress), detect, pipe)


def _ticking(items: Iterator[Any], tick: Callable[[], None]) -> Iterator[Any]:
    """``items``, calling ``tick`` after each."""
    for item in items:
        yield item
        tick()


PERFECT_ID = 1_000_000
"""Relabelled tracks get ``PERFECT_ID + person`` (tracker ids stay far below it)."""


def perfect_association(
    recording: Recording,
    *,
    model: Path,
    detector: str = "cascade",
    seed: int = 0,
    cache_dir: Path | None = None,
) -> dict[str, Any]:
    """A diagnostic ceiling, **not a method** (it reads the truth): ``temporal`` (clean
    parameters) on the tracker's tracks relabelled by the truth person each one is matched to
    (within 1 m; unmatched tracks are dropped), i.e. what identity would score if the tracker
    never swapped people, with the detector's positions and misses as they are.

    Returns ``{"accuracy", "accuracy_after_10s", "anchors", "curve"}``, ``curve`` the
    accuracy by time since first heard (:func:`accuracy_curve`'s rows)."""
    from rgbw_service.radio.model import load_model
    from rgbw_service.radio.pipeline import WPipeline
    from rgbw_service.track.tracklets import TrackletEvents

    site = recording.site
    if not recording.has_truth:
        raise InputError(f"{recording.directory}: the identity task needs truth.csv")
    if is_noisy_truth(detector):
        noisy = noisy_truth(detector, seed=seed)
        by_t: dict[int, np.ndarray] | None = None
    else:
        by_t = localize_recording(recording, detector=detector, model=model, cache_dir=cache_dir)
    pipe = IdentityPipeline(
        site,
        WPipeline(site, load_model(model, site)),
        params=CLEAN_IDENTITY,
        tracker=tracking_for(detector).build(),
    )
    carrier: dict[str, int] = {}
    first: dict[str, int] = {}
    anchors: list[AnchorAssignment] = []
    none = TrackletEvents()
    for fb, tf in recording_frames(recording):
        for p, d in zip(tf.person, tf.device, strict=True):
            if d is not None:
                carrier.setdefault(d, int(p))
        det = noisy(fb, tf) if by_t is None else by_t[fb.t]
        tracks = pipe.tracker.update(fb.t, det)
        owner = match_tracks(tracks, tf)
        ids = {k: PERFECT_ID + p for k, p in owner.items()}
        mine = [
            dataclasses.replace(s, track=ids[s.track], tracklet=ids[s.track])
            for s in tracks
            if s.track in ids
        ]
        fresh = pipe.fresh_devices(fb)
        for d in fresh:
            first.setdefault(d, fb.t)
        keep = set(fresh)
        pipe.temporal.on_tracklets(none)  # one chain per person: nothing starts or ends
        pipe.temporal.observe(
            fb.t, [o for o in pipe.w.process(fb).devices if o.device in keep], mine
        )
        got = pipe.temporal.assign(fb.t, mine)
        anchors.append(
            AnchorAssignment(
                t=fb.t,
                devices=fresh,
                assigned={
                    d: None if a.track is None else a.track - PERFECT_ID for d, a in got.items()
                },
            )
        )
    acc, pairs = assignment_accuracy(anchors, carrier)
    acc10, pairs10 = assignment_accuracy(anchors, carrier, first_heard=first, after_ms=AFTER_MS)
    curve = accuracy_curve(anchors, IdentityRun(carrier=carrier, first_heard=first))
    return {
        "accuracy": acc,
        "accuracy_after_10s": acc10,
        "anchors": pairs,
        "anchors_after_10s": pairs10,
        "curve": curve,
    }
