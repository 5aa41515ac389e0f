"""The W pipeline's caches and batched centres of mass change no bit of its output.

- ``_centers`` (all changed devices' centres of mass in one pass) against
  :func:`center_of_mass_spread` image by image, on random images and overlap levels;
- the pipeline on whole-dBm RSS (r̂ repeats, so the per-antenna bounds cache and the ring cache
  are hit, and cleared when full) against the device-by-device reference of
  ``test_radio_equivalence``.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_radio_equivalence import ReferenceWPipeline, _assert_same, _fitted, _frames, _recording

from rgbw_service.radio import pipeline as wp
from rgbw_service.radio.pipeline import WPipeline, _centers
from rgbw_service.radio.rings import center_of_mass_spread
from rgbw_service.site.default import default_site
from rgbw_service.site.grid import GroundGrid
from rgbw_service.wire.codec import RssSample


@pytest.mark.parametrize("levels", [1, 2, 3])
def test_batched_centres_equal_one_by_one(levels: int) -> None:
    grid = GroundGrid(default_site().ground)
    rng = np.random.default_rng(levels)
    for _ in range(20):
        n = int(rng.integers(1, 30))
        images = rng.integers(0, int(rng.integers(1, 6)), (n, *grid.shape)).astype(np.uint8)
        images[rng.random(n) < 0.3] //= 3  # some with fewer than two overlapping rings
        ring = rng.random(grid.shape) < 0.05
        images[rng.random(n) < 0.3] *= ring  # some with small intersections
        got = _centers(grid, images, levels)
        assert got == [center_of_mass_spread(grid, im, levels=levels) for im in images]
    assert _centers(grid, np.zeros((0, *grid.shape), dtype=np.uint8), levels) == []


def test_caches_change_nothing_on_whole_dbm(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(wp, "BOUNDS_CACHE", 64)  # small: the caches also start again
    site, model = _fitted()
    samples = [
        RssSample(s.t, s.device, {a: float(np.round(v)) for a, v in s.rss.items()})
        for s in _recording(site, 8)
    ]
    new, ref = WPipeline(site, model), ReferenceWPipeline(site, model)
    rings = 0
    for fb in _frames(samples):
        a = new.process(fb)
        _assert_same(a, ref.process(fb))
        rings += sum(len(d.rings) for d in a.devices)
    assert new.counters == ref.counters
    cached = sum(len(c) for c in new._bounds_cache)
    assert 0 < cached <= 64 * len(site.antenna_ids) and rings > 10 * cached
