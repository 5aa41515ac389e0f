"""How far the W-only positions the radio payload publishes are from the phones, on a recording
with truth (docs/radio.md, "The W-only position")."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rgbw_service.radio.model import RadioModel
    from rgbw_service.recording.reader import Recording


def w_position_errors(recording: Recording, model: RadioModel) -> np.ndarray:
    """‖wᵢ − xᵢ‖₂ at every new RSS sample of a device whose carrier is in view, metres: shape
    (k,).

    As ``rgbw-serve`` publishes them: the recording's frames go through one
    ``WPipeline(site, model)`` with the default settings; at the first frame whose window holds
    a device's new sample, its W-only position wᵢ (when it has two rings or more) is compared
    with its carrier's position xᵢ at that frame (``truth.csv``).
    """
    from rgbw_service.radio.pipeline import WPipeline
    from rgbw_service.track.pipeline import recording_frames

    wp = WPipeline(recording.site, model)
    last: dict[str, int] = {}
    out: list[float] = []
    for frame, truth in recording_frames(recording):
        fresh = {s.device for s in frame.rss if s.t > last.get(s.device, -(2**62))}
        for s in frame.rss:
            last[s.device] = max(s.t, last.get(s.device, s.t))
        fw = wp.process(frame)
        where = {d: xy for d, xy in zip(truth.device, truth.xy, strict=True) if d is not None}
        for o in fw.devices:
            if o.device in fresh and o.position is not None and o.device in where:
                x, y = where[o.device]
                out.append(float(np.hypot(o.position[0] - x, o.position[1] - y)))
    return np.asarray(out, dtype=float)
