"""``rgbw bench track`` runs with both parameter sets (timings are not asserted: shared CI)."""

from __future__ import annotations

import pytest

from rgbw_service.bench.track import run_bench


@pytest.mark.parametrize("params", ["clean", "localizer"])
def test_bench_track_runs(params: str) -> None:
    res = run_bench(people=3, devices=5, frames=45, seed=0, params=params)
    assert res["params"] == params
    assert res["frames"] == 15  # 30 warm-up frames are not timed
    assert isinstance(res["ms_per_frame_median"], float) and res["ms_per_frame_median"] > 0
