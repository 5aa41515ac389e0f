"""``rgbw calibrate`` and the W-only methods of ``rgbw eval`` on small simulated recordings."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rgbw_service.cli.main import main
from rgbw_service.methods import registry
from rgbw_service.sim import SimConfig, simulate


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    root = tmp_path_factory.mktemp("radio-cli")
    cal = simulate(SimConfig(calibration=True, seconds=60.0, seed=101), root / "cal")
    crowd = simulate(SimConfig(people=4, seconds=4.0, seed=102), root / "crowd")
    model = root / "radio.model"
    assert main(["calibrate", str(cal), "-o", str(model), "--no-grid", "--lags", "2"]) == 0
    return cal, crowd, model


def test_methods_are_registered() -> None:
    methods = registry.available()
    for name in ("trilateration", "fingerprinting", "ring-only"):
        assert methods[name].family == "W only"
    assert not methods["trilateration"].needs_model and methods["ring-only"].needs_model


@pytest.mark.parametrize("method", ["trilateration", "fingerprinting", "ring-only"])
def test_eval_w_only_methods(
    recordings: tuple[Path, Path, Path], method: str, capsys: pytest.CaptureFixture[str]
) -> None:
    _, crowd, model = recordings
    capsys.readouterr()
    assert main(["eval", str(crowd), "--method", method, "--model", str(model), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == method and out["frames"] > 0
    assert 0.0 <= out["recall"] <= 1.0


def test_model_of_another_site_is_refused(
    recordings: tuple[Path, Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, _, model = recordings
    other = simulate(SimConfig(people=2, seconds=1.0, seed=5, antennas=3), tmp_path / "other")
    assert main(["eval", str(other), "--method", "ring-only", "--model", str(model)]) == 2
    assert "rgbw calibrate" in capsys.readouterr().err
