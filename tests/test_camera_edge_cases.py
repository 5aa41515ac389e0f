"""The camera agent as a venue operator meets it: bad sources, odd frames, stops during waits."""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path
from typing import NoReturn

import cv2
import numpy as np
import pytest
import zenoh

from rgbw_service.camera.agent import CameraAgent
from rgbw_service.camera.source import OpenCVSource, is_live_spec
from rgbw_service.camera.subtract import ForegroundExtractor
from rgbw_service.cli import camera as camera_cli
from rgbw_service.cli.main import main
from rgbw_service.errors import InputError
from rgbw_service.site.default import default_site
from rgbw_service.transport import ZenohPublisher, build_config, free_port, loopback_settings
from rgbw_service.transport._compat import undeclare
from rgbw_service.transport.publisher import MemoryPublisher
from rgbw_service.wire import keys


class _Frames:
    """A live source that yields copies of one frame."""

    def __init__(self, frame: np.ndarray) -> None:
        self.frame = frame
        self.released = False

    @property
    def is_live(self) -> bool:
        return True

    def read(self) -> np.ndarray | None:
        return self.frame.copy()

    def release(self) -> None:
        self.released = True


def _agent(source: _Frames, **kw: object) -> CameraAgent:
    return CameraAgent(
        default_site(),
        "cam0",
        lambda: source,
        MemoryPublisher(),
        extractor=ForegroundExtractor(learning_frames=2),
        sleep=lambda s: None,
        **kw,  # type: ignore[arg-type]
    )


@pytest.mark.parametrize(
    "frame",
    [
        np.full((240, 320), 90, np.uint8),  # a grayscale (IR) camera
        np.full((240, 320, 1), 90, np.uint8),
        np.full((240, 320, 4), 90, np.uint8),  # BGRA
    ],
    ids=["gray", "gray1", "bgra"],
)
def test_grayscale_and_bgra_frames_give_masks(frame: np.ndarray) -> None:
    pub = MemoryPublisher()
    agent = CameraAgent(
        default_site(),
        "cam0",
        lambda: _Frames(frame),
        pub,
        extractor=ForegroundExtractor(learning_frames=2),
        sleep=lambda s: None,
    )
    c = agent.run(max_frames=5)
    assert c["failed"] == 0 and c["learning"] == 2 and c["published"] == 3


def test_frames_of_another_aspect_ratio_end_the_run_clearly() -> None:
    source = _Frames(np.zeros((720, 1280, 3), np.uint8))  # 16:9 for the site's 160×120 (4:3)
    agent = _agent(source)
    with pytest.raises(InputError, match=r"--source: camera cam0: frame: 1280×720 .*160×120"):
        agent.run(max_frames=5)
    assert source.released and agent.counters["published"] == 0


def test_a_larger_frame_of_the_same_aspect_is_fine() -> None:
    c = _agent(_Frames(np.zeros((480, 640, 3), np.uint8))).run(max_frames=4)
    assert c["published"] == 2 and c["failed"] == 0


def test_a_stop_ends_a_long_back_off_at_once() -> None:
    def never() -> NoReturn:
        raise InputError("--source: OpenCV cannot open '7'")

    agent = CameraAgent(
        default_site(),
        "cam0",
        never,
        MemoryPublisher(),
        backoff_s=(20.0, 30.0),  # default sleep: a wait on the stop event
    )
    th = threading.Thread(target=agent.run, daemon=True)
    th.start()
    time.sleep(0.1)
    t0 = time.monotonic()
    agent.stop_event.set()
    th.join(timeout=5)
    assert not th.is_alive() and time.monotonic() - t0 < 1.0
    assert agent.counters["open_failures"] == 1


def test_device_paths_are_live_sources() -> None:
    assert is_live_spec("/dev/video0") and is_live_spec("0") and is_live_spec("rtsp://h/s")
    assert not is_live_spec("video.avi") and not is_live_spec("/data/v.avi")


@pytest.fixture
def site_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    def no_zenoh(*a: object) -> NoReturn:
        raise AssertionError("the Zenoh session must not be opened")

    monkeypatch.setattr(camera_cli, "open_session", no_zenoh)
    path = tmp_path / "site.json"
    path.write_text(default_site().to_json(), encoding="utf-8")
    return path


