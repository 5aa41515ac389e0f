"""The service computes W once per frame when its localizer is W-only (``ring-only``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from test_radio_equivalence import _fitted, _frames, _recording

from rgbw_service.radio.methods import WOnlyLocalizer
from rgbw_service.radio.pipeline import FrameW, WPipeline
from rgbw_service.serve.engine import SharedW, TrackingEngine, build_engine, model_swapper
from rgbw_service.stream.frames import FrameBundle


class Counting:
    """A W source that counts the frames it computes."""

    def __init__(self, w: WPipeline) -> None:
        self.w, self.calls = w, 0

    def process(self, frame: FrameBundle) -> FrameW:
        self.calls += 1
        return self.w.process(frame)


def test_ring_only_engine_shares_one_w_and_publishes_the_same(tmp_path: Path) -> None:
    site, model = _fitted()
    path = tmp_path / "model.rgbw"
    model.save(path)
    engine = build_engine(site, method="ring-only", model=path)
    assert isinstance(engine, TrackingEngine) and isinstance(engine.localizer, WOnlyLocalizer)
    assert engine.localizer.w is engine.w
    counting = Counting(engine.w.w)
    engine.w.w = counting
    # the former wiring: the localizer and the identity pipeline each with a pipeline
    separate = TrackingEngine(site, WOnlyLocalizer(site, model), SharedW(WPipeline(site, model)))
    frames = _frames(_recording(site, 3))[:200]
    for fb in frames:
        assert engine.process(fb) == separate.process(fb)
    assert counting.calls == len(frames)


def test_self_calibrated_model_swaps_localizer_and_w_together(tmp_path: Path) -> None:
    site, model = _fitted()
    path = tmp_path / "model.rgbw"
    model.save(path)
    engine = build_engine(site, method="ring-only", model=path)
    assert isinstance(engine, TrackingEngine)
    frames = _frames(_recording(site, 4))
    for fb in frames[:20]:
        engine.process(fb)
    old = engine.w.w
    model_swapper(site, engine, method="ring-only", directory=tmp_path / "state")(model)
    engine.process(frames[20])
    assert engine.swaps == 1 and engine.w.w is not old
    assert isinstance(engine.localizer, WOnlyLocalizer) and engine.localizer.w is engine.w
    assert (tmp_path / "state" / "selfcal-1.rgbw").exists()
    fw = engine.w.last
    assert isinstance(fw, FrameW) and fw.t == frames[20].t


def test_trilateration_keeps_its_own_w() -> None:
    site, model = _fitted()
    loc = WOnlyLocalizer(site, None, "closed-trilateration")
    assert not loc.shares_w() and loc.pipeline is not None
    shared = WOnlyLocalizer(site, model).with_w_source(SharedW(WPipeline(site, model)))
    assert shared.pipeline is None and isinstance(shared.counters, dict)
    assert np.asarray(shared.localize(_frames(_recording(site, 3))[30])).shape[1] == 2
