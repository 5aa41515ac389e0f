"""Saving models, site files and videos when the disk is full: the old file stays whole, no
partial file is left, the error names the file and the cause (``rgbw calibrate -o``,
``rgbw site init --out``, ``rgbw-serve --state-dir``, ``rgbw simulate --video``).

A full disk is the kernel's file-size limit (``RLIMIT_FSIZE``, with SIGXFSZ ignored): a write
past it fails with EFBIG whichever way the file is written (also OpenCV's), and root is held
to it too.
"""

from __future__ import annotations

import contextlib
import logging
import signal
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from rgbw_service.cli.main import main
from rgbw_service.errors import ModelError
from rgbw_service.radio.model import ModelParams, RadioModel, fit_model
from rgbw_service.radio.modelfile import save_model
from rgbw_service.radio.synthetic import synthetic_walk
from rgbw_service.serve.engine import TrackingEngine, build_engine, model_swapper
from rgbw_service.serve.selfcal import SelfCalibration
from rgbw_service.site.default import default_site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire.codec import PersonOut, RssSample

resource = pytest.importorskip("resource")
FULL = "File too large"  # EFBIG: what a write past the limit meets
MASK = np.zeros((120, 160), dtype=bool)


@contextlib.contextmanager
def disk_full_after(nbytes: int) -> Iterator[None]:
    """No file of this process grows past ``nbytes`` while in the block."""
    handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
        signal.signal(signal.SIGXFSZ, handler)


@pytest.fixture(scope="module")
def model() -> RadioModel:
    site = default_site()
    params = ModelParams(svc_grid=False, max_train=100, lags=2)
    return fit_model(site, synthetic_walk(site, seconds=20, seed=1), params)


def test_a_model_save_that_fails_keeps_the_old_file_and_leaves_no_partial_one(
    tmp_path: Path, model: RadioModel
) -> None:
    path = tmp_path / "m.rgbw"
    save_model(model, path)
    old = path.read_bytes()
    with disk_full_after(10_000), pytest.raises(ModelError) as exc:
        save_model(model, path)
    assert str(exc.value).startswith(f"{path}: cannot write the model file: {FULL}")
    assert path.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.rgbw"]


def test_calibrate_on_a_full_disk_names_the_model_file(
    tmp_path: Path,
    model: RadioModel,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    rec = tmp_path / "walk"
    assert main(["simulate", "--calibration", "--seconds", "1", "-o", str(rec)]) == 0
    monkeypatch.setattr("rgbw_service.cli.calibrate.MIN_SAMPLES", 1)
    monkeypatch.setattr("rgbw_service.cli.calibrate.fit_model", lambda *a: model)
    out = tmp_path / "m.rgbw"
    capsys.readouterr()
    with disk_full_after(10_000):
        assert main(["calibrate", str(rec), "-o", str(out)]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"rgbw calibrate: error: {out}: cannot write the model file: {FULL}")
    assert not out.exists() and not list(tmp_path.glob("*.tmp"))


def test_site_init_force_on_a_full_disk_keeps_the_old_site(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    site = tmp_path / "site.json"
    init = ["site", "init", "--area", "0,0,8,8", "--antenna", "A1:0,0", "-o", str(site)]
    assert main([*init, "--site", "lab"]) == 0
    old = site.read_text(encoding="utf-8")
    capsys.readouterr()
    with disk_full_after(500):
        assert main([*init, "--site", "shop", "--force"]) == 2
    err = capsys.readouterr().err
    assert (
        f"--out {site}: cannot write the file: {FULL} (an existing file is left as it was)" in err
    )
    assert site.read_text(encoding="utf-8") == old  # was cut to 500 bytes of JSON
    assert sorted(p.name for p in tmp_path.iterdir()) == ["site.json"]


def test_a_self_calibrated_model_that_cannot_be_saved_keeps_the_daemon_on_the_old_one(
    tmp_path: Path, model: RadioModel, caplog: pytest.LogCaptureFixture
) -> None:
    site = default_site()
    path = tmp_path / "model.rgbw"
    save_model(model, path)
    engine = build_engine(site, method="ring-only", model=path)
    assert isinstance(engine, TrackingEngine)
    state = tmp_path / "state"
    state.mkdir()
    on_model = model_swapper(site, engine, method="ring-only", directory=state)
    sc = SelfCalibration(site, on_model, min_samples=1, min_cells=1, fit=lambda *a: model)
    rss = (RssSample(950, "d1", {"A1": -60.0, "A2": -70.0}),)
    sc.observe(FrameBundle(t=1000, camera="cam0", mask=MASK, rss=rss), [PersonOut(1.0, 1.0)])
    with caplog.at_level(logging.WARNING), disk_full_after(10_000):
        assert sc.maybe_refit()
        sc.join(10)
    assert sc.snapshot()["selfcal:refit_errors"] == 1 and "selfcal:refits" not in sc.snapshot()
    assert engine.swaps == 0  # still serving with the model it had
    (msg,) = [r.getMessage() for r in caplog.records if "refit" in r.getMessage()]
    assert f"{state / 'selfcal-1.rgbw'}: cannot write the model file: {FULL}" in msg
    assert list(state.iterdir()) == []  # no partial model taking what space is left


def test_a_video_cut_short_by_a_full_disk_is_an_error_not_a_success(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """OpenCV's VideoWriter reports no failed write: it said 'wrote v.avi', exit 0, with 10 of
    15 frames readable (and the header, written first, still counting 15)."""
    video = tmp_path / "v.avi"
    argv = ["simulate", "--seconds", "1", "--people", "1", "-o", str(tmp_path / "rec")]
    with disk_full_after(100_000):
        assert (
            main([*argv, "--video", str(video), "--video-scale", "2", "--video-lead-in", "0"]) == 2
        )
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"rgbw simulate: error: --video {video}: cannot write: the file holds")
    assert line.endswith(f"removed the incomplete video {video} (the recording is whole)")
    assert not video.exists() and (tmp_path / "rec" / "meta.json").is_file()
