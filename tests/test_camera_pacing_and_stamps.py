"""The camera agent as a venue operator with a video meets it: rate caps on a live source,
distinct timestamps, the flags refused and the counters printed at the end."""

from __future__ import annotations

import functools
import threading
from collections import Counter
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import pytest

from rgbw_service.camera import agent as agent_module
from rgbw_service.camera.agent import CameraAgent
from rgbw_service.camera.source import RateLimiter
from rgbw_service.camera.subtract import ForegroundExtractor
from rgbw_service.cli import camera as camera_cli
from rgbw_service.cli.main import build_parser, main
from rgbw_service.site.default import default_site
from rgbw_service.transport import free_port
from rgbw_service.transport.publisher import MemoryPublisher
from rgbw_service.wire import codec

CAMERA_FPS = 60.0


class _LiveCamera:
    """A live source at 60 fps on a fake clock: frame k comes at k / 60 s, its pixels = k."""

    def __init__(self, now: list[float]) -> None:
        self.now = now
        self.n = 0

    @property
    def is_live(self) -> bool:
        return True

    def read(self) -> np.ndarray | None:
        self.now[0] = self.n / CAMERA_FPS
        frame = np.full((120, 160, 3), self.n % 256, np.uint8)
        self.n += 1
        return frame

    def release(self) -> None:
        pass


class _Recording(ForegroundExtractor):
    """Remembers which frames it was given (by their pixel value)."""

    def __init__(self) -> None:
        super().__init__(learning_frames=0)
        self.seen: list[int] = []

    def apply(self, frame: np.ndarray) -> np.ndarray | None:
        self.seen.append(int(frame[0, 0, 0]))
        return super().apply(frame)


def _run(
    now: list[float], pub: MemoryPublisher, extractor: ForegroundExtractor, frames: int, **kw: Any
) -> Counter[str]:
    """Run an agent on a :class:`_LiveCamera` until it captured ``frames`` frames."""
    agent = CameraAgent(
        default_site(), "cam0", lambda: _LiveCamera(now), pub, extractor=extractor, **kw
    )
    return agent.run(max_frames=frames)


def test_a_live_source_over_max_fps_skips_frames_instead_of_falling_behind(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    now = [0.0]
    monkeypatch.setattr(
        agent_module, "RateLimiter", functools.partial(RateLimiter, clock=lambda: now[0])
    )
    slept: list[float] = []
    extractor = _Recording()
    pub = MemoryPublisher()
    c = _run(
        now,
        pub,
        extractor,
        6,
        max_fps=10.0,
        clock_ms=lambda: round(now[0] * 1000),
        sleep=slept.append,
    )
    # The camera's newest frames, about every 6th (10 of its 60 per second), and no waits
    # between reads, which would have made the stream queue ever staler frames.
    assert extractor.seen == [0, 5, 11, 17, 23, 29]
    assert slept == []
    assert c["captured"] == 6 and c["published"] == 6 and c["skipped"] == 24
    ts = [codec.decode_fg(p).t for _, p in pub.sent]
    assert ts == [round(k * 1000 / CAMERA_FPS) for k in extractor.seen]


def test_a_camera_at_the_cap_loses_no_frame_to_jitter() -> None:
    now = [0.0]
    lim = RateLimiter(15.0, clock=lambda: now[0])
    kept = 0
    for k in range(150):
        now[0] = k / 15 + (0.004 if k % 2 else -0.004)  # ±4 ms around 15 fps
        kept += lim.due()
    assert kept == 150


def test_masks_read_in_the_same_millisecond_get_distinct_increasing_t() -> None:
    clock = iter([5_000] * 6 + [4_990, 5_007, 1_000, 1_000])
    pub = MemoryPublisher()
    extractor = ForegroundExtractor(learning_frames=0)
    _run([0.0], pub, extractor, 10, clock_ms=lambda: next(clock), sleep=lambda s: None)
    ts = [codec.decode_fg(p).t for _, p in pub.sent]
    # rgbw-serve drops a second mask of the same camera and t as a duplicate; a step back
    # of seconds (the clock set back) is left for rgbw-serve to take as a clock step.
    assert ts == [5_000, 5_001, 5_002, 5_003, 5_004, 5_005, 5_006, 5_007, 1_000, 1_001]


@pytest.fixture
def site_file(tmp_path: Path) -> Path:
    path = tmp_path / "site.json"
    path.write_text(default_site().to_json(), encoding="utf-8")
    return path


@pytest.mark.parametrize("rate", ["1001", "inf", "0"])
def test_max_fps_beyond_the_ms_stamps_is_refused_before_zenoh(
    site_file: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    rate: str,
) -> None:
    def no_zenoh(*a: object) -> NoReturn:
        raise AssertionError("the Zenoh session must not be opened")

    monkeypatch.setattr(camera_cli, "open_session", no_zenoh)
    argv = ["camera", "--site", str(site_file), "--camera", "cam0", "--source", "0"]
    assert main([*argv, "--max-fps", rate]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "rgbw camera: error: --max-fps: expected a rate above 0 and at most 1000 frames/s "
        f"(masks are stamped in ms), got {float(rate):g}"
    ]


def test_the_final_counters_say_that_the_source_never_opened(
    site_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["camera", "--site", str(site_file), "--camera", "cam0"]
    argv += ["--source", "/dev/qa-no-such-camera", "--no-multicast-scouting"]
    args = build_parser().parse_args([*argv, "--listen", f"tcp/127.0.0.1:{free_port()}"])
    stop = threading.Event()
    threading.Timer(0.3, stop.set).start()
    assert args.func(args, stop) == 0
    out = capsys.readouterr().out
    assert "captured 0, published 0" in out and "open failures 1" in out, out