def _camera(site: Path, source: str, *extra: str) -> list[str]:
    return ["camera", "--site", str(site), "--camera", "cam0", "--source", source, *extra]


def _video(path: Path, w: int, h: int, frames: int = 3) -> Path:
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, (w, h))
    for _ in range(frames):
        vw.write(np.zeros((h, w, 3), np.uint8))
    vw.release()
    return path


@pytest.mark.parametrize(
    ("source", "extra", "message"),
    [
        (
            "missing.avi",
            (),
            "--source: expected a video file, .* got '.*missing.avi': no such file",
        ),
        ("0", ("--loop",), "--loop: applies to a video file only; --source '0' is a live source"),
        ("notvideo.avi", (), "--source: OpenCV cannot open '.*notvideo.avi'"),
        ("wide.avi", (), "--source: camera cam0: frame: 1280×720 pixels"),
    ],
    ids=["missing", "loop-live", "not-a-video", "aspect"],
)
def test_bad_sources_exit_2_before_zenoh(
    site_file: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    source: str,
    extra: tuple[str, ...],
    message: str,
) -> None:
    (tmp_path / "notvideo.avi").write_text("not a video", encoding="utf-8")
    _video(tmp_path / "wide.avi", 1280, 720)
    if source.endswith(".avi"):
        source = str(tmp_path / source)
    assert main(_camera(site_file, source, *extra)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rgbw camera: error: "), err
    assert re.search(message, err[0]), err


def test_a_good_file_passes_the_check(tmp_path: Path) -> None:
    ex = ForegroundExtractor()
    camera_cli.check_file_source(str(_video(tmp_path / "v.avi", 320, 240)), ex, "cam0")
    assert OpenCVSource(str(tmp_path / "v.avi")).is_live is False


class _Matching(MemoryPublisher):
    """Subscribers come and go: ``matching`` answers from a script, one answer per put."""

    def __init__(self, answers: list[bool]) -> None:
        super().__init__()
        self.answers = answers

    def matching(self, key: str) -> bool | None:
        return self.answers[len(self.sent) - 1]


def _matching_agent(pub: _Matching) -> CameraAgent:
    """An agent on black frames that publishes to ``pub`` without waiting."""
    return CameraAgent(
        default_site(),
        "cam0",
        lambda: _Frames(np.zeros((240, 320, 3), np.uint8)),
        pub,
        extractor=ForegroundExtractor(learning_frames=0),
        sleep=lambda s: None,
    )


def test_masks_no_subscriber_matches_are_counted_and_logged(
    caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    import rgbw_service.camera.agent as agent_module

    monkeypatch.setattr(agent_module, "MATCHING_GRACE_S", 0.0)  # trust the status at once
    pub = _Matching([True, False, False, False, True, True])
    agent = _matching_agent(pub)
    with caplog.at_level("WARNING", logger="rgbw_service.camera.agent"):
        c = agent.run(max_frames=6)
    assert c["published"] == 6 and c["unmatched"] == 3
    msgs = [r.getMessage() for r in caplog.records]
    assert len(msgs) == 2, msgs
    assert "no subscriber matches rgbw/lab/cam/cam0/fg" in msgs[0]
    assert "again, after 3 undelivered mask(s)" in msgs[1]


def test_zenoh_publisher_tells_whether_a_subscriber_matches() -> None:
    port = free_port()
    with (
        zenoh.open(build_config(loopback_settings(listen=port))) as a,
        zenoh.open(build_config(loopback_settings(connect=[port]))) as b,
        ZenohPublisher(a) as pub,
    ):
        key = keys.fg("lab", "cam0")
        assert pub.matching(key) is None
        pub.put(key, b"\x80")
        assert pub.matching(key) is False
        sub = b.declare_subscriber(key, lambda s: None)
        deadline = time.monotonic() + 5
        while not pub.matching(key) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert pub.matching(key) is True
        undeclare(sub)


def test_no_mask_is_counted_unmatched_while_the_publisher_is_new() -> None:
    """Right after the first put Zenoh has not yet told the new publisher about the
    subscribers: within MATCHING_GRACE_S a 'no match' is not trusted (nor logged)."""
    pub = _Matching([False, False, False])
    agent = _matching_agent(pub)
    c = agent.run(max_frames=3)  # well within the grace
    assert c["published"] == 3 and c["unmatched"] == 0
