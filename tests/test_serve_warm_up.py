"""The daemon's warm-up runs a throwaway engine on synthetic frames before it is announced."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from rgbw_service.recording.reader import Recording
from rgbw_service.serve.engine import LocalizerEngine, TrackingEngine, build_engine, warm_up
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire.codec import PersonOut

DATA = Path(__file__).parent / "data" / "golden_scene"


class Recorder:
    """An engine that keeps the frames it is given."""

    def __init__(self) -> None:
        self.frames: list[FrameBundle] = []

    def process(self, frame: FrameBundle) -> list[PersonOut]:
        self.frames.append(frame)
        return []


def test_warm_up_runs_a_fresh_engine_on_frames_of_the_camera() -> None:
    site = Recording(DATA / "recording").site
    made: list[Recorder] = []

    def make() -> LocalizerEngine | TrackingEngine:
        made.append(Recorder())
        return made[-1]  # type: ignore[return-value]

    spent = warm_up(make, site, frames=8)
    assert spent >= 0 and len(made) == 1
    frames = made[0].frames
    cam = site.camera(None)
    assert len(frames) == 8 and all(f.camera == cam.id for f in frames)
    assert all(f.mask.shape == (cam.height, cam.width) and f.mask.any() for f in frames)
    assert [len(f.rss) > 0 for f in frames] == [True, False] * 4  # with and without devices
    assert all(s.t <= f.t for f in frames for s in f.rss)
    assert [f.t for f in frames] == sorted(f.t for f in frames)


def test_warm_up_of_the_cascade_leaves_the_daemons_engine_untouched() -> None:
    site = Recording(DATA / "recording").site
    model = DATA / "model.json"
    engine = build_engine(site, method="cascade", model=model)
    assert isinstance(engine, TrackingEngine)
    warm_up(lambda: build_engine(site, method="cascade", model=model), site)
    assert engine.w.last is None and engine.swaps == 0


def test_warm_up_reaches_the_least_squares_end_point_of_o_lasso(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Its solver is compiled on first use (≈ 20 s with a cold numba cache): in the warm-up,
    not in the daemon's first busy frame (a live test timed out on it)."""
    from rgbw_service.localize.solvers import end_point

    calls: list[int] = []
    real = end_point.nonneg_least_squares

    def counted(problem: Any, **kw: Any) -> Any:
        calls.append(problem.n_atoms)
        return real(problem, **kw)

    monkeypatch.setattr(end_point, "nonneg_least_squares", counted)
    site = Recording(DATA / "recording").site
    warm_up(lambda: build_engine(site, method="o-lasso", model=None), site)
    assert calls
