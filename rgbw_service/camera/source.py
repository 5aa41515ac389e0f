"""Frame sources for the camera agent: a video file, an RTSP/HTTP stream or a local device.

A live source is read by :class:`NewestFrameReader`, a thread of its own that reads it as fast
as it sends and keeps only the newest frame: read more slowly than it sends, a stream queues
its frames in OpenCV's (FFmpeg's) buffer, and each would be older than the last. A file is read
frame by frame, as it is replayed.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Protocol

import cv2
import numpy as np

from rgbw_service.errors import InputError

log = logging.getLogger(__name__)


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


STALL_S = 10.0
"""How long a live source may send nothing before :meth:`NewestFrameReader.read` takes it as
down (a stream that stalls without an error: the agent then reconnects), seconds."""

RELEASE_WAIT_S = 2.0
"""How long :meth:`NewestFrameReader.release` waits for its thread, s: a thread still in a read
then (a stalled stream) releases the source itself when the read returns."""


def wall_ms() -> int:
    """The wall clock, UNIX ms."""
    return time.time_ns() // 1_000_000


class NewestFrameReader:
    """A live source read by a thread of its own, as fast as it sends; :meth:`read` returns the
    newest frame not returned yet (waiting for one if there is none) and None once the source
    failed and its last frame was returned.

    A frame that a newer one replaced before it was read is counted (:meth:`take_dropped`);
    :attr:`stamp_ms` is the wall clock right after the source gave the frame that :meth:`read`
    returned last, so a frame taken late is stamped when it came, not when it was taken.

    Parameters
    ----------
    source : the live source (released by the thread when it ends)
    clock_ms : wall clock, UNIX ms (injectable for tests)
    stall_s : a source that sends no frame for this long is taken as down: :meth:`read`
        returns None (logged), as for a failed read, so that the agent reconnects
    """

    def __init__(
        self,
        source: FrameSource,
        *,
        clock_ms: Callable[[], int] = wall_ms,
        stall_s: float = STALL_S,
    ) -> None:
        if not stall_s > 0:
            raise InputError(f"stall_s: expected a positive number of seconds, got {stall_s}")
        self.source = source
        self.stall_s = stall_s
        self.interrupt: threading.Event | None = None  # set: read() returns None at once
        self.fps: float | None = getattr(source, "fps", None)
        self.stamp_ms: int | None = None
        self._clock_ms = clock_ms
        self._cond = threading.Condition()
        self._frame: np.ndarray | None = None  # the newest frame not returned yet
        self._frame_ms = 0
        self._dropped = 0
        self._ended = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._pump, name="rgbw-camera-reader", daemon=True)
        self._thread.start()

    @property
    def is_live(self) -> bool:
        return True

    def _pump(self) -> None:
        try:
            while not self._stop.is_set():
                frame = self.source.read()
                t = self._clock_ms()
                if frame is None:
                    break
                with self._cond:
                    if self._frame is not None:
                        self._dropped += 1
                    self._frame, self._frame_ms = frame, t
                    self._cond.notify_all()
        except Exception as exc:  # an OpenCV error on a read: the stream dropped
            log.warning("reading %s failed: %s", getattr(self.source, "spec", "the source"), exc)
        finally:
            with self._cond:
                self._ended = True
                self._cond.notify_all()
            self.source.release()

    def read(self) -> np.ndarray | None:
        """The newest frame not returned yet, waiting for it; None when the source failed, sent
        nothing for ``stall_s`` (a stalled stream), or :attr:`interrupt` was set (a stop)."""
        deadline = time.monotonic() + self.stall_s
        with self._cond:
            while self._frame is None and not self._ended:
                if self.interrupt is not None and self.interrupt.is_set():
                    return None
                left = deadline - time.monotonic()
                if left <= 0:
                    log.warning(
                        "%s sent no frame for %g s: taken as down",
                        getattr(self.source, "spec", "the source"),
                        self.stall_s,
                    )
                    self._ended = True
                    return None
                self._cond.wait(min(left, 0.25))
            frame, self._frame = self._frame, None
            if frame is not None:
                self.stamp_ms = self._frame_ms
            return frame

    def take_dropped(self) -> int:
        """The frames replaced by newer ones, unread, since the last call."""
        with self._cond:
            n, self._dropped = self._dropped, 0
            return n

    def release(self) -> None:
        """Stop the thread (it releases the source) and wait for it a while."""
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join(RELEASE_WAIT_S)


SourceFactory = Callable[[], FrameSource]


def open_source(spec: str) -> FrameSource:
    """An :class:`OpenCVSource` on ``spec``; a live one read by a :class:`NewestFrameReader`."""
    source = OpenCVSource(spec)
    return NewestFrameReader(source) if source.is_live else source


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
