"""The camera agent as a venue operator meets it: a live stream read more slowly than it sends
(the masks must stay current, and their ``t`` say when the frame came), and frames smaller than
the site's mask (scaled up: said once, and shown in the status)."""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from rgbw_service.camera import source as source_module
from rgbw_service.camera.agent import CameraAgent
from rgbw_service.camera.source import NewestFrameReader, OpenCVSource, open_source
from rgbw_service.camera.subtract import ForegroundExtractor
from rgbw_service.site.default import default_site
from rgbw_service.transport.publisher import MemoryPublisher
from rgbw_service.wire import codec

PERIOD_S = 0.005  # the camera sends 200 frames/s
WORK_S = 0.03  # the agent needs 30 ms a frame: it keeps up with 33 of them


def _frame(k: int, size: tuple[int, int] = (160, 120)) -> np.ndarray:
    """A frame whose first two pixels' blue values say its number ``k``."""
    frame = np.zeros((size[1], size[0], 3), np.uint8)
    frame[0, 0, 0], frame[0, 1, 0] = k % 256, k // 256
    return frame


def _number(frame: np.ndarray) -> int:
    return int(frame[0, 0, 0]) + 256 * int(frame[0, 1, 0])


class _BufferedStream:
    """A ``cv2.VideoCapture`` double on a stream as FFmpeg buffers it: frame k arrives at
    ``t0 + k × PERIOD_S`` (the real clock) and ``read`` gives the oldest frame not read yet,
    waiting for it when it has not arrived; ``fail_after`` frames, a read fails."""

    def __init__(self, target: object, fail_after: int | None = None) -> None:
        self.target = target
        self.t0 = time.time()
        self.k = 0
        self.fail_after = fail_after
        self.released = threading.Event()

    def isOpened(self) -> bool:  # OpenCV's name
        return True

    def get(self, prop: int) -> float:
        return 1 / PERIOD_S

    def arrival_ms(self, k: int) -> int:
        return round((self.t0 + k * PERIOD_S) * 1000)

    def read(self) -> tuple[bool, np.ndarray | None]:
        if self.fail_after is not None and self.k >= self.fail_after:
            return False, None
        wait = self.t0 + self.k * PERIOD_S - time.time()
        if wait > 0:
            time.sleep(wait)
        self.k += 1
        return True, _frame(self.k - 1)

    def release(self) -> None:
        self.released.set()


class _Slow(ForegroundExtractor):
    """Takes WORK_S a frame and remembers the numbers of the frames it was given."""

    def __init__(self) -> None:
        super().__init__(learning_frames=0)
        self.seen: list[int] = []

    def apply(self, frame: np.ndarray) -> np.ndarray | None:
        self.seen.append(_number(frame))
        time.sleep(WORK_S)
        return super().apply(frame)


@pytest.fixture
def streams(monkeypatch: pytest.MonkeyPatch) -> list[_BufferedStream]:
    """Every ``cv2.VideoCapture`` opened by the camera's sources, as a :class:`_BufferedStream`."""
    opened: list[_BufferedStream] = []

    def capture(target: object) -> _BufferedStream:
        opened.append(_BufferedStream(target))
        return opened[-1]

    monkeypatch.setattr(source_module.cv2, "VideoCapture", capture)
    return opened


@pytest.mark.parametrize("max_fps", [None, 50.0])  # 50: the agent is slower than the cap
def test_a_live_stream_read_slower_than_it_sends_gives_current_masks(
    streams: list[_BufferedStream], max_fps: float | None
) -> None:
    extractor = _Slow()
    pub = MemoryPublisher()
    agent = CameraAgent(
        default_site(),
        "cam0",
        lambda: open_source("rtsp://cam.example/live"),
        pub,
        extractor=extractor,
        max_fps=max_fps,
    )
    c = agent.run(max_frames=12)
    (stream,) = streams
    assert stream.released.wait(2.0)
    seen = extractor.seen
    # Read frame by frame, the agent got frames 0, 1, 2, … each 25 ms older than the last
    # (275 ms by the 12th), all stamped "now". The newest frame is taken instead, stamped
    # when it came; the frames in between are counted as skipped.
    assert len(seen) == 12 and seen[-1] >= 3 * len(seen), seen
    stale = [
        codec.decode_fg(p).t - stream.arrival_ms(k)
        for (_, p), k in zip(pub.sent, seen, strict=True)
    ]
    assert max(stale) < 150, stale
    assert c["captured"] == 12 and c["skipped"] >= seen[-1] + 1 - len(seen)


def test_a_video_file_is_still_read_frame_by_frame(
    streams: list[_BufferedStream], tmp_path: Path
) -> None:
    source = open_source(str(tmp_path / "clip.avi"))
    assert isinstance(source, OpenCVSource) and not source.is_live
    frames = [source.read() for _ in range(3)]
    assert [_number(f) for f in frames if f is not None] == [0, 1, 2]
    source.release()


