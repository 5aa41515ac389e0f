"""The camera agent on synthetic video: background subtraction, reconnects, rate limits."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from rgbw_service.camera.agent import CameraAgent
from rgbw_service.camera.source import OpenCVSource, RateLimiter
from rgbw_service.camera.subtract import ForegroundExtractor
from rgbw_service.errors import InputError
from rgbw_service.site.default import default_site
from rgbw_service.transport.publisher import MemoryPublisher
from rgbw_service.wire import codec

W, H = 320, 240


def _background(rng: np.random.Generator) -> np.ndarray:
    tex = rng.integers(60, 200, (H // 8, W // 8, 3), dtype=np.uint8)
    return cv2.resize(tex, (W, H), interpolation=cv2.INTER_LINEAR)


def _box(k: int) -> tuple[int, int, int, int]:
    x0 = 40 + 4 * k
    return x0, 80, x0 + 40, 200  # x0, y0, x1, y1 at input resolution


def write_video(path: Path, frames: int = 60, learning: int = 20) -> list[np.ndarray]:
    """A textured background, then a person-sized box walking right; returns the true masks
    at 160×120 for the frames after ``learning``."""
    rng = np.random.default_rng(3)
    bg = _background(rng)
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, (W, H))
    truth = []
    for k in range(frames):
        img = bg.astype(np.int16) + rng.integers(-4, 5, bg.shape)  # sensor noise
        if k >= learning:
            x0, y0, x1, y1 = _box(k)
            img[y0:y1, x0:x1] = (30, 30, 220)
            m = np.zeros((H, W), dtype=np.uint8)
            m[y0:y1, x0:x1] = 1
            small = cv2.resize(m.astype(np.float32), (160, 120), interpolation=cv2.INTER_AREA)
            truth.append(small >= 0.5)
        vw.write(np.clip(img, 0, 255).astype(np.uint8))
    vw.release()
    return truth


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_video_to_masks_match_the_true_silhouettes(tmp_path: Path) -> None:
    video = tmp_path / "v.avi"
    truth = write_video(video, frames=60, learning=20)
    pub = MemoryPublisher()
    agent = CameraAgent(
        default_site(),
        "cam0",
        lambda: OpenCVSource(str(video)),
        pub,
        extractor=ForegroundExtractor(learning_frames=20),
        sleep=lambda s: None,
    )
    counters = agent.run()
    assert counters["captured"] == 60 and counters["learning"] == 20
    assert counters["published"] == 40 and counters["failed"] == 0
    masks = [codec.decode_fg(p) for _, p in pub.sent]
    assert all(m.mask.shape == (120, 160) for m in masks)
    assert [m.t for m in masks] == sorted(m.t for m in masks)
    scores = [iou(m.mask, t) for m, t in zip(masks, truth, strict=True)]
    # Measured on this synthetic video: mean IoU 0.996; the floor leaves a margin.
    assert np.mean(scores) > 0.95, scores


class _Flaky:
    """A live source that drops after a few frames, the first open failing."""

    opens = 0

    def __init__(self) -> None:
        _Flaky.opens += 1
        if _Flaky.opens == 1:
            raise InputError("cannot open")
        self.n = 0

    @property
    def is_live(self) -> bool:
        return True

    def read(self) -> np.ndarray | None:
        self.n += 1
        return None if self.n > 3 else np.zeros((H, W, 3), np.uint8)

    def release(self) -> None:
        pass


def test_reconnects_with_backoff() -> None:
    sleeps: list[float] = []
    agent = CameraAgent(
        default_site(),
        "cam0",
        _Flaky,
        MemoryPublisher(),
        extractor=ForegroundExtractor(learning_frames=1),
        backoff_s=(0.5, 2.0),
        sleep=sleeps.append,
    )
    c = agent.run(max_frames=9)
    assert c["open_failures"] == 1 and c["reconnects"] >= 2 and c["captured"] == 9
    assert sleeps[0] == 0.5  # the failed open
    assert max(sleeps) <= 2.0
    snap = agent.snapshot()
    assert snap["counters"]["captured"] == 9 and snap["health"] == "ok"


def test_rate_limiter_and_bad_settings() -> None:
    now = [0.0]
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(s)
        now[0] += s

    lim = RateLimiter(10.0, clock=lambda: now[0], sleep=sleep)
    for _ in range(4):
        lim.wait()
    assert slept == pytest.approx([0.1, 0.1, 0.1])
    with pytest.raises(InputError, match="--max-fps"):
        RateLimiter(0.0)
    with pytest.raises(InputError, match="method"):
        ForegroundExtractor(method="nope")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="frame"):
        ForegroundExtractor().apply(np.zeros((4, 4), np.uint8))
    with pytest.raises(InputError, match="cannot open"):
        OpenCVSource("/nonexistent/video.avi")


def test_health_says_source_down_while_a_live_stream_reconnects(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """It stayed "ok" for as long as a stream that had delivered frames was down."""
    monkeypatch.setattr(_Flaky, "opens", 1)  # every open succeeds: 3 frames, then a drop
    seen: list[str] = []
    agent: CameraAgent

    def during_backoff(_: float) -> None:
        seen.append(agent.snapshot()["health"])

    agent = CameraAgent(
        default_site(),
        "cam0",
        _Flaky,
        MemoryPublisher(),
        extractor=ForegroundExtractor(learning_frames=1),
        sleep=during_backoff,
    )
    agent.run(max_frames=5)
    assert seen and set(seen) == {"source down"}
    assert agent.snapshot()["health"] == "ok"  # frames came again after the reconnect
