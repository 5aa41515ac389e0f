"""The camera agent: capture → background subtraction → ``rgbw/<site>/cam/<camera>/fg``.

The loop captures a frame, stamps it with the wall clock (UNIX ms) right after capture, updates
the background model and publishes the mask. Published stamps strictly increase (a frame read
in the same millisecond as the previous one gets the next millisecond: ``rgbw-serve`` drops a
frame whose camera and ``t`` it has seen as a duplicate). ``max_fps`` paces a file (its frames
wait for the reader), while a live source is read at its own pace and the frames that come
before the next is due are skipped (counted in ``skipped``): a stream read more slowly than it
sends queues its frames, which would get ever staler. A live source of
:func:`~rgbw_service.camera.source.open_source` is a
:class:`~rgbw_service.camera.source.NewestFrameReader`, with or without ``max_fps``: the loop
takes its newest frame, stamped when the reader got it, and the frames that came while the loop
was busy are counted in ``skipped`` too. When the stream drops (a read fails on a live source)
or cannot be opened, the agent releases it and reconnects with exponential back-off (logged). A
file source ends the run at its end (or starts again with ``loop``). The first frame of every
opened source is checked (:meth:`ForegroundExtractor.check_frame`): frames that cannot give the
site's mask (another aspect ratio, not an 8-bit image) end the run with an :class:`InputError`,
as that will not get better by itself; frames smaller than the mask (scaled up, so blurred) are
logged once per frame size and shown in the status (``frame_size``, ``upscaled``). Back-off and
rate-limit waits end at once when the agent is stopped. Counters: ``captured``, ``published``,
``failed`` (publish errors and unreadable frames), ``learning`` (frames used only to learn the
background), ``skipped`` (frames of a live source over ``max_fps``, or that came while the loop
was busy), ``reconnects``, ``open_failures``, and, with a publisher that knows (Zenoh),
``unmatched``: published masks that no subscriber matched (no router, no ``rgbw-serve``), which
reach no one; the agent logs when that starts and when subscribers are back.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from rgbw_service.camera.source import (
    FrameSource,
    NewestFrameReader,
    RateLimiter,
    SourceFactory,
)
from rgbw_service.camera.subtract import ForegroundExtractor
from rgbw_service.errors import InputError
from rgbw_service.site.model import Site
from rgbw_service.transport.publisher import MatchingPublisher, Publisher
from rgbw_service.wire import codec, keys

log = logging.getLogger(__name__)

MATCHING_GRACE_S = 1.0
"""For this long after its first mask the agent does not count masks as ``unmatched``: a new
publisher learns who subscribes only after a round trip to the router, s."""

STAMP_BUMP_MS = 1000
"""A frame stamped at most this much before the previous mask's ``t`` (same millisecond, a
small clock slew) gets that ``t`` + 1 ms; a larger step back is left as it is, for
``rgbw-serve`` to take as a clock step."""


class CameraAgent:
    """Publish the foreground masks of one camera of a site.

    Parameters
    ----------
    site, camera : the site and the id of the camera this agent is
    source_factory : opens the frame source (called again to reconnect)
    publisher : where masks go
    extractor : the background model (default: MOG2 at the camera's mask size)
    max_fps : cap on the capture rate (None: the source's pace; files default to their fps):
        a file is played at this rate, a live source's frames over it are skipped
    backoff_s : (first, maximum) reconnect delays, seconds
    loop : start a file again at its end
    clock_ms, sleep : injectable wall clock (UNIX ms) and sleep, for tests (default sleep:
        a wait on :attr:`stop_event`, so that a stop ends a back-off at once); the frames of a
        :class:`~rgbw_service.camera.source.NewestFrameReader` carry the reader's stamps
    """

    def __init__(
        self,
        site: Site,
        camera: str,
        source_factory: SourceFactory,
        publisher: Publisher,
        *,
        extractor: ForegroundExtractor | None = None,
        max_fps: float | None = None,
        backoff_s: tuple[float, float] = (0.5, 30.0),
        loop: bool = False,
        clock_ms: Callable[[], int] = lambda: time.time_ns() // 1_000_000,
        sleep: Callable[[float], object] | None = None,
    ) -> None:
        self.site = site
        self.camera = site.camera(camera)
        self.key = keys.fg(site.site, self.camera.id)
        self.source_factory = source_factory
        self.publisher = publisher
        self.extractor = extractor or ForegroundExtractor(
            out_size=(self.camera.width, self.camera.height)
        )
        if self.extractor.out_size != (self.camera.width, self.camera.height):
            raise InputError(
                f"extractor.out_size: expected the camera's mask size "
                f"{self.camera.width}×{self.camera.height}, got {self.extractor.out_size}"
            )
        self.max_fps = max_fps
        self.backoff_s = backoff_s
        self.loop = loop
        self.clock_ms = clock_ms
        self.counters: Counter[str] = Counter()
        self._matching = publisher if isinstance(publisher, MatchingPublisher) else None
        self._unmatched_run = 0  # masks in a row that no subscriber matched
        self._first_put: float | None = None  # time.monotonic() of the first publish
        self._last_t: int | None = None  # the last published mask's t
        self._down = False  # the source dropped (or cannot be opened again) since its last frame
        self._frame_size: tuple[int, int] | None = None  # (w, h) of the source's frames
        self._lock = threading.Lock()
        self.stop_event = threading.Event()
        self.sleep: Callable[[float], object] = self.stop_event.wait if sleep is None else sleep

    def _inc(self, key: str) -> None:
        with self._lock:
            self.counters[key] += 1

    def snapshot(self) -> dict[str, Any]:
        """Counters for the status queryable."""
        with self._lock:
            c = dict(self.counters)
        health = "ok" if c.get("published", 0) or c.get("learning", 0) else "starting"
        if c.get("open_failures", 0) and not c.get("captured", 0):
            health = "no source"
        elif self._down:
            health = "source down"
        status: dict[str, Any] = {"counters": c, "health": health, "camera": self.camera.id}
        if self._frame_size is not None:
            status["frame_size"] = list(self._frame_size)
            status["upscaled"] = self._upscaled(self._frame_size)
        return status

    def _upscaled(self, size: tuple[int, int]) -> bool:
        """Whether frames of ``size`` (w, h) are smaller than the camera's mask."""
        return size[0] < self.camera.width or size[1] < self.camera.height

    def _note_frame_size(self, size: tuple[int, int]) -> None:
        """Remember the source's frame size; warn when it is new and smaller than the mask."""
        if size != self._frame_size and self._upscaled(size):
            log.warning(
                "camera %s: the source's frames are %d×%d, smaller than the site's %d×%d "
                "mask: they are scaled up, so the masks are blurred; set the source to "
                "%d×%d or more",
                self.camera.id,
                *size,
                self.camera.width,
                self.camera.height,
                self.camera.width,
                self.camera.height,
            )
        self._frame_size = size

    def _open(self) -> FrameSource | None:
        try:
            return self.source_factory()
        except (InputError, OSError) as exc:
            self._inc("open_failures")
            log.warning("camera %s: cannot open the source: %s", self.camera.id, exc)
            return None

    def _note_matching(self) -> None:
        """Count a mask no subscriber matched; log when that starts and when it ends.

        For :data:`MATCHING_GRACE_S` after the first publish the status is not trusted: the
        first put declares the publisher, and Zenoh tells it about the subscribers (through
        the router, in client mode) only some milliseconds later."""
        now = time.monotonic()
        if self._first_put is None:
            self._first_put = now
        unknown = now - self._first_put < MATCHING_GRACE_S
        if self._matching is None or unknown or self._matching.matching(self.key) is not False:
            if self._unmatched_run:
                log.warning(
                    "camera %s: subscribers on %s again, after %d undelivered mask(s)",
                    self.camera.id,
                    self.key,
                    self._unmatched_run,
                )
            self._unmatched_run = 0
            return
        self._inc("unmatched")
        self._unmatched_run += 1
        if self._unmatched_run == 1:
            log.warning(
                "camera %s: no subscriber matches %s (router or rgbw-serve down?): "
                "masks reach no one until one does",
                self.camera.id,
                self.key,
            )

    def run(self, *, max_frames: int | None = None) -> Counter[str]:
        """Capture until stopped, the file ends, or ``max_frames`` were captured."""
        delay = self.backoff_s[0]
        source: FrameSource | None = None
        limiter: RateLimiter | None = None
        first = True  # the next frame is the first of the opened source
        while not self.stop_event.is_set():
            if max_frames is not None and self.counters["captured"] >= max_frames:
                break
            if source is None:
                source = self._open()
                if source is None:
                    log.warning("camera %s: retrying in %.1f s", self.camera.id, delay)
                    self.sleep(delay)
                    delay = min(delay * 2, self.backoff_s[1])
                    continue
                fps = self.max_fps
                if fps is None and not source.is_live:
                    fps = getattr(source, "fps", None)
                limiter = RateLimiter(fps, sleep=self.sleep)
                first = True
                if isinstance(source, NewestFrameReader):  # a stop ends its wait for a frame
                    source.interrupt = self.stop_event
            assert limiter is not None
            if not source.is_live:  # a file waits for its reader; a live source does not
                limiter.wait()
            if self.stop_event.is_set():
                break
            frame = source.read()
            if frame is None and self.stop_event.is_set():  # stopped while waiting for it
                break
            t = self.clock_ms()
            if isinstance(source, NewestFrameReader):  # stamped when it came, not now
                t = source.stamp_ms if source.stamp_ms is not None else t
                dropped = source.take_dropped()
                if dropped:
                    with self._lock:
                        self.counters["skipped"] += dropped
            if frame is None:
                live = source.is_live
                source.release()
                source = None
                if live:  # the stream dropped: reconnect after a back-off
                    self._down = True
                    self._inc("reconnects")
                    log.warning(
                        "camera %s: stream dropped; reconnecting in %.1f s", self.camera.id, delay
                    )
                    self.sleep(delay)
                    delay = min(delay * 2, self.backoff_s[1])
                    continue
                if self.loop:  # a file at its end: from the start again
                    continue
                break
            if first:  # the source's frame format: refused for good when it cannot fit
                first = False
                try:
                    self.extractor.check_frame(frame)
                except InputError as exc:
                    source.release()
                    raise InputError(f"--source: camera {self.camera.id}: {exc}") from None
                self._note_frame_size((frame.shape[1], frame.shape[0]))
            delay = self.backoff_s[0]
            self._down = False
            if source.is_live and not limiter.due():
                self._inc("skipped")
                continue
            self._inc("captured")
            try:
                mask = self.extractor.apply(frame)
            except InputError as exc:
                self._inc("failed")
                log.warning("camera %s: bad frame: %s", self.camera.id, exc)
                continue
            if mask is None:
                self._inc("learning")
                continue
            if self._last_t is not None and self._last_t - STAMP_BUMP_MS < t <= self._last_t:
                t = self._last_t + 1
            self._last_t = t
            try:
                self.publisher.put(self.key, codec.encode(codec.FgFrame(t, self.camera.id, mask)))
                self._inc("published")
                self._note_matching()
            except Exception as exc:  # a transport error must not kill the capture loop
                self._inc("failed")
                log.warning("camera %s: publish failed: %s", self.camera.id, exc)
        if source is not None:
            source.release()
        return self.counters
