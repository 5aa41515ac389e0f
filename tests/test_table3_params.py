"""``rgbw experiment table3 --param NAME=VALUE``: overrides of the temporal parameters."""

from __future__ import annotations

import pytest

from rgbw_service.errors import InputError
from rgbw_service.track.evaluate import with_overrides
from rgbw_service.track.pipeline import CLEAN_IDENTITY, LOCALIZER_IDENTITY


def test_overrides_change_only_the_named_fields() -> None:
    p = with_overrides(LOCALIZER_IDENTITY, ["memory_s=5", "active_ms=2000"])
    assert p.memory_s == 5.0 and p.active_ms == 2000 and isinstance(p.active_ms, int)
    assert p.position_weight == LOCALIZER_IDENTITY.position_weight
    assert with_overrides(CLEAN_IDENTITY, []) == CLEAN_IDENTITY


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("memory=5", "NAME one of"),
        ("memory_s", "NAME=VALUE"),
        ("memory_s=five", "expected a number, got 'five'"),
        ("active_ms=1.5", "expected an integer, got '1.5'"),
        ("memory_s=-1", "memory_s: expected a positive value"),
    ],
)
def test_bad_overrides_name_the_field(item: str, message: str) -> None:
    with pytest.raises(InputError, match=message):
        with_overrides(CLEAN_IDENTITY, [item])


def test_same_track_runs_end_at_a_change_a_gap_and_the_end() -> None:
    from rgbw_service.track.evaluate import same_track_runs, same_track_summary
    from rgbw_service.track.pipeline import IdentityRun

    run = IdentityRun()
    # person 1: track 7 for 0–200 ms, then track 8 (a swap) to the end at 400 ms;
    # person 2: track 9 at 0–100 ms, untracked at 200, track 9 again at 300–400 ms
    run.owners = [
        (0, {1: 7, 2: 9}),
        (100, {1: 7, 2: 9}),
        (200, {1: 8}),
        (300, {1: 8, 2: 9}),
        (400, {1: 8, 2: 9}),
    ]
    assert sorted(same_track_runs(run)) == [0.1, 0.2, 0.2, 0.2]
    s = same_track_summary([1.0, 3.0])
    assert s["same_track_s"] == 2.0 and s["same_track_weighted_s"] == 2.5
