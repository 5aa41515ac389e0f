"""The simulated RGB video: determinism, alignment with the recording, and video → agent → masks."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from rgbw_service.camera.agent import CameraAgent
from rgbw_service.camera.source import OpenCVSource
from rgbw_service.camera.subtract import ForegroundExtractor
from rgbw_service.cli.main import main
from rgbw_service.errors import InputError
from rgbw_service.sim import (
    EPOCH_MS,
    SimConfig,
    VideoFrame,
    VideoParams,
    clean_masks,
    render_video,
    video_frames,
    write_video,
)
from rgbw_service.site.default import default_site
from rgbw_service.transport.publisher import MemoryPublisher
from rgbw_service.wire import codec

LEAD = 30  # lead-in frames = the agent's learning frames: mask j ↔ recording frame j


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_frames_are_deterministic_and_aligned_with_clean_masks() -> None:
    cfg = SimConfig(seconds=0.6, seed=5)
    a = list(video_frames(cfg, lead_in=2))
    b = list(video_frames(cfg, lead_in=2))
    other = list(video_frames(cfg.model_copy(update={"seed": 6}), lead_in=2))
    assert len(a) == 2 + cfg.n_frames
    assert all(np.array_equal(x.image, y.image) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[-1].image, other[-1].image)
    assert [f.index for f in a] == list(range(len(a)))
    assert [f.frame for f in a] == list(range(-2, cfg.n_frames))
    assert [f.t for f in a] == [cfg.frame_time(k) for k in range(-2, cfg.n_frames)]
    assert a[1].t < EPOCH_MS == a[2].t
    for f in a:
        assert f.image.shape == (480, 640, 3) and f.image.dtype == np.uint8
        assert f.silhouette.shape == f.coverage.shape == (120, 160)
    # the lead-in shows the empty room: no people, and the room only changes by noise
    assert not a[0].silhouette.any() and not a[0].coverage.any()
    diff = np.abs(a[0].image.astype(int) - a[1].image.astype(int))
    assert diff.mean() < 8.0
    # the true silhouettes are exactly clean_masks' frames (same people, same poses)
    clean = list(clean_masks(cfg))
    assert all(np.array_equal(f.silhouette, c.mask) for f, c in zip(a[2:], clean, strict=True))
    assert all(f.silhouette.any() for f in a[2:])
    # and the drawn bodies cover them (clean_masks is ~½ px fatter on every side)
    for f in a[2:]:
        drawn = f.coverage >= 0.5
        assert (drawn & ~f.silhouette).sum() <= 0.02 * drawn.sum()
        assert 0.6 < iou(drawn, f.silhouette) < 0.95


def test_lighting_noise_is_present() -> None:
    """The empty room is not static: sensor noise and a global brightness drift."""
    cfg = SimConfig(seconds=0.1, seed=2)
    frames = [f.image.astype(float) for f in video_frames(cfg, lead_in=45, scale=1)][:45]
    stack = np.stack(frames)
    assert 1.0 < float(np.median(stack.std(axis=0))) < 12.0  # per-pixel temporal noise
    means = stack.mean(axis=(1, 2, 3))
    assert (means.max() - means.min()) / means.mean() > 0.01  # drift and flicker
    quiet = VideoParams(read_noise=0.0, shot_noise=0.0, drift=0.0, wander=0.0, flicker=0.0)
    still = np.stack(
        [f.image.astype(float) for f in video_frames(cfg, lead_in=3, scale=1, params=quiet)][:3]
    )
    assert float(still.std(axis=0).max()) == 0.0


def test_file_bytes_frame_count_size_and_scale(tmp_path: Path) -> None:
    cfg = SimConfig(seconds=0.5, seed=3)
    a = render_video(cfg, tmp_path / "a.avi", lead_in=3, scale=2)
    b = render_video(cfg, tmp_path / "b.avi", lead_in=3, scale=2)
    assert a.read_bytes() == b.read_bytes()
    cap = cv2.VideoCapture(str(a))
    images = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        images.append(img)
    fps = cap.get(cv2.CAP_PROP_FPS)
    cap.release()
    assert len(images) == 3 + cfg.n_frames and fps == pytest.approx(cfg.fps)
    assert all(img.shape == (240, 320, 3) for img in images)
    # MJPG is lossy but close to the rendered frames
    frames = list(video_frames(cfg, lead_in=3, scale=2))
    err = [
        np.abs(i.astype(int) - f.image.astype(int)).mean()
        for i, f in zip(images, frames, strict=True)
    ]
    assert max(err) < 4.0
    with pytest.raises(InputError, match="scale"):
        next(video_frames(cfg, scale=0))
    with pytest.raises(InputError, match="lead_in"):
        next(video_frames(cfg, lead_in=-1))
    with pytest.raises(InputError, match="at least one frame"):
        write_video(iter(()), tmp_path / "none.avi", fps=15.0)


def test_cli_writes_the_video_beside_an_unchanged_recording(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plain, with_video = tmp_path / "plain", tmp_path / "rec"
    common = ["simulate", "--seconds", "0.4", "--seed", "9"]
    assert main([*common, "-o", str(plain)]) == 0
    video = with_video / "video.avi"
    argv = [*common, "-o", str(with_video), "--video", str(video), "--video-scale", "1"]
    assert main([*argv, "--video-lead-in", "4"]) == 0
    for name in ("stream.msgpack", "truth.csv", "site.json", "meta.json"):
        assert (plain / name).read_bytes() == (with_video / name).read_bytes(), name
    cap = cv2.VideoCapture(str(video))
    assert cap.get(cv2.CAP_PROP_FRAME_COUNT) == 4 + SimConfig(seconds=0.4).n_frames
    assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (160, 120)
    cap.release()
    bad = tmp_path / "bad"
    other = tmp_path / "other.avi"  # (the existing video would be refused without --force)
    assert main([*common, "-o", str(bad), "--video", str(other), "--video-scale", "0"]) == 2
    assert "--video-scale" in capsys.readouterr().err and not bad.exists() and not other.exists()


def _kept(frames: Iterator[VideoFrame], keep: list[VideoFrame]) -> Iterator[VideoFrame]:
    """Pass frames through, keeping their truth (not the images) for the comparison."""
    for f in frames:
        keep.append(
            VideoFrame(
                f.index, f.frame, f.t, np.zeros((0, 0, 3), np.uint8), f.silhouette, f.coverage
            )
        )
        yield f


# Mean per-frame IoU of the agent's masks against clean_masks, measured with the defaults of
# VideoParams and ForegroundExtractor (MOG2, learning_frames 30), 4 s at 15 fps, 10 people,
# indoor, scale 4 (docs/simulator.md, "RGB video"; seeds 0–4 gave 0.832, 0.846, 0.807, 0.697,
# 0.832). Seed 3 is the hardest: its grey and beige clothes in front of the pale walls are
# taken for shadows by MOG2. The floors sit 0.04 below the measurements.
MEASURED = {1: (0.846, 0.872), 3: (0.697, 0.784)}  # seed: (vs clean_masks, vs drawn coverage)


@pytest.mark.parametrize("seed", sorted(MEASURED))
def test_video_to_agent_masks_match_the_true_silhouettes(tmp_path: Path, seed: int) -> None:
    cfg = SimConfig(seconds=4.0, fps=15.0, seed=seed)
    truth: list[VideoFrame] = []
    path = write_video(_kept(video_frames(cfg, lead_in=LEAD), truth), tmp_path / "v.avi", fps=15)
    pub = MemoryPublisher()
    agent = CameraAgent(
        default_site(),
        "cam0",
        lambda: OpenCVSource(str(path)),
        pub,
        extractor=ForegroundExtractor(learning_frames=LEAD),
        sleep=lambda s: None,
    )
    counters = agent.run()
    assert counters["captured"] == LEAD + cfg.n_frames and counters["learning"] == LEAD
    assert counters["published"] == cfg.n_frames and counters["failed"] == 0
    masks = [codec.decode_fg(p).mask for _, p in pub.sent]
    clean = [c.mask for c in clean_masks(cfg)]
    assert all(np.array_equal(c, f.silhouette) for c, f in zip(clean, truth[LEAD:], strict=True))
    scores = [iou(m, c) for m, c in zip(masks, clean, strict=True)]
    drawn = [iou(m, f.coverage >= 0.5) for m, f in zip(masks, truth[LEAD:], strict=True)]
    vs_clean, vs_drawn = MEASURED[seed]
    assert np.mean(scores) > vs_clean - 0.04, np.round(scores, 3)
    assert np.mean(drawn) > vs_drawn - 0.04, np.round(drawn, 3)
    assert min(scores) > 0.45  # no frame lost entirely (a brightness step can cost a few)
    # the masks belong to their own frames: eight frames apart (≈ 0.5 m of walking) is worse
    shifted = [iou(m, c) for m, c in zip(masks[8:], clean, strict=False)]
    assert np.mean(shifted) < np.mean(scores) - 0.1
