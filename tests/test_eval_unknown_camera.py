"""``rgbw eval`` on a recording with frames of a camera that ``site.json`` does not list: they
were neither scored nor reported; now a warning names the camera and its count, and
``left_out`` counts them (``evaluation/runner.py``, ``docs/recording.md``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rgbw_service.cli.main import main
from rgbw_service.evaluation.runner import scan_recording
from rgbw_service.recording import Recording, RecordingWriter
from rgbw_service.site.default import default_site
from rgbw_service.wire import FgFrame


def _recording(directory: Path) -> Path:
    """Four frames of the site's cam0, each with a frame of camX (not in the site) and two of
    cam9 (not in the site either)."""
    with RecordingWriter(directory, default_site()) as w:
        for k in range(4):
            t = 1_000 + 100 * k
            w.write(FgFrame(t=t, camera="cam0", mask=np.zeros((120, 160), dtype=bool)))
            w.write(FgFrame(t=t, camera="camX", mask=np.zeros((10, 10), dtype=bool)))
            if k < 2:
                w.write(FgFrame(t=t + 1, camera="cam9", mask=np.zeros((4, 4), dtype=bool)))
            w.write_truth(t, 0, 4.0, 4.0, None)
    return directory


def test_the_scan_counts_frames_of_unknown_cameras(tmp_path: Path) -> None:
    scan = scan_recording(Recording(_recording(tmp_path / "rec")), truth=True)
    assert scan.frames == 4
    assert scan.unknown_cameras == {"camX": 4, "cam9": 2}
    assert scan.left_out["unknown_camera_frames"] == 6


def test_eval_warns_and_reports_frames_of_unknown_cameras(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _recording(tmp_path / "rec")
    assert main(["eval", str(rec), "--method", "o-lasso", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["left_out"] == {"unknown_camera_frames": 6}
    assert json.loads(out)["frames"] == 4  # cam0 scored as before
    for cam, n in (("cam9", 2), ("camX", 4)):
        assert (
            f"rgbw eval: warning: {rec}: {n} frames of camera {cam!r}, which site.json does not "
            "list (cameras: cam0): not scored" in err
        )
    assert main(["eval", str(rec), "--method", "o-lasso"]) == 0
    assert "left out: unknown_camera_frames: 6" in capsys.readouterr().err
