"""A sparse RGB-W localizer (``cascade``) and the identity pipeline share one W per frame in the
service's engine, and it publishes exactly what the former wiring (two pipelines) published."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_radio_shared_w import Counting

from rgbw_service.evaluation import iter_frames
from rgbw_service.localize.localizer import SparseLocalizer
from rgbw_service.methods.registry import build
from rgbw_service.radio.model import load_model
from rgbw_service.radio.pipeline import FrameW, WPipeline
from rgbw_service.recording.reader import Recording
from rgbw_service.serve.engine import (
    SharedW,
    TrackingEngine,
    _sharing_w,
    build_engine,
    model_swapper,
)
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.track.evaluate import identity_for

DATA = Path(__file__).parent / "data" / "golden_scene"


def _frames(n: int) -> list[FrameBundle]:
    return list(iter_frames(Recording(DATA / "recording")))[:n]


@pytest.mark.parametrize(
    "method", ["cascade", pytest.param("rgbw-complete", marks=pytest.mark.slow)]
)
def test_cascade_engine_shares_one_w_and_publishes_the_same(method: str) -> None:
    site = Recording(DATA / "recording").site
    model = DATA / "model.json"
    engine = build_engine(site, method=method, model=model)
    assert isinstance(engine, TrackingEngine) and isinstance(engine.localizer, SparseLocalizer)
    assert engine.localizer.pipeline is engine.w
    counting = Counting(engine.w.w)
    engine.w.w = counting
    # the former wiring: the localizer with its own pipeline, the identity pipeline another
    separate = TrackingEngine(
        site,
        build(method, site, model),
        SharedW(WPipeline(site, load_model(model, site))),
        params=identity_for(method),  # as build_engine gives it (rgbw-complete's own map)
    )
    frames = _frames(60)
    for fb in frames:
        assert engine.process(fb) == separate.process(fb)
    assert counting.calls == len(frames)


def test_cascade_swaps_localizer_and_w_together(tmp_path: Path) -> None:
    site = Recording(DATA / "recording").site
    model = DATA / "model.json"
    engine = build_engine(site, method="cascade", model=model)
    assert isinstance(engine, TrackingEngine)
    frames = _frames(12)
    for fb in frames[:10]:
        engine.process(fb)
    old = engine.w.w
    model_swapper(site, engine, method="cascade", directory=tmp_path / "state")(
        load_model(model, site)
    )
    engine.process(frames[10])
    assert engine.swaps == 1 and engine.w.w is not old
    assert isinstance(engine.localizer, SparseLocalizer) and engine.localizer.pipeline is engine.w
    fw = engine.w.last
    assert isinstance(fw, FrameW) and fw.t == frames[10].t


def test_a_pipeline_with_other_settings_is_not_shared() -> None:
    site = Recording(DATA / "recording").site
    model = DATA / "model.json"
    loc = build("cascade", site, model)
    assert isinstance(loc, SparseLocalizer)
    loc.pipeline = WPipeline(site, load_model(model, site), aggregate="latest")
    shared = SharedW(WPipeline(site, load_model(model, site)))
    assert _sharing_w(loc, shared) is loc and loc.pipeline is not shared
