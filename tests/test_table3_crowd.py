"""``rgbw experiment table3 --crowd NAME=VALUE`` and the crowd statistics of its rows."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rgbw_service.errors import InputError
from rgbw_service.evaluation.crowd import crowd_stats
from rgbw_service.experiments.tracking import add_arguments, crowd_overrides, run_table3
from rgbw_service.recording.reader import TruthFrame


def _frame(t: int, people: list[int], xy: list[tuple[float, float]]) -> TruthFrame:
    return TruthFrame(t, np.array(people), np.array(xy, dtype=float), (None,) * len(people))


def test_spacing_and_speed_of_known_frames() -> None:
    # three people on a line 1 m and 2 m apart; person 0 carries two phones (listed twice)
    # and walks at 1 m/s along y, the others stand
    a = [_frame(0, [0, 0, 1, 2], [(0, 0), (0, 0), (1, 0), (3, 0)])]
    a.append(_frame(100, [0, 0, 1, 2], [(0, 0.1), (0, 0.1), (1, 0), (3, 0)]))
    s = crowd_stats([a])
    assert s.spacings == 6  # one per person and frame: the second phone adds nothing
    assert s.spacing_median == pytest.approx(1.0, abs=0.01)
    assert s.spacing_p90 == pytest.approx(2.0, abs=0.01)
    assert s.speeds == 3 and s.moving_speed_median == pytest.approx(1.0)
    assert s.standing_share == pytest.approx(2 / 3)


def test_scenes_are_not_joined() -> None:
    # the same person id in two scenes that both start at t = 0: no speed across them
    one = [_frame(0, [5], [(0, 0)]), _frame(100, [5], [(0.1, 0)])]
    two = [_frame(0, [5], [(4, 4)]), _frame(100, [5], [(4, 4.1)])]
    s = crowd_stats([one, two])
    assert s.speeds == 2 and s.moving_speed_median == pytest.approx(1.0)
    assert math.isnan(s.spacing_median)  # nobody had a neighbour


@pytest.mark.parametrize(
    ("item", "message"),
    [
        ("repulse=6", "NAME one of .*repulse_a"),
        ("repulse_a", "NAME=VALUE"),
        ("repulse_a=strong", "expected a number, got 'strong'"),
        ("density=9", "--crowd density: .*less than or equal to 3"),
        ("speed_min=2", "speed_min .* must not exceed speed_max"),
    ],
)
def test_bad_crowd_overrides_name_the_field(item: str, message: str) -> None:
    with pytest.raises(InputError, match=message):
        crowd_overrides("indoor", [item])


def _table3(workdir: Path, seconds: str, *extra: str) -> dict[str, Any]:
    """table3 with noisy truth on one 4-person scene of held-out seed 1000."""
    p = argparse.ArgumentParser()
    add_arguments(p)
    base = ["--people", "4", "--seeds", "1000", "--seconds", seconds, "--calib-seconds", "30"]
    base += ["--detector", "noisy-truth", "--workdir", str(workdir)]
    return run_table3(p.parse_args(base + list(extra)))


def test_table3_simulates_the_overridden_crowd(tmp_path: Path) -> None:
    dense = _table3(tmp_path, "4")
    spread = _table3(tmp_path, "4", "--crowd", "repulse_a=20", "--crowd", "repulse_b=1")
    assert dense["crowd_overrides"] == {}
    assert spread["crowd_overrides"] == {"repulse_a": 20.0, "repulse_b": 1.0}
    assert (tmp_path / "scene-indoor-4-1000-4s-repulse_a20-repulse_b1").is_dir()
    a, b = dense["rows"][0]["crowd"], spread["rows"][0]["crowd"]
    assert a["spacings"] > 0 and b["spacings"] > 0
    # a stronger, longer-ranged repulsion keeps people further apart
    assert b["spacing_median"] > a["spacing_median"] + 0.2


@pytest.mark.parametrize(
    ("detector", "message"),
    [
        ("bogus", r"--detector: unknown method 'bogus'"),
        ("noisy-truth:0.1:3", r"--detector noisy-truth:0\.1:3: MISS: expected a miss share"),
        # both bad values, one line each (only the first used to be said)
        ("noisy-truth:-1:2", r"SD: expected a finite noise sd .* got -1\n.*MISS: .* got 2$"),
    ],
)
def test_table3_refuses_a_bad_detector_before_simulating(
    tmp_path: Path, detector: str, message: str
) -> None:
    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args(["--detector", detector, "--workdir", str(tmp_path / "w")])
    with pytest.raises(InputError, match=message):
        run_table3(args)
    assert not (tmp_path / "w").exists()  # nothing was simulated


def test_table3_with_phones_outside_the_area(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--outsiders N``: the same crowd plus N phones nobody in view carries; the rows say how
    often each method put such a phone on a person, and the accuracy is still over the carried."""
    from rgbw_service.experiments.table3_text import print_table3

    none, some = _table3(tmp_path, "6"), _table3(tmp_path, "6", "--outsiders", "6")
    assert none["outsiders"] == 0 and some["outsiders"] == 6
    assert (tmp_path / "scene-indoor-4-1000-6s-outsiders6").is_dir()
    r0, r1 = none["rows"][0], some["rows"][0]
    for m in ("greedy", "hungarian", "temporal"):
        assert math.isnan(r0[f"{m}_uncarried_on_person"])  # no such phone: nothing to say
        assert 0.0 <= r1[f"{m}_uncarried_on_person"] <= 1.0
        seed0, seed1 = r0["seeds"][0][m], r1["seeds"][0][m]
        assert seed0["uncarried_anchors"] == 0 and seed1["uncarried_anchors"] > 20
        assert seed1["devices"] == seed0["devices"] + 6
    # greedy gives every phone a person while people are left: most of the outsiders' anchors
    assert r1["greedy_uncarried_on_person"] > 0.3
    print_table3(some)
    assert "6 phones outside the area; their anchors put on a person" in capsys.readouterr().out


def test_table3_says_how_near_the_answers_are(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Each row gives, per method and for the W-only positions, the share of the pairs after
    10 s whose answer lies within 1 m of the carrier; with noisy truth temporal's is high."""
    from rgbw_service.experiments.table3_text import print_table3

    out = _table3(tmp_path, "16")
    r = out["rows"][0]
    for m in ("greedy", "hungarian", "temporal"):
        # a right answer is a track matched to the carrier within 1 m: "within" is at least it
        assert r[f"{m}_accuracy_after_10s"] <= r[f"{m}_within_1m_after_10s"] <= 1.0
    assert 0.0 <= r["w_only_within_1m_after_10s"] < r["temporal_within_1m_after_10s"]
    print_table3(out)
    assert "device within 1 m of its carrier after 10 s" in capsys.readouterr().out


def test_uncarried_on_person_counts_only_the_phones_nobody_carries() -> None:
    from rgbw_service.evaluation.identity import AnchorAssignment, uncarried_on_person

    anchors = [
        AnchorAssignment(0, ("mine", "out1"), {"mine": 3, "out1": 5}),
        AnchorAssignment(100, ("out1", "out2"), {"out1": None}),
        AnchorAssignment(200, ("out2",), {"out2": 4}),
    ]
    share, pairs = uncarried_on_person(anchors, {"mine": 3})
    assert pairs == 4 and share == pytest.approx(2 / 4)  # out1 at 0 and out2 at 200
    share, pairs = uncarried_on_person(anchors[:1], {"mine": 3, "out1": 5})
    assert pairs == 0 and math.isnan(share)
