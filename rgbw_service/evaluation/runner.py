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
    as_points,
)
from rgbw_service.methods.base import Localizer
from rgbw_service.radio.samples import clean_sample
from rgbw_service.recording.reader import Recording, TruthFrame
from rgbw_service.recording.writer import STREAM, TRUTH
from rgbw_service.stream.frames import DEFAULT_WINDOW_MS, FrameBundle, bundle_frames
from rgbw_service.wire.codec import FgFrame, Message, RssSample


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


def _without_repeats(
    messages: Iterator[Message], camera: str, left_out: Counter[str] | None = None
) -> Iterator[Message]:
    """``messages`` less the frames of ``camera`` at the time of its previous frame (a repeated
    frame, as a retried publish records it): dropped, as the live fuser drops them, and
    counted in ``left_out["duplicate_frames"]``."""
    last: int | None = None
    for msg in messages:
        if isinstance(msg, FgFrame) and msg.camera == camera:
            if msg.t == last:
                if left_out is not None:
                    left_out["duplicate_frames"] += 1
                continue
            last = msg.t
        yield msg


def iter_frames(
    recording: Recording, *, window_ms: int = DEFAULT_WINDOW_MS, camera: str | None = None
) -> Iterator[FrameBundle]:
    """The recording's frames of one camera (the site's first by default), bundled with RSS;
    a frame repeated at the same time is used once (:func:`scan_recording` counts them)."""
    cam = recording.site.camera(camera).id
    messages = _without_repeats((m for _, _, m in recording.messages()), cam)
    return bundle_frames(messages, window_ms=window_ms, camera=cam)


@dataclass
class RecordingScan:
    """What a first pass over a recording finds (:func:`scan_recording`)."""

    frames: int
    left_out: Counter[str]
    samples: int = 0  # RSS samples, of any device
    # frames of cameras that are not in the site (scored by no task), by camera id
    unknown_cameras: Counter[str] = field(default_factory=Counter)


def scan_recording(
    recording: Recording, *, camera: str | None = None, truth: bool = False
) -> RecordingScan:
    """Count the frames of one camera (the site's first by default), the RSS samples, and what
    is left out, by reason: the RSS readings the radio pipeline leaves out (unknown antenna,
    NaN, out of range: the keys ``rgbw calibrate`` prints,
    :func:`~rgbw_service.radio.samples.clean_sample`), ``duplicate_frames``, frames of the
    camera repeated at the same time (:func:`iter_frames` uses each once), and
    ``unknown_camera_frames``, frames of a camera the site does not list (no task can score
    them: the site has no calibration for it), also counted by camera in ``unknown_cameras``.

    A quick pass (no localization): it also stops at a malformed record (RecordingError)
    before any long work. With ``truth``, it reads ``truth.csv`` along and stops (RecordingError
    naming the line) where :func:`paired_truth` would stop only after scoring the frames before
    it: a missing file, a malformed row, a row at a time without a frame of the camera (but
    not when the camera has no frame at all: ``frames`` is 0 then, for the caller to refuse).
    """
    cam = recording.site.camera(camera).id
    known = {c.id for c in recording.site.cameras}
    antennas = recording.site.antenna_ids
    scan = RecordingScan(0, Counter[str]())
    rows = recording.truth_frames() if truth else None
    # a truth error is raised after the whole stream is read: an error of the stream itself
    # (which may be why the truth does not match it) is said first
    truth_error: RecordingError | None = None
    try:
        pending = None if rows is None else next(rows, None)
    except RecordingError as exc:
        truth_error, rows, pending = exc, None, None
    messages = (m for _, _, m in recording.messages())
    for msg in _without_repeats(messages, cam, scan.left_out):
        if isinstance(msg, RssSample):
            scan.samples += 1
            clean_sample(msg, antennas, scan.left_out)
        elif isinstance(msg, FgFrame) and msg.camera == cam:
            scan.frames += 1
            if rows is None or pending is None:
                continue
            try:
                if pending.t < msg.t:
                    raise _unmatched_truth(recording, pending, cam)
                if pending.t == msg.t:
                    pending = next(rows, None)
            except RecordingError as exc:
                truth_error, rows, pending = exc, None, None
        elif isinstance(msg, FgFrame) and msg.camera not in known:
            scan.unknown_cameras[msg.camera] += 1
            scan.left_out["unknown_camera_frames"] += 1
    if truth_error is not None:
        raise truth_error
    if pending is not None and scan.frames:  # rows after the last frame (none: the caller says)
        raise _unmatched_truth(recording, pending, cam)
    return scan


def paired_truth(
    frames: Iterator[FrameBundle], recording: Recording
) -> Iterator[tuple[FrameBundle, TruthFrame]]:
    """Pair each frame with the truth at its time (an empty truth when nobody is in view).

    Truth rows at a time that has no frame of this camera (between frames or after the last)
    raise RecordingError naming the line: the truth file must describe the frames of the
    stream.
    """
    truth = recording.truth_frames()
    pending: TruthFrame | None = next(truth, None)
    camera = recording.site.camera(None).id
    for fb in frames:
        camera = fb.camera
        if pending is not None and pending.t < fb.t:
            raise _unmatched_truth(recording, pending, camera)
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
    if pending is not None:  # rows after the last frame
        raise _unmatched_truth(recording, pending, camera)


def _unmatched_truth(recording: Recording, tf: TruthFrame, camera: str) -> RecordingError:
    return RecordingError(
        f"{recording.directory / TRUTH}: line {tf.line}: t={tf.t}: expected the time of a frame "
        f"of camera {camera!r} in {STREAM}, got a time at which it has none"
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
    """Feed every frame of the recording to ``localizer`` and score its detections.

    A localizer's output that is not an array of shape (k, 2) of finite metres raises
    InputError naming the method and the frame (it is never reshaped)."""
    res = EvalResult(
        method=method,
        primary=LocalizationTally(threshold=threshold),
        moda=LocalizationTally(threshold=moda_threshold),
    )
    for fb, tf in paired_truth(iter_frames(recording, window_ms=window_ms), recording):
        det = as_points(localizer.localize(fb), f"{method}: localize (frame t={fb.t})")
        people = tf.people_xy()
        m = res.primary.add(det, people)
        res.moda.add(det, people)
        if len(people) == 0:
            res.frames_without_truth += 1
        res.per_frame.append((fb.t, m.tp, m.n_detections, m.n_truth))
        if on_frame is not None:
            on_frame(fb, det, tf)
    return res
