"""Scoring the identity methods on a recording (``rgbw eval --task identity``, experiments).

Detections come from a registered localization method (``--detector``, default ``cascade``).
``noisy-truth`` is *not* a localizer: it perturbs the recording's truth (Gaussian noise, misses)
and exists to isolate tracking and identity from localization errors; results obtained with it
are labelled as such.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.evaluation.identity import (
    AnchorAssignment,
    assignment_accuracy,
    confidence_calibration,
)
from rgbw_service.recording.reader import Recording, TruthFrame
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.track.identity.temporal import TemporalParams
from rgbw_service.track.pipeline import (
    CLEAN_IDENTITY,
    CLEAN_TRACKING,
    LOCALIZER_IDENTITY,
    LOCALIZER_TRACKING,
    IdentityPipeline,
    IdentityRun,
    Method,
    TrackerConfig,
    match_tracks,
    recording_frames,
    run_identity,
)

NOISY_TRUTH = "noisy-truth"
CACHE_VERSION = 1
AFTER_MS = 10_000
CURVE_EDGES_S = (0.0, 2.0, 5.0, 10.0, 20.0, 40.0, float("inf"))
"""Bins of the time since a device was first heard, s (the accuracy-vs-time curve)."""


@dataclass
class NoisyTruthDetector:
    """Truth positions with N(0, sd²) noise per axis and a miss probability (not a localizer)."""

    sd: float = 0.1
    miss: float = 0.05
    seed: int = 0

    def __post_init__(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def __call__(self, frame: FrameBundle, truth: TruthFrame) -> np.ndarray:
        keep = self._rng.random(len(truth.xy)) >= self.miss
        xy = truth.xy[keep]
        return np.asarray(xy + self._rng.normal(0.0, self.sd, xy.shape))


def tracking_for(detector: str) -> TrackerConfig:
    """The tracker parameters for a detector's error profile."""
    return CLEAN_TRACKING if is_noisy_truth(detector) else LOCALIZER_TRACKING


def identity_for(detector: str) -> TemporalParams:
    """The ``temporal`` parameters for a detector's error profile."""
    return CLEAN_IDENTITY if is_noisy_truth(detector) else LOCALIZER_IDENTITY


def split_override(
    flag: str, item: str, names: Collection[str], seen: Collection[str] = ()
) -> tuple[str, str]:
    """``NAME=VALUE`` → (NAME, VALUE text), NAME one of ``names`` and not among ``seen`` (the
    names already given: a second value would silently replace the first); the error names
    ``flag``."""
    name, sep, text = item.partition("=")
    name = name.strip()
    if not sep or name not in names:
        raise InputError(
            f"{flag}: expected NAME=VALUE with NAME one of {', '.join(sorted(names))}, got {item!r}"
        )
    if name in seen:
        raise InputError(f"{flag} {name}: given twice (expected one value), got {item!r} again")
    return name, text


def with_overrides(params: TemporalParams, items: Sequence[str]) -> TemporalParams:
    """``params`` with ``NAME=VALUE`` overrides (``--param``), each checked by name, type and
    range (``TemporalParams``)."""
    fields = {f.name: f for f in dataclasses.fields(TemporalParams)}
    changes: dict[str, Any] = {}
    for item in items:
        name, text = split_override("--param", item, fields, changes)
        kind = int if fields[name].type in ("int", int) else float  # the declared type
        try:
            changes[name] = kind(text)
        except ValueError:
            raise InputError(
                f"--param {name}: expected {'an integer' if kind is int else 'a number'}, "
                f"got {text!r}"
            ) from None
    try:
        return dataclasses.replace(params, **changes)
    except InputError as e:  # TemporalParams names the field
        raise InputError(f"--param {e}") from None


def is_noisy_truth(detector: str) -> bool:
    return detector == NOISY_TRUTH or detector.startswith(NOISY_TRUTH + ":")


def noisy_truth(detector: str, *, seed: int = 0) -> NoisyTruthDetector:
    """``noisy-truth`` (sd 0.1 m, 5 % misses) or ``noisy-truth:SD:MISS`` (metres, share)."""
    parts = detector.split(":")[1:]
    try:
        values = [float(x) for x in parts]
    except ValueError:
        values = []
    if len(parts) not in (0, 2) or len(values) != len(parts):
        raise InputError(
            f"--detector: expected {NOISY_TRUTH} or {NOISY_TRUTH}:SD:MISS, got {detector!r}"
        )
    if not values:
        return NoisyTruthDetector(seed=seed)
    sd, miss = values
    if not (np.isfinite(sd) and sd >= 0):
        raise InputError(
            f"--detector {detector}: SD: expected a finite noise sd ≥ 0 in metres, got {parts[0]}"
        )
    if not 0 <= miss <= 1:  # also refuses NaN
        raise InputError(
            f"--detector {detector}: MISS: expected a miss share in [0, 1], got {parts[1]}"
        )
    return NoisyTruthDetector(sd=sd, miss=miss, seed=seed)


