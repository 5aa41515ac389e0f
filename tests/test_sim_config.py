"""SimConfig: presets, validation, frame times."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from rgbw_service.sim import EPOCH_MS, SimConfig
from rgbw_service.sim.config import preset_blocks


def test_defaults_are_the_issue_defaults() -> None:
    c = SimConfig()
    assert (c.preset, c.people, c.w_fraction, c.antennas) == ("indoor", 10, 1.0, 4)
    assert (c.seconds, c.fps, c.seed, c.calibration) == (60.0, 15.0, 0, False)
    assert c.n_frames == 900


def test_blocks_come_from_the_preset_and_indoor_is_harsher() -> None:
    indoor, outdoor = SimConfig(preset="indoor"), SimConfig(preset="outdoor")
    assert indoor.radio == preset_blocks("indoor")["radio"]
    assert outdoor.radio == preset_blocks("outdoor")["radio"]
    assert indoor.radio.burst_rate > outdoor.radio.burst_rate
    assert indoor.radio.rician_k_db < outdoor.radio.rician_k_db


def test_a_given_block_overrides_the_preset() -> None:
    radio = SimConfig().radio.model_copy(update={"shadow_sd": 1.0})
    assert SimConfig(radio=radio).radio.shadow_sd == 1.0


@pytest.mark.parametrize(
    "fields",
    [
        {"people": 0},
        {"w_fraction": 1.5},
        {"antennas": 5},
        {"seconds": 0.0},
        {"fps": -1.0},
        {"preset": "underwater"},
        {"seed": -1},
        {"unknown": 1},
    ],
)
def test_bad_values_are_rejected(fields: dict[str, object]) -> None:
    with pytest.raises(ValidationError):
        SimConfig.model_validate(fields)


def test_frozen() -> None:
    with pytest.raises(ValidationError):
        SimConfig().people = 3  # type: ignore[misc]


def test_frame_times_are_rounded_ms_from_the_epoch() -> None:
    c = SimConfig(fps=15.0, seconds=1.0)
    assert [c.frame_time(k) - EPOCH_MS for k in range(4)] == [0, 67, 133, 200]
    assert c.n_frames == 15
    assert SimConfig(fps=15.0, seconds=2.5).n_frames == 38
