"""rgbw eval and calibrate: left-out readings on stderr, truth.csv checked before any frame is
scored, a localizer's output never reshaped (what a researcher replaying recordings relies on)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rgbw_service.cli.main import main
from rgbw_service.errors import InputError
from rgbw_service.evaluation.breakdown import Breakdown
from rgbw_service.evaluation.runner import evaluate
from rgbw_service.methods import MethodInfo, registry
from rgbw_service.recording import Recording, RecordingWriter
from rgbw_service.site.default import default_site
from rgbw_service.stream import FrameBundle
from rgbw_service.wire import FgFrame, keys

FRAMES = 30


def _recording(directory: Path, *, frames: int = FRAMES, extra_truth: bool = False) -> Path:
    """A walk of one person with a phone, one sample per frame at 10 Hz; each sample also has a
    reading of the unknown antenna A9, and every 5th a NaN on A2. ``extra_truth``: one more
    truth row 50 ms after the last frame (a time without a frame)."""
    site = default_site()
    with RecordingWriter(directory, site) as w:
        for k in range(frames):
            t = 1000 + 100 * k
            x, y = 1.0 + 0.2 * k, 2.0 + 0.1 * k
            rss = {
                a.id: -55.0 - 35.0 * np.log10(np.hypot(x - a.x, y - a.y) + 0.5)
                for a in site.antennas
            }
            rss["A9"] = -50.0
            if k % 5 == 0:
                rss["A2"] = float("nan")
            w.write_payload(keys.rss(site.site, "dev0"), {"t": t, "device": "dev0", "rss": rss})
            w.write(FgFrame(t=t, camera="cam0", mask=np.zeros((120, 160), dtype=bool)))
            w.write_truth(t, 0, x, y, "dev0")
        if extra_truth:
            w.write_truth(1000 + 100 * frames - 50, 0, 1.0, 1.0, "dev0")
    return directory


LEFT_OUT = ["left out: reading: non-finite RSS: 6", "left out: reading: unknown antenna: 30"]


# -- rgbw calibrate lists the readings left out on stderr, as docs/recording.md says -----------
def test_calibrate_prints_left_out_readings_on_stderr(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _recording(tmp_path / "walk")
    argv = ["calibrate", str(rec), "-o", str(tmp_path / "m.rgbw"), "--no-grid", "--lags", "1"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "left out" not in captured.out and captured.out.startswith("fitted on 30 samples")
    lines = captured.err.splitlines()
    assert [x for x in lines if x.startswith("left out")] == LEFT_OUT
    # the only other line: its 30 samples cover little of the area
    assert [x for x in lines if not x.startswith("left out")] == [
        next(x for x in lines if x.startswith("rgbw calibrate: warning: the walk covers only"))
    ]


# -- rgbw eval checks truth.csv against the frames before scoring any ---------------------------
class _Counting:
    calls = 0

    def localize(self, frame: FrameBundle) -> np.ndarray:
        _Counting.calls += 1
        return np.zeros((0, 2))


@pytest.fixture
def counting(monkeypatch: pytest.MonkeyPatch) -> str:
    registry.available()
    info = MethodInfo("test-counting", "test only", False, lambda site, m: _Counting())
    monkeypatch.setitem(registry._REGISTRY, info.name, info)
    monkeypatch.setattr(_Counting, "calls", 0)
    return info.name


def test_eval_refuses_truth_after_the_last_frame_before_localizing(
    tmp_path: Path, counting: str, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _recording(tmp_path / "rec", extra_truth=True)
    assert main(["eval", str(rec), "--method", counting, "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and _Counting.calls == 0
    assert captured.err == (
        f"rgbw eval: error: {rec / 'truth.csv'}: line {FRAMES + 2}: t={1000 + 100 * FRAMES - 50}: "
        "expected the time of a frame of camera 'cam0' in stream.msgpack, got a time at which "
        "it has none\n"
    )


def test_eval_refuses_a_malformed_truth_row_before_localizing(
    tmp_path: Path, counting: str, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _recording(tmp_path / "rec")
    with open(rec / "truth.csv", "a") as f:
        f.write("3900,0,nan,1.0,dev0\n")
    assert main(["eval", str(rec), "--method", counting]) == 2
    assert _Counting.calls == 0
    assert f"line {FRAMES + 2}: x, y must be finite" in capsys.readouterr().err


def test_eval_identity_refuses_misaligned_truth_before_localizing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _recording(tmp_path / "rec", extra_truth=True)

    def run_recording(*_: object, **__: object) -> None:
        raise AssertionError("the identity run started")

    monkeypatch.setattr("rgbw_service.track.evaluate.run_recording", run_recording)
    argv = ["eval", str(rec), "--task", "identity", "--method", "temporal", "--model", "m"]
    assert main(argv) == 2
    assert "expected the time of a frame of camera 'cam0'" in capsys.readouterr().err


def test_eval_still_scores_a_well_formed_recording(
    tmp_path: Path, counting: str, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _recording(tmp_path / "rec")
    assert main(["eval", str(rec), "--method", counting, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames"] == FRAMES and out["recall"] == 0.0 and _Counting.calls == FRAMES


# -- a localizer's output of another shape is refused, never reshaped into other points ---------
class _Xyz:
    def localize(self, frame: FrameBundle) -> np.ndarray:
        return np.array([[2.0, 3.0, 0.0], [4.0, 5.0, 0.0]])  # (x, y, z): 6 numbers, 3 "points"


def test_evaluate_refuses_detections_of_another_shape(tmp_path: Path) -> None:
    rec = Recording(_recording(tmp_path / "rec", frames=2))
    with pytest.raises(InputError) as exc:
        evaluate(rec, _Xyz(), method="xyz")
    assert str(exc.value) == (
        "xyz: localize (frame t=1000): expected an array of shape (n, 2), got shape (2, 3)"
    )


def test_breakdown_refuses_points_of_another_shape() -> None:
    bd = Breakdown(default_site())
    with pytest.raises(InputError, match=r"^detections: expected .* got shape \(4,\)"):
        bd.add(np.array([2.0, 3.0, 4.0, 5.0]), np.array([[2.0, 3.0]]))
    with pytest.raises(InputError, match=r"^people: contains NaN"):
        bd.add(np.zeros((0, 2)), np.array([[np.nan, 3.0]]))
    bd.add(np.zeros(0), np.array([[2.0, 3.0]]))  # no detections: an empty array is fine
    assert bd.as_dict()["by_range"][0]["people"] == 1


def test_calibrate_names_the_recording_when_it_has_too_few_samples(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """It used to say ``samples: expected at least 20 labelled samples``: an argument of the
    library's fit, not the user's recording."""
    rec = _recording(tmp_path / "short", frames=5)
    assert main(["calibrate", str(rec), "-o", str(tmp_path / "m.rgbw")]) == 2
    err = capsys.readouterr().err
    assert f"rgbw calibrate: error: {rec}: expected a calibration walk with at least 20 RSS" in err
    assert "got 5" in err and not (tmp_path / "m.rgbw").exists()
