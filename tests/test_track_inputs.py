"""QA: the tracking and identity library refuses impossible input with an InputError naming the
argument, and the experiments refuse bad arguments before any scene is simulated."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from track_fakes import ANTENNAS, observation

from rgbw_service.cli.main import main
from rgbw_service.errors import InputError
from rgbw_service.radio.rings import Ring
from rgbw_service.track.identity import AnchorAssigner, Observation, TemporalIdentity
from rgbw_service.track.identity.temporal import TemporalParams
from rgbw_service.track.output import DeviceRelinker
from rgbw_service.track.pipeline import CLEAN_IDENTITY, TrackerConfig
from rgbw_service.track.tracker import Tracker, TrackState

NAN, INF = math.nan, math.inf


def _state(tid: int, xy: tuple[float, float]) -> TrackState:
    return TrackState(0, tid, tid, np.array(xy), np.zeros(2), np.eye(2) * 0.01, True, 1.0, 0.2)


# -- tracker ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("t", "detections", "message"),
    [
        (NAN, np.zeros((0, 2)), r"^t: expected an integer ≥ 0 .*UNIX ms.*got nan"),
        (0.5, np.zeros((0, 2)), r"^t: expected an integer .*got 0.5"),
        ("100", np.zeros((0, 2)), r"^t: expected an integer .*got '100'"),
        (0, [["a", "b"]], r"^detections: expected numbers"),
        (0, np.zeros((0, 3)), r"^detections: .*shape \(k, 2\).*got shape \(0, 3\)"),
        (0, np.array([[1.0, 1.0], [INF, 0.0]]), r"^detections: .*NaN or inf in rows \[1\]"),
    ],
)
def test_tracker_refuses_a_bad_frame(t: Any, detections: Any, message: str) -> None:
    with pytest.raises(InputError, match=message):
        Tracker().update(t, detections)


def test_tracker_still_takes_empty_frames_and_numpy_times() -> None:
    tr = Tracker()
    assert tr.update(np.int64(0), []) == []
    assert tr.update(100, np.zeros((0, 2))) == []


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("q", NAN, r"^q: expected a positive finite value"),
        ("r", NAN, r"^r: expected a positive finite value"),
        ("r", INF, r"^r: expected a positive finite value .*got inf"),
        ("max_distance", NAN, r"^max_distance: expected a positive value"),
        ("min_hits", 2.5, r"^min_hits: expected an integer ≥ 1, got 2.5"),
        ("max_coast_ms", NAN, r"^max_coast_ms: expected an integer ≥ 1 \(ms\), got nan"),
    ],
)
def test_tracker_config_refuses_impossible_values(field: str, value: Any, message: str) -> None:
    with pytest.raises(InputError, match=message):
        TrackerConfig(**{field: value})


def test_tracker_config_takes_an_infinite_distance_cap() -> None:
    assert TrackerConfig(max_distance=INF).build().update(0, [[1.0, 1.0]]) == []


# -- temporal parameters ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("offset_walk", -1.0, r"^offset_walk: expected a finite value ≥ 0, got -1"),
        ("offset_walk", NAN, r"^offset_walk: .*got nan"),
        ("switch_penalty", -1.0, r"^switch_penalty: expected a value ≥ 0"),
        ("rebirth_penalty", NAN, r"^rebirth_penalty: expected a value ≥ 0 .*got nan"),
        ("second_device_penalty", NAN, r"^second_device_penalty: .*got nan"),
        ("position_weight", NAN, r"^position_weight: .*got nan"),
        ("min_score", NAN, r"^min_score: expected a finite number"),
        ("prior_slope", NAN, r"^prior_slope: expected a finite number"),
        ("noise_sd", INF, r"^noise_sd: expected a positive finite value"),
        ("outlier", NAN, r"^outlier: expected a value in \(0, 1\), got nan"),
        ("active_ms", -5, r"^active_ms: expected an integer ≥ 0 \(ms\), got -5"),
        ("active_ms", 1.5, r"^active_ms: expected an integer .*got 1.5"),
        ("relink_ms", -1, r"^relink_ms: expected an integer ≥ 0"),
        ("position_ms", -1, r"^position_ms: expected an integer ≥ 0"),
        ("forget_ms", NAN, r"^forget_ms: expected an integer ≥ 0 \(ms\), got nan"),
    ],
)
def test_temporal_params_refuse_impossible_values(field: str, value: Any, message: str) -> None:
    with pytest.raises(InputError, match=message):
        TemporalParams(**{field: value})


def test_temporal_params_take_the_documented_limits() -> None:
    p = TemporalParams(memory_s=INF, switch_penalty=INF, rebirth_penalty=INF, min_score=-2.0)
    assert p.memory_s == INF and p.min_score == -2.0


# -- identity models ----------------------------------------------------------------------------
def test_temporal_refuses_bad_tracks_before_touching_its_state() -> None:
    rng = np.random.default_rng(0)
    model = TemporalIdentity(ANTENNAS, 5.66)
    obs = [observation("d", np.array([2.0, 2.0]), rng)]
    with pytest.raises(InputError, match=r"^tracks: expected distinct track ids, got ids \[0\]"):
        model.observe(0, obs, [_state(0, (2, 2)), _state(0, (6, 6))])
    with pytest.raises(InputError, match=r"^tracks: expected distinct track ids"):
        model.assign(0, [_state(0, (2, 2)), _state(0, (6, 6))])
    with pytest.raises(InputError, match=r"^tracks: expected finite positions .*on \[1\]"):
        model.observe(0, obs, [_state(1, (NAN, 2.0))])
    # the refused calls left nothing behind: no NaN in the state, the model answers
    model.observe(100, obs, [_state(1, (2.0, 2.0))])
    assert model.assign(100, [_state(1, (2.0, 2.0))])["d"].track == 1


def test_temporal_refuses_time_going_back_nan_positions_and_unknown_antennas() -> None:
    rng = np.random.default_rng(0)
    model = TemporalIdentity(ANTENNAS, 5.66, TemporalParams(position_weight=1.0))
    tracks = [_state(0, (2.0, 2.0)), _state(1, (6.0, 6.0))]
    model.observe(1000, [observation("d", np.array([2.0, 2.0]), rng)], tracks)
    with pytest.raises(InputError, match=r"^t=500 is before .*t=1000 \(time order\)"):
        model.observe(500, [observation("d", np.array([2.0, 2.0]), rng)], tracks)
    with pytest.raises(InputError, match=r"^device x: expected a finite position"):
        model.observe(1100, [Observation("x", (), (NAN, 1.0))], tracks)
    ring = Ring("A9", 0.0, 0.0, 1.0, 2.0)
    with pytest.raises(InputError, match=r"^device z: rings of antennas \['A9'\], expected"):
        model.observe(1100, [Observation("z", (ring,))], tracks)
    assert set(model.assign(1100, tracks)) == {"d"}  # the refused devices were not added


def test_a_device_heard_before_any_track_and_one_without_rings_stay_unassigned() -> None:
    rng = np.random.default_rng(0)
    model = TemporalIdentity(ANTENNAS, 5.66)
    model.observe(0, [observation("d", np.array([2.0, 2.0]), rng)], [])
    model.observe(100, [Observation("e", ())], [])
    out = model.assign(100, [])
    assert {d: a.track for d, a in out.items()} == {"d": None, "e": None}


@pytest.mark.parametrize(
    ("antennas", "half", "message"),
    [
        ({"A1": (NAN, 0.0)}, 5.0, r"^antennas: expected at least one antenna at a finite"),
        ({}, 5.0, r"^antennas: expected at least one antenna"),
        (ANTENNAS, NAN, r"^half_diagonal: expected a positive finite value \(m\), got nan"),
    ],
)
def test_temporal_refuses_a_bad_site(antennas: Any, half: float, message: str) -> None:
    with pytest.raises(InputError, match=message):
        TemporalIdentity(antennas, half)


def test_anchor_assigner_refuses_nan_positions_and_duplicate_tracks() -> None:
    a = AnchorAssigner()
    with pytest.raises(InputError, match=r"^device x: expected a finite position"):
        a.assign([Observation("x", (), (NAN, 1.0))], [_state(0, (2.0, 2.0))])
    with pytest.raises(InputError, match=r"^tracks: expected distinct track ids"):
        a.assign([Observation("x", (), (1.0, 1.0))], [_state(3, (2, 2)), _state(3, (1, 1))])


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"min_confidence": 2.0}, r"^min_confidence: expected a probability in \[0, 1\], got 2"),
        ({"min_confidence": NAN}, r"^min_confidence: .*got nan"),
        ({"forget_ms": -1}, r"^forget_ms: expected an integer ≥ 0 \(ms\), got -1"),
    ],
)
def test_relinker_refuses_impossible_values(kw: dict[str, Any], message: str) -> None:
    with pytest.raises(InputError, match=message):
        DeviceRelinker(**kw)


# -- overrides ----------------------------------------------------------------------------------
def test_overrides_given_twice_or_out_of_range_are_refused() -> None:
    from rgbw_service.experiments.tracking import crowd_overrides
    from rgbw_service.track.evaluate import with_overrides

    with pytest.raises(InputError, match=r"^--param memory_s: given twice"):
        with_overrides(CLEAN_IDENTITY, ["memory_s=5", "memory_s=6"])
    with pytest.raises(InputError, match=r"^--param offset_walk: expected a finite value ≥ 0"):
        with_overrides(CLEAN_IDENTITY, ["offset_walk=-1"])
    with pytest.raises(InputError, match=r"^--param rebirth_penalty: .*got nan"):
        with_overrides(CLEAN_IDENTITY, ["rebirth_penalty=nan"])
    with pytest.raises(InputError, match=r"^--crowd repulse_a: given twice"):
        crowd_overrides("indoor", ["repulse_a=1", "repulse_a=2"])


# -- experiments: refusals before any simulation ------------------------------------------------
@pytest.fixture
def no_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    import rgbw_service.cli.simulate  # noqa: F401  (imported first, it keeps the real simulate)
    import rgbw_service.sim as sim

    def simulate(*args: Any, **kwargs: Any) -> Path:
        raise AssertionError("a scene was simulated before the arguments were checked")

    monkeypatch.setattr(sim, "simulate", simulate)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["table3", "--people", "0"], "--people: Input should be greater than or equal to 1"),
        (["table3", "--people", "4", "4"], "--people: expected distinct values, got [4] twice"),
        (["table3", "--seconds", "nan"], "--seconds: Input should be a finite number (got nan)"),
        (["table3", "--seconds", "-1"], "--seconds: Input should be greater than 0"),
        (["table3", "--seeds", "-1"], "--seeds: Input should be greater than or equal to 0"),
        (["table3", "--seeds", "1000", "1000"], "--seeds: expected distinct values"),
        (["table3", "--seeds", "5"], "--seeds: [5] were used for tuning; pass --allow-tuning"),
        (["table3", "--calib-seconds", "0"], "--calib-seconds: Input should be greater than 0"),
        (["table3", "--calibration-seconds", "0"], "--calib-seconds: Input should be greater"),
        (["table3", "--calib-offset", "-5000"], "--calib-offset (+ --seeds): Input should be"),
        (["table3", "--param", "memory_s=1", "--param", "memory_s=2"], "--param memory_s: given"),
        (["table3", "--plot", "{tmp}/no/such/dir/p.png"], "--plot: the directory"),
        (["table3", "--plot", "{tmp}/p.xyz"], "--plot: expected a file name ending in .png"),
        (["table3", "--plot", "{tmp}"], "--plot"),
        (["table1", "--people", "0"], "--people: Input should be greater than or equal to 1"),
        (["table1", "--stride", "0"], "--stride: expected an integer ≥ 1, got 0"),
        (["table1", "--seeds", "2"], "--calibration-seed: expected a seed that is not one of"),
        (["table1", "--seeds", "7", "7"], "--seeds: expected distinct values"),
        (["table1", "--calibration-seconds", "-1"], "--calibration-seconds: Input should be"),
        (["table2", "--fractions", "1.5"], "--fractions: Input should be less than or equal to 1"),
        (["fig7", "--counts", "0"], "--counts: Input should be greater than or equal to 1"),
        (["fig7", "--plot", "{tmp}/no/such/dir/p.png"], "--plot: the directory"),
        (["fig2", "--plot", "{tmp}/p.xyz"], "--plot: expected a file name ending in .png"),
        (["fig2", "--people", "0"], "--people: Input should be greater than or equal to 1"),
        (["fig8", "--seeds", "2"], "--calibration-seed: expected a seed that is not one of"),
    ],
)
@pytest.mark.usefixtures("no_simulation")
def test_experiments_refuse_bad_arguments_before_simulating(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code = main(["experiment", *argv, "--workdir", str(tmp_path / "w")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith(f"rgbw experiment {argv[0]}: error: ") and message in err
    assert "Traceback" not in err
    assert not (tmp_path / "w").exists()


def test_table1_json_has_no_nan(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from rgbw_service.experiments import localization

    # the chance row has no paper number (NaN): the JSON must still be valid JSON
    row = {"recall": 50.0, "precision": 50.0, "recall_0.5m": 20.0, "precision_0.5m": 20.0}
    monkeypatch.setattr(localization, "calibration_model", lambda args, wd: wd / "m.json")
    monkeypatch.setattr(localization, "crowd", lambda *a, **k: None)
    monkeypatch.setattr(
        localization,
        "evaluate_methods",
        lambda *a, **k: {"chance": {**row, "family": "diagnostic"}},
    )
    p = argparse.ArgumentParser()
    localization._add_table1(p)  # table1's parser
    args = p.parse_args(["--json", "--workdir", str(tmp_path)])
    assert localization.run_table1(args) == 0

    def refuse(name: str) -> None:
        raise AssertionError(f"{name} in the JSON")

    out = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert out["rows"][0]["paper_recall"] is None


def test_run_recording_checks_the_methods_before_localizing(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import rgbw_service.radio.model as radio_model
    import rgbw_service.radio.pipeline as radio_pipeline
    from rgbw_service.site.default import default_site
    from rgbw_service.track import evaluate

    def localize(*args: Any, **kwargs: Any) -> dict[int, np.ndarray]:
        raise AssertionError("localized before the methods were checked")

    monkeypatch.setattr(evaluate, "localize_recording", localize)
    monkeypatch.setattr(radio_model, "load_model", lambda path, site: None)
    monkeypatch.setattr(radio_pipeline, "WPipeline", lambda site, radio: None)
    rec: Any = SimpleNamespace(site=default_site(), has_truth=True, directory=tmp_path)
    with pytest.raises(InputError, match=r"^method: expected one of"):
        evaluate.run_recording(rec, model=tmp_path / "m.json", methods=("best",))  # type: ignore[arg-type]


@pytest.mark.usefixtures("no_simulation")
def test_perfect_association_says_that_param_does_not_apply_to_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["experiment", "table3", "--people", "2", "--seeds", "1000", "--param", "memory_s=5"]
    with pytest.raises(AssertionError, match="a scene was simulated"):
        main([*argv, "--perfect-association", "--workdir", str(tmp_path / "w")])
    assert "--param applies to the methods only" in capsys.readouterr().err
    with pytest.raises(AssertionError, match="a scene was simulated"):
        main([*argv, "--workdir", str(tmp_path / "w2")])
    assert "--param applies" not in capsys.readouterr().err
