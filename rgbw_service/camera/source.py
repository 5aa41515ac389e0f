"""Frame sources for the camera agent: a video file, an RTSP/HTTP stream or a local device."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

import cv2
import numpy as np

from rgbw_service.errors import InputError


class FrameSource(Protocol):
    """Something that yields frames; ``read`` returns None when no frame could be had."""

    def read(self) -> np.ndarray | None: ...

    def release(self) -> None: ...

    @property
    def is_live(self) -> bool:
        """True for cameras and streams; False for files (which end)."""
        ...


def is_live_spec(spec: str) -> bool:
    """Whether ``spec`` names a live source (a device index, a ``/dev/…`` device or a
    ``scheme://`` stream) rather than a video file, which ends."""
    return spec.isdigit() or spec.startswith("/dev/") or "://" in spec


class OpenCVSource:
    """An ``cv2.VideoCapture`` on a file path, a stream URL or a device.

    Parameters
    ----------
    spec : ``"path/to/video.avi"``, ``"rtsp://…"``, ``"http://…"``, ``"0"`` (a device index) or
        ``"/dev/video0"``
    """

    def __init__(self, spec: str) -> None:
        self.spec = spec
        target: str | int = int(spec) if spec.isdigit() else spec
        self._cap = cv2.VideoCapture(target)
        if not self._cap.isOpened():
            raise InputError(f"--source: OpenCV cannot open {spec!r}")
        self._live = is_live_spec(spec)
        fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = fps if fps > 0 else None

    @property
    def is_live(self) -> bool:
        return self._live

    def read(self) -> np.ndarray | None:
        ok, frame = self._cap.read()
        return frame if ok else None

    def release(self) -> None:
        self._cap.release()


SourceFactory = Callable[[], FrameSource]


def open_source(spec: str) -> FrameSource:
    return OpenCVSource(spec)


class RateLimiter:
    """Keeps frames to at most ``max_fps`` per second: :meth:`wait` sleeps until the next frame
    is due (a file, which waits for its reader), :meth:`due` tells whether a frame that came
    now is due (a live source, whose frames come at their own pace and must be read as they
    come, or they queue up and get stale)."""

    def __init__(
        self,
        max_fps: float | None,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], object] = time.sleep,
    ) -> None:
        if max_fps is not None and not max_fps > 0:
            raise InputError(f"--max-fps: expected a positive rate, got {max_fps}")
        self.period = None if max_fps is None else 1.0 / max_fps
        self.clock = clock
        self.sleep = sleep
        self._next: float | None = None

    def wait(self) -> None:
        if self.period is None:
            return
        now = self.clock()
        if self._next is not None and now < self._next:
            self.sleep(self._next - now)
            now = self._next
        self._next = now + self.period

    def due(self, tolerance: float = 0.25) -> bool:
        """Whether a frame read now keeps within the rate; never sleeps. A frame up to
        ``tolerance`` × the period early is due, so that a camera whose pace is the cap, with
        some jitter, loses no frame; the schedule moves by one period per due frame, so that
        on average the rate stays within the cap."""
        if self.period is None:
            return True
        now = self.clock()
        if self._next is not None and now < self._next - tolerance * self.period:
            return False
        start = now if self._next is None or now - self._next >= self.period else self._next
        self._next = start + self.period
        return True
