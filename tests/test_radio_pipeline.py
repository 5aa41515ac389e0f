"""The W pipeline: ring images per frame, robust input, and the W-only methods."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest

from rgbw_service.errors import InputError
from rgbw_service.radio.methods import STEPS, FingerprintLocalizer, WOnlyLocalizer
from rgbw_service.radio.model import ModelParams, RadioModel, fit_model
from rgbw_service.radio.pipeline import WPipeline
from rgbw_service.radio.synthetic import synthetic_walk, to_rss_samples
from rgbw_service.site.default import default_site
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire.codec import RssSample

MASK = np.zeros((4, 4), dtype=bool)


@lru_cache(maxsize=1)
def _fitted() -> tuple[Site, RadioModel]:
    site = default_site()
    return site, fit_model(
        site,
        synthetic_walk(site, seconds=120, seed=1),
        ModelParams(svc_grid=False, max_train=500, lags=3),
    )


def _frames(samples: list[RssSample], fps: float = 5.0) -> list[FrameBundle]:
    t0, t1 = samples[0].t, samples[-1].t
    out = []
    for t in np.arange(t0 + 1000, t1, 1000 / fps).astype(int):
        win = tuple(s for s in samples if t - 1000 < s.t <= t)
        out.append(FrameBundle(int(t), "cam0", MASK, win))
    return out


def test_frame_output_shapes_and_sum() -> None:
    site, model = _fitted()
    walk = synthetic_walk(site, seconds=12, devices=3, seed=5)
    pipe = WPipeline(site, model)
    for fb in _frames(to_rss_samples(walk))[:10]:
        fw = pipe.process(fb)
        assert [d.device for d in fw.devices] == list(fb.devices)
        assert fw.image.dtype == np.float32 and fw.image.shape == (80, 80)
        total = sum(
            (d.image.astype(np.float32) for d in fw.devices), np.zeros((80, 80), np.float32)
        )
        assert np.array_equal(fw.image, total)
        for d in fw.devices:
            assert d.image.dtype == np.uint8 and int(d.image.max()) <= len(d.rings)
            assert (d.position is None) == (d.error_m is None)


@pytest.mark.parametrize("step", STEPS)
def test_every_fig8_step_localizes_a_synthetic_walk(step: str) -> None:
    site, model = _fitted()
    walk = synthetic_walk(site, seconds=30, seed=9)
    samples = to_rss_samples(walk)
    loc = WOnlyLocalizer(site, None if step == "closed-trilateration" else model, step)  # type: ignore[arg-type]
    errs = []
    for fb in _frames(samples):
        pos = loc.positions(fb)
        if "dev0" in pos:
            k = int(np.argmin(np.abs(walk.t - fb.t)))
            errs.append(float(np.hypot(*(np.array(pos["dev0"]) - walk.xy[k]))))
    assert len(errs) > 50
    # closed-form radii ignore the antennas' height: that step is only asked to stay in the room
    assert float(np.median(errs)) < (3.5 if step == "closed-trilateration" else 2.5)


BAD_READINGS = [
    ({"A1": float("nan")}, "reading: non-finite RSS"),
    ({"A1": -130.0}, "reading: RSS out of range"),
    ({"A1": 5.0}, "reading: RSS out of range"),
    ({"A7": -60.0}, "reading: unknown antenna"),
    ({"A1": float("inf")}, "reading: non-finite RSS"),
]


@pytest.mark.parametrize(("rss", "reason"), BAD_READINGS)
def test_bad_readings_are_counted_not_fatal(rss: dict[str, float], reason: str) -> None:
    site, model = _fitted()
    pipe = WPipeline(site, model)
    good = {"A1": -60.0, "A2": -70.0, "A3": -75.0}
    s1 = RssSample(1000, "dev", {**good, **rss})
    fw = pipe.process(FrameBundle(1100, "cam0", MASK, (s1,)))
    assert pipe.counters[reason] == 1
    assert len(fw.devices) == 1 and len(fw.devices[0].rings) >= 2


def test_device_with_too_few_antennas_is_listed_without_position() -> None:
    site, model = _fitted()
    pipe = WPipeline(site, model)
    only_bad = RssSample(1000, "ghost", {"A1": float("nan")})
    one = RssSample(1000, "lonely", {"A2": -65.0})
    fw = pipe.process(FrameBundle(1100, "cam0", MASK, (only_bad, one)))
    assert [d.device for d in fw.devices] == ["ghost", "lonely"]
    assert all(d.position is None for d in fw.devices)
    assert pipe.counters["sample: no valid reading"] == 1
    assert pipe.counters["device-frame: fewer than 2 clean rings"] == 2
    tri = WOnlyLocalizer(site, None, "closed-trilateration")
    assert tri.localize(FrameBundle(1100, "cam0", MASK, (one,))).shape == (0, 2)


def test_configuration_errors() -> None:
    site, model = _fitted()
    with pytest.raises(InputError, match="model"):
        WPipeline(site, None)
    with pytest.raises(InputError, match="corrected"):
        WPipeline(site, model, correction=False)
    with pytest.raises(InputError, match="antennas"):
        WPipeline(default_site(antennas=3), model)


def test_fingerprinting_localizes() -> None:
    site, model = _fitted()
    walk = synthetic_walk(site, seconds=20, seed=4)
    loc = FingerprintLocalizer(site, model)
    frames = _frames(to_rss_samples(walk))
    out = [loc.localize(fb) for fb in frames]
    assert all(o.shape in ((0, 2), (1, 2)) for o in out)
    assert sum(o.shape[0] for o in out) > 0.9 * len(frames)
    bad = RssSample(frames[0].t, "x", {"A1": math.nan, "A9": -50.0})
    assert loc.localize(FrameBundle(frames[0].t, "cam0", MASK, (bad,))).shape == (0, 2)
    assert loc.counters["reading: unknown antenna"] == 1
