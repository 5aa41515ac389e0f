"""``rgbw experiment wradius``: the radio payload's error_m checked against the phones' true
positions on simulated scenes (arguments refused before any simulation; a small run)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from rgbw_service.cli.main import main


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--seeds", "500"], r"--seeds: \[500\] were used for tuning"),
        (["--also", "0"], "--also: expected a positive radius, metres, got 0.0"),
        (["--also", "2.2", "--also", "2.2"], "--also: expected distinct values"),
        (["--crowd", "nope=1"], "--crowd"),
        (["--people", "0"], "--people"),
        (["--calib-seconds", "-5"], "--calib-seconds"),
    ],
)
def test_bad_arguments_are_refused_before_any_scene(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str
) -> None:
    argv = ["experiment", "wradius", "--workdir", str(tmp_path / "w"), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "rgbw experiment wradius: error:" in err and re.search(message, err), err
    assert not any((tmp_path / "w").glob("calib-*"))  # nothing simulated


def test_a_small_run_measures_the_radius_and_its_coverage(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["experiment", "wradius", "--people", "2", "--seeds", "1000", "--seconds", "4"]
    argv += ["--calib-seconds", "60", "--also", "2.2", "--workdir", str(tmp_path), "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    [row] = out["rows"]
    [seed] = row["seeds"]
    assert (row["people"], seed["seed"], out["default_radius_m"]) == (2, 1000, 3.5)
    assert row["samples"] == seed["samples"] > 10  # two phones, 4 s, ~3.5 samples/s each
    assert 0 < row["median_m"] <= row["q95_m"] < 8
    assert 2.0 < seed["radius_m"] < 6.0  # the site's K-fold radius, metres
    for share in (row["within_radius"], row["within_default"], row["within_also"]["2.2"]):
        assert 0.0 <= share <= 1.0
    assert row["within_also"]["2.2"] <= row["within_radius"]  # 2.2 m < the site's radius
    assert (tmp_path / "model-indoor-51000-radius.rgbw").is_file()  # cached for a rerun
    assert main([*argv[:-1]]) == 0  # the table, from the cache
    table = capsys.readouterr().out
    assert "W-only position radius" in table and "within 2.2 m" in table
