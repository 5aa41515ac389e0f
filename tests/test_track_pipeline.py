"""The identity pipeline end to end on a small simulated recording, and ``rgbw eval``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from rgbw_service.cli import eval as eval_cli
from rgbw_service.radio.model import fit_model
from rgbw_service.radio.modelfile import save_model
from rgbw_service.radio.samples import labelled_samples
from rgbw_service.recording.reader import Recording
from rgbw_service.sim import SimConfig, simulate
from rgbw_service.track.evaluate import accuracy_curve, identity_summary, run_recording
from rgbw_service.track.metrics import mot_scores


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("trackscene")
    cal = simulate(
        SimConfig.model_validate({"calibration": True, "seed": 7, "seconds": 40}), root / "cal"
    )
    rec = Recording(cal)
    model = root / "model.json"
    save_model(fit_model(rec.site, labelled_samples(rec)), model)
    scene = simulate(SimConfig.model_validate({"people": 3, "seed": 8, "seconds": 14}), root / "s")
    return scene, model


def test_run_recording_scores_every_method(scene: tuple[Path, Path]) -> None:
    rec_dir, model = scene
    run = run_recording(Recording(rec_dir), model=model, detector="noisy-truth")
    for m in ("greedy", "hungarian", "temporal"):
        s = identity_summary(run, m)
        assert s["devices"] == 3
        assert s["anchors"] > 50
        assert 0.0 <= s["accuracy"] <= 1.0
        curve = accuracy_curve(run.anchors[m], run)
        assert sum(c[3] for c in curve) == s["anchors"]
    # every anchor lists only devices with a new sample: each sample is scored once
    assert all(len(set(a.devices)) == len(a.devices) for a in run.anchors["temporal"])
    mot = mot_scores((tf, r["temporal"]) for tf, r in run.frames)
    assert mot["mota"] > 0.5 and mot["idf1"] > 0.5
    records = [r for _, rs in run.frames for r in rs["temporal"]]
    assert all(np.isfinite(r.error_m) and r.error_m > 0 for r in records)
    assert any(r.device is not None for r in records)


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    eval_cli.register(p.add_subparsers())
    return p.parse_args(["eval", *argv])


def test_eval_identity_json(scene: tuple[Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rec_dir, model = scene
    args = _parse(
        [
            str(rec_dir),
            "--task",
            "identity",
            "--method",
            "hungarian",
            "--model",
            str(model),
            "--detector",
            "noisy-truth",
            "--json",
        ]
    )
    assert eval_cli.run(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {
        "method",
        "devices",
        "anchors",
        "accuracy",
        "accuracy_after_10s",
        "anchors_after_10s",
        "within_1m_after_10s",
        "w_only_within_1m_after_10s",
        "carrier_tracked",
        "accuracy_when_tracked",
        "mean_confidence_after_10s",
        "calibration_error_after_10s",
        "assigned_after_10s",
        "accuracy_assigned_after_10s",
        "mean_confidence_assigned_after_10s",
        "calibration_error_assigned_after_10s",
        "uncarried_anchors",
        "uncarried_on_person",
        "left_out",
    }
    assert out["left_out"] == {}  # the readings the recording's scan left out, by reason
    assert 0 <= out["anchors_after_10s"] <= out["anchors"]
    assert out["method"] == "hungarian"
    # the anchor methods report confidence 1 for every answer
    assert out["mean_confidence_after_10s"] in (1.0, None)
    # a right answer is a track within 1 m of the carrier, so "within" is never below it
    acc, near = out["accuracy_after_10s"], out["within_1m_after_10s"]
    assert acc is None or (near is not None and acc <= near <= 1.0)
    assert out["w_only_within_1m_after_10s"] is None or 0 <= out["w_only_within_1m_after_10s"] <= 1


def test_eval_identity_rejects_unknown_method(scene: tuple[Path, Path]) -> None:
    from rgbw_service.errors import InputError

    rec_dir, model = scene
    args = _parse([str(rec_dir), "--task", "identity", "--method", "best", "--model", str(model)])
    with pytest.raises(InputError, match="--method"):
        eval_cli.run(args)


def test_eval_defaults_to_localization() -> None:
    assert _parse(["x", "--method", "m"]).task == "localization"


def test_detections_are_cached_per_recording_and_detector(
    scene: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from rgbw_service.methods import registry
    from rgbw_service.track.evaluate import detections_path, localize_recording

    rec_dir, model = scene
    rec = Recording(rec_dir)
    first = localize_recording(rec, detector="ring-only", model=model, cache_dir=tmp_path)
    assert detections_path(tmp_path, rec, "ring-only", model).exists()

    def no_localizer(*args: object) -> None:
        raise AssertionError("the cache was not used")

    monkeypatch.setattr(registry, "build", no_localizer)
    again = localize_recording(rec, detector="ring-only", model=model, cache_dir=tmp_path)
    assert sorted(again) == sorted(first)
    for t, xy in first.items():
        np.testing.assert_array_equal(again[t], xy)
        assert again[t].shape == (len(xy), 2)


def test_untracked_carriers_count_as_wrong(scene: tuple[Path, Path]) -> None:
    rec_dir, model = scene
    run = run_recording(Recording(rec_dir), model=model, detector="noisy-truth")
    for m in ("greedy", "hungarian", "temporal"):
        s = identity_summary(run, m)
        # a device is right only where its carrier is tracked: accuracy = coverage × the rest
        assert s["accuracy"] == pytest.approx(s["carrier_tracked"] * s["accuracy_when_tracked"])
        assert 0.0 < s["carrier_tracked"] <= 1.0


def test_perfect_association_is_a_ceiling_of_temporal(scene: tuple[Path, Path]) -> None:
    """Relabelling the tracks by their true person removes the tracker's swaps: with heavy
    detection noise (tracks swap often) temporal gains; the relabelled ids never leak out."""
    from rgbw_service.track.evaluate import perfect_association

    rec_dir, model = scene
    det = "noisy-truth:0.4:0.1"
    run = run_recording(Recording(rec_dir), model=model, detector=det, seed=3)
    real = identity_summary(run, "temporal")
    ceiling = perfect_association(Recording(rec_dir), model=model, detector=det, seed=3)
    assert ceiling["anchors"] == real["anchors"]
    assert ceiling["accuracy"] > real["accuracy"]
    assert 0.0 < ceiling["accuracy"] <= real["carrier_tracked"] + 1e-9
    # its accuracy by time since first heard covers every pair once, and pools to the total
    curve = ceiling["curve"]
    assert sum(n for *_, n in curve) == ceiling["anchors"]
    pooled = sum(a * n for *_, a, n in curve if n) / ceiling["anchors"]
    assert pooled == pytest.approx(ceiling["accuracy"])
