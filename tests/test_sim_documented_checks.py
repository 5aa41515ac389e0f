"""docs/simulator.md, checked as a researcher reads it: ``--video`` never overwrites a file
without ``--force``, a block made with ``model_copy`` is validated, and what ``--w-fraction``
and a calibration walk's ``meta.json`` mean."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pydantic import ValidationError

from rgbw_service.cli.main import main
from rgbw_service.recording.reader import TruthRow
from rgbw_service.sim import SimConfig, generate, simulate
from rgbw_service.sim.scene import META, meta_json


def test_an_existing_video_file_is_replaced_only_with_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    video = tmp_path / "mine.avi"
    video.write_bytes(b"not ours to delete")
    argv = ["simulate", "--seconds", "0.1", "--people", "1", "-o", str(tmp_path / "rec")]
    assert main([*argv, "--video", str(video)]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [
        f"rgbw simulate: error: --video {video}: the file exists; pass --force to replace it"
    ]
    assert video.read_bytes() == b"not ours to delete" and not (tmp_path / "rec").exists()
    assert main([*argv, "--video", str(video), "--force", "--video-lead-in", "0"]) == 0
    assert video.read_bytes()[:4] == b"RIFF"


@pytest.mark.parametrize(
    ("update", "where"),
    [({"shadow_SD": 2.0}, "shadow_SD"), ({"shadow_sd": -5.0}, "shadow_sd")],
)
def test_a_model_copy_block_is_validated(update: dict[str, float], where: str) -> None:
    with pytest.raises(ValidationError, match=where):
        SimConfig(radio=SimConfig().radio.model_copy(update=update))
    with pytest.raises(ValidationError, match="speed_min"):
        SimConfig(crowd=SimConfig().crowd.model_copy(update={"speed_min": 1.8}))
    # the documented idiom still changes one value
    assert SimConfig(radio=SimConfig().radio.model_copy(update={"shadow_sd": 2.0})) == SimConfig(
        radio={**SimConfig().radio.model_dump(), "shadow_sd": 2.0}
    )


@pytest.mark.parametrize(("people", "w", "phones"), [(1, 0.5, 0), (3, 0.5, 2), (4, 0.5, 2)])
def test_w_fraction_gives_round_f_n_phones_at_the_start(people: int, w: float, phones: int) -> None:
    cfg = SimConfig(people=people, w_fraction=w, seconds=0.05, fps=15.0, seed=1)
    first = [i for i in generate(cfg) if isinstance(i, TruthRow)]
    assert len(first) == people
    assert sum(r.device is not None for r in first) == phones


def test_a_calibration_walks_meta_holds_the_default_crowd_settings(tmp_path: Path) -> None:
    assert main(["simulate", "--calibration", "--seconds", "0.1", "-o", str(tmp_path / "c")]) == 0
    meta = json.loads((tmp_path / "c" / META).read_text())
    assert meta["config"]["calibration"] is True
    assert (meta["config"]["people"], meta["config"]["w_fraction"]) == (10, 1.0)
    # the Python API ignores people and w_fraction for the walk but records them
    cfg = SimConfig(calibration=True, people=5, w_fraction=0.0, seconds=0.1)
    rec = simulate(cfg, tmp_path / "p")
    assert json.loads((rec / META).read_text())["config"]["people"] == 5
    assert (rec / META).read_text() == meta_json(cfg)
    assert (rec / "truth.csv").read_text() == (tmp_path / "c" / "truth.csv").read_text()