def test_the_reader_gives_none_after_the_last_frame_of_a_dropped_stream() -> None:
    stream = _BufferedStream("rtsp://cam.example/live", fail_after=3)
    reader = NewestFrameReader(_Wrapped(stream))
    got = []
    while (frame := reader.read()) is not None:
        got.append(_number(frame))
    assert got[-1] == 2 and got == sorted(got)
    assert len(got) + reader.take_dropped() == 3
    assert stream.released.wait(2.0)  # the reader's thread released the stream at its end
    reader.release()


class _Wrapped:
    """A :class:`_BufferedStream` as a FrameSource."""

    def __init__(self, cap: _BufferedStream) -> None:
        self.cap = cap

    @property
    def is_live(self) -> bool:
        return True

    def read(self) -> np.ndarray | None:
        ok, frame = self.cap.read()
        return frame if ok else None

    def release(self) -> None:
        self.cap.release()


class _Camera:
    """A live source of ``size`` frames that drops once after 2 frames."""

    opened = 0

    def __init__(self, size: tuple[int, int]) -> None:
        self.size = size
        self.n = 0
        _Camera.opened += 1
        self.drops = _Camera.opened == 1

    @property
    def is_live(self) -> bool:
        return True

    def read(self) -> np.ndarray | None:
        self.n += 1
        return None if self.drops and self.n > 2 else _frame(self.n, self.size)

    def release(self) -> None:
        pass


@pytest.mark.parametrize("size", [(80, 60), (320, 240)])
def test_frames_smaller_than_the_mask_are_said_once_and_shown_in_the_status(
    size: tuple[int, int], caplog: pytest.LogCaptureFixture
) -> None:
    _Camera.opened = 0
    agent = CameraAgent(
        default_site(),
        "cam0",
        lambda: _Camera(size),
        MemoryPublisher(),
        extractor=ForegroundExtractor(learning_frames=0),
        sleep=lambda s: None,
    )
    with caplog.at_level(logging.WARNING, logger="rgbw_service.camera.agent"):
        c = agent.run(max_frames=5)
    assert c["reconnects"] == 1 and c["captured"] == 5
    warned = [r.getMessage() for r in caplog.records if "scaled up" in r.getMessage()]
    status = agent.snapshot()
    assert status["frame_size"] == list(size)
    if size == (80, 60):  # a 160×120 mask from 80×60 frames: once, also after the reconnect
        assert warned == [
            "camera cam0: the source's frames are 80×60, smaller than the site's 160×120 mask: "
            "they are scaled up, so the masks are blurred; set the source to 160×120 or more"
        ]
        assert status["upscaled"] is True
    else:
        assert warned == [] and status["upscaled"] is False


class _Stalling:
    """A live source that gives ``frames`` frames, then blocks in its read (a stream that
    stalls without an error) until released."""

    def __init__(self, frames: int) -> None:
        self.frames = frames
        self.n = 0
        self.unblock = threading.Event()

    @property
    def is_live(self) -> bool:
        return True

    def read(self) -> np.ndarray | None:
        self.n += 1
        if self.n > self.frames:
            self.unblock.wait(30)
            return None
        return _frame(self.n)

    def release(self) -> None:
        self.unblock.set()


def test_a_stream_that_stalls_is_taken_as_down_and_reconnected(
    caplog: pytest.LogCaptureFixture,
) -> None:
    opened: list[_Stalling] = []

    def factory() -> NewestFrameReader:
        opened.append(_Stalling(frames=3))
        return NewestFrameReader(opened[-1], stall_s=0.3)

    agent = CameraAgent(
        default_site(),
        "cam0",
        factory,
        MemoryPublisher(),
        extractor=ForegroundExtractor(learning_frames=0),
        backoff_s=(0.01, 0.01),
    )
    with caplog.at_level(logging.WARNING):
        c = agent.run(max_frames=5)  # 3 from the first stream, then the stall, then the second
    assert len(opened) >= 2 and c["reconnects"] >= 1
    assert "sent no frame for 0.3 s: taken as down" in caplog.text


def test_a_stop_ends_the_wait_for_a_frame_of_a_stalled_stream() -> None:
    stalled = _Stalling(frames=1)
    agent = CameraAgent(
        default_site(),
        "cam0",
        lambda: NewestFrameReader(stalled, stall_s=60.0),
        MemoryPublisher(),
        extractor=ForegroundExtractor(learning_frames=0),
    )
    done = threading.Event()
    result: list[object] = []

    def run() -> None:
        result.append(agent.run())
        done.set()

    threading.Thread(target=run, daemon=True).start()
    time.sleep(0.3)  # the agent now waits for the second frame
    t0 = time.monotonic()
    agent.stop_event.set()
    assert done.wait(5.0), "the agent kept waiting for a frame after the stop"
    assert time.monotonic() - t0 < 3.0
    assert agent.counters["reconnects"] == 0  # a stop is not a dropped stream
