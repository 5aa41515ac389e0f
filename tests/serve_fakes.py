"""Test doubles for the live service: a tiny scene and an oracle engine."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rgbw_service.recording import Recording, RecordingWriter
from rgbw_service.site.default import default_site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire import FgFrame, RssSample
from rgbw_service.wire.codec import PersonOut

T0 = 1_750_000_000_000


def write_scene(directory: Path, frames: int = 30, period_ms: int = 66) -> Recording:
    """Two people walking, one with a phone heard at about 4 Hz."""
    site = default_site()
    with RecordingWriter(directory, site) as w:
        for k in range(frames):
            t = T0 + period_ms * k
            mask = np.zeros((120, 160), dtype=bool)
            mask[40:80, 10 + k : 20 + k] = True
            w.write(FgFrame(t=t, camera="cam0", mask=mask))
            if k % 4 == 1:
                w.write(RssSample(t=t + 5, device="aa:bb:cc:00:00:01", rss={"A1": -60.0 - k}))
            w.write_truth(t, 0, 2.0 + 0.05 * k, 3.0, "aa:bb:cc:00:00:01")
            w.write_truth(t, 1, 5.0, 5.0 - 0.05 * k, None)
    return Recording(directory)


class OracleEngine:
    """Returns the recording's truth at the frame's time, with the device of the carrier."""

    def __init__(self, rec: Recording, delay_s: float = 0.0) -> None:
        self.truth = {f.t: f for f in rec.truth_frames()}
        self.delay_s = delay_s
        self.seen: list[int] = []

    def process(self, frame: FrameBundle) -> list[PersonOut]:
        import time

        if self.delay_s:
            time.sleep(self.delay_s)
        self.seen.append(frame.t)
        # Replays shifted by whole minutes (to look like later frames) map back to the truth.
        tf = self.truth.get(frame.t) or self.truth.get(T0 + (frame.t - T0) % 60_000)
        if tf is None:
            return []
        return [
            PersonOut(x=float(x), y=float(y), track=int(p), device=d, confidence=1.0, error_m=0.1)
            for (x, y), p, d in zip(tf.xy, tf.person, tf.device, strict=True)
        ]