def check_detector(detector: str) -> None:
    """Refuse a bad ``--detector`` before any work: an unknown method, or noisy truth with a
    bad SD or MISS (InputError naming the flag)."""
    from rgbw_service.methods import registry

    if is_noisy_truth(detector):
        noisy_truth(detector)
    elif detector not in registry.available():
        known = ", ".join(registry.available())
        raise InputError(
            f"--detector: unknown method {detector!r} (known: {known}, {NOISY_TRUTH}[:SD:MISS])"
        )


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


def accuracy_curve(
    anchors: Sequence[AnchorAssignment], run: IdentityRun
) -> list[tuple[float, float, float, int]]:
    """Accuracy by time since first heard: rows (lo s, hi s, accuracy, pairs)."""
    rows = []
    for lo, hi in pairwise(CURVE_EDGES_S):
        good = total = 0
        for a in anchors:
            for dev in a.devices:
                if dev not in run.carrier or dev not in run.first_heard:
                    continue
                age = (a.t - run.first_heard[dev]) / 1000.0
                if lo <= age < hi:
                    total += 1
                    good += int(a.assigned.get(dev) == run.carrier[dev])
        rows.append((lo, hi, good / total if total else float("nan"), total))
    return rows


def identity_summary(run: IdentityRun, method: str) -> dict[str, Any]:
    """What ``rgbw eval --task identity --json`` prints for one method."""
    anchors = run.anchors[method]
    acc, pairs = assignment_accuracy(anchors, run.carrier)
    acc10, _ = assignment_accuracy(
        anchors, run.carrier, first_heard=run.first_heard, after_ms=AFTER_MS
    )
    conf10, ece10, _ = confidence_calibration(
        anchors, run.carrier, first_heard=run.first_heard, after_ms=AFTER_MS
    )
    return {
        "method": method,
        "devices": len(run.first_heard),
        "anchors": pairs,
        "accuracy": acc,
        "accuracy_after_10s": acc10,
        **tracked_summary(run, method),
        "mean_confidence_after_10s": conf10,
        "calibration_error_after_10s": ece10,
    }


def tracked_summary(run: IdentityRun, method: str) -> dict[str, float]:
    """How much of the error is the tracker's: the pairs whose carrier has a track at all.

    ``carrier_tracked`` is the share of scored (device, anchor) pairs at which some confirmed
    track is matched (within 1 m) to the device's carrier: no method can be right on the
    others, which still count as wrong in ``accuracy``. ``accuracy_when_tracked`` is the
    accuracy over the tracked pairs only (a diagnostic, not the issue's metric).
    """
    good = covered = total = 0
    for a, people in zip(run.anchors[method], run.tracked, strict=True):
        for dev in a.devices:
            if dev not in run.carrier:
                continue
            total += 1
            if run.carrier[dev] in people:
                covered += 1
                good += int(a.assigned.get(dev) == run.carrier[dev])
    nan = float("nan")
    return {
        "carrier_tracked": covered / total if total else nan,
        "accuracy_when_tracked": good / covered if covered else nan,
    }


def same_track_runs(run: IdentityRun) -> list[float]:
    """How long each person keeps one track: the durations (s) of the runs of consecutive
    frames in which the same track is matched (within 1 m) to a person. A run ends when the
    person's track changes or no track is matched (an unmatched stretch is not a run), or at
    the recording's end."""
    open_runs: dict[int, tuple[int, int]] = {}  # person → (track, start ms)
    out: list[float] = []
    last_t = 0
    for t, by_person in run.owners:
        for person, (track, start) in list(open_runs.items()):
            if by_person.get(person) != track:
                out.append((t - start) / 1000.0)
                del open_runs[person]
        for person, track in by_person.items():
            open_runs.setdefault(person, (track, t))
        last_t = t
    out += [(last_t - start) / 1000.0 for _, start in open_runs.values()]
    return out


def same_track_summary(runs: Sequence[float]) -> dict[str, float]:
    """The mean of :func:`same_track_runs` and its duration-weighted mean (Σ d² / Σ d: how long
    the run lasts that an average tracked moment belongs to), s."""
    d = np.asarray(runs, dtype=float)
    total = float(d.sum())
    nan = float("nan")
    return {
        "same_track_s": float(d.mean()) if d.size else nan,
        "same_track_weighted_s": float(np.sum(d**2) / total) if total > 0 else nan,
    }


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
    acc10, _ = assignment_accuracy(anchors, carrier, first_heard=first, after_ms=AFTER_MS)
    curve = accuracy_curve(anchors, IdentityRun(carrier=carrier, first_heard=first))
    return {"accuracy": acc, "accuracy_after_10s": acc10, "anchors": pairs, "curve": curve}
