"""Run a localization method over a recording and score it against the recording's truth."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rgbw_service.errors import RecordingError
from rgbw_service.evaluation.localization import (
    MODA_THRESHOLD_M,
    PAPER_THRESHOLD_M,
    LocalizationTally,
)
from rgbw_service.methods.base import Localizer
from rgbw_service.radio.samples import clean_sample
from rgbw_service.recording.reader import Recording, TruthFrame
from rgbw_service.stream.frames import DEFAULT_WINDOW_MS, FrameBundle, bundle_frames
from rgbw_service.wire.codec import FgFrame, RssSample


@dataclass
class EvalResult:
    """Scores of one method on one recording (``as_dict`` is what ``rgbw eval --json`` prints)."""

    method: str
    primary: LocalizationTally
    moda: LocalizationTally
    frames_without_truth: int = 0
    per_frame: list[tuple[int, int, int, int]] = field(default_factory=list)  # t, tp, det, truth

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"method": self.method, **self.primary.summary()}
        out["threshold_m"] = self.primary.threshold
        moda = self.moda.summary()
        moda.pop("frames")
        out[f"at_{self.moda.threshold:g}m"] = moda
        return out


def iter_frames(
    recording: Recording, *, window_ms: int = DEFAULT_WINDOW_MS, camera: str | None = None
) -> Iterator[FrameBundle]:
    """The recording's frames of one camera (the site's first by default), bundled with RSS."""
    cam = recording.site.camera(camera).id
    return bundle_frames((m for _, _, m in recording.messages()), window_ms=window_ms, camera=cam)


@dataclass
class RecordingScan:
    """What a first pass over a recording finds (:func:`scan_recording`)."""

    frames: int
    left_out: Counter[str]


def scan_recording(recording: Recording, *, camera: str | None = None) -> RecordingScan:
    """Count the frames of one camera (the site's first by default) and the RSS readings the
    radio pipeline leaves out, by reason (unknown antenna, NaN, out of range: the keys
    ``rgbw calibrate`` prints, :func:`~rgbw_service.radio.samples.clean_sample`).

    A quick pass (no localization): it also stops at a malformed record (RecordingError)
    before any long work.
    """
    cam = recording.site.camera(camera).id
    antennas = recording.site.antenna_ids
    frames, left_out = 0, Counter[str]()
    for _, _, msg in recording.messages():
        if isinstance(msg, RssSample):
            clean_sample(msg, antennas, left_out)
        elif isinstance(msg, FgFrame) and msg.camera == cam:
            frames += 1
    return RecordingScan(frames, left_out)


def paired_truth(
    frames: Iterator[FrameBundle], recording: Recording
) -> Iterator[tuple[FrameBundle, TruthFrame]]:
    """Pair each frame with the truth at its time (an empty truth when nobody is in view).

    Truth rows at a time that has no frame of this camera raise RecordingError: the truth
    file must describe the frames of the stream.
    """
    truth = recording.truth_frames()
    pending: TruthFrame | None = next(truth, None)
    for fb in frames:
        while pending is not None and pending.t < fb.t:
            raise RecordingError(
                f"{recording.directory}: truth.csv has rows at t={pending.t} where the stream "
                "has no frame of this camera"
            )
        if pending is not None and pending.t == fb.t:
            yield fb, pending
            pending = next(truth, None)
        else:
            yield (
                fb,
                TruthFrame(
                    t=fb.t,
                    person=np.zeros(0, dtype=np.int64),
                    xy=np.zeros((0, 2)),
                    device=(),
                ),
            )


def evaluate(
    recording: Recording,
    localizer: Localizer,
    *,
    method: str,
    window_ms: int = DEFAULT_WINDOW_MS,
    threshold: float = PAPER_THRESHOLD_M,
    moda_threshold: float = MODA_THRESHOLD_M,
    on_frame: Callable[[FrameBundle, np.ndarray, TruthFrame], None] | None = None,
) -> EvalResult:
    """Feed every frame of the recording to ``localizer`` and score its detections."""
    res = EvalResult(
        method=method,
        primary=LocalizationTally(threshold=threshold),
        moda=LocalizationTally(threshold=moda_threshold),
    )
    for fb, tf in paired_truth(iter_frames(recording, window_ms=window_ms), recording):
        det = np.asarray(localizer.localize(fb), dtype=float).reshape(-1, 2)
        people = tf.people_xy()
        m = res.primary.add(det, people)
        res.moda.add(det, people)
        if len(people) == 0:
            res.frames_without_truth += 1
        res.per_frame.append((fb.t, m.tp, m.n_detections, m.n_truth))
        if on_frame is not None:
            on_frame(fb, det, tf)
    return res
