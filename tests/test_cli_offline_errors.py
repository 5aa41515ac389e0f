"""User-facing behaviour of the offline commands (eval, calibrate, bench, demo): progress on a
terminal, clean exit-2 errors naming the flag, flags that do not apply refused, empty
recordings refused, and the RSS readings left out reported."""

from __future__ import annotations

import io
import json
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from rgbw_service.cli.main import build_parser, main
from rgbw_service.errors import InputError
from rgbw_service.methods import MethodInfo, registry
from rgbw_service.recording import Recording, RecordingWriter
from rgbw_service.site.default import default_site
from rgbw_service.stream import FrameBundle
from rgbw_service.track.evaluate import noisy_truth
from rgbw_service.wire import FgFrame, keys

ROOT = Path(__file__).resolve().parents[1]
FRAMES = 6


class _Tty(io.StringIO):
    """A stderr that says it is a terminal (the progress display shows only on one)."""

    def isatty(self) -> bool:
        return True


def _recording(directory: Path, *, antennas: int = 4, frames: int = FRAMES) -> Path:
    """Frames of cam0 at 10 Hz, one person in view, and one RSS sample per frame whose
    readings are: A1 good, A9 (unknown antenna) and, from the third frame on, A2 NaN."""
    site = default_site(antennas=antennas)
    with RecordingWriter(directory, site) as w:
        for k in range(frames):
            t = 1000 + 100 * k
            rss: dict[str, float] = {"A1": -60.0, "A9": -50.0}
            if k >= 2 and antennas >= 2:
                rss["A2"] = float("nan")
            w.write_payload(keys.rss(site.site, "dev0"), {"t": t, "device": "dev0", "rss": rss})
            w.write(FgFrame(t=t, camera="cam0", mask=np.zeros((120, 160), dtype=bool)))
            w.write_truth(t, 0, 2.0, 3.0 + 0.1 * k, "dev0")
    return directory


class _Oracle:
    def __init__(self, rec: Recording) -> None:
        self.by_t = {f.t: f.xy for f in rec.truth_frames()}

    def localize(self, frame: FrameBundle) -> np.ndarray:
        return self.by_t.get(frame.t, np.zeros((0, 2)))


@pytest.fixture
def oracle(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A small recording and the test-only method ``test-oracle`` (its truth)."""
    rec = _recording(tmp_path / "rec")
    registry.available()
    info = MethodInfo("test-oracle", "test only", False, lambda site, m: _Oracle(Recording(rec)))
    monkeypatch.setitem(registry._REGISTRY, info.name, info)
    return rec


def _eval(rec: Path, *extra: str) -> list[str]:
    return ["eval", str(rec), "--method", "test-oracle", *extra]


def _identity(rec: Path, *extra: str) -> list[str]:
    return ["eval", str(rec), "--task", "identity", "--method", "temporal", "--model", "m", *extra]


# -- 1. progress ------------------------------------------------------------------------------
def test_eval_shows_progress_on_a_terminal_and_keeps_json_stdout(
    oracle: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    tty = _Tty()
    monkeypatch.setattr("sys.stderr", tty)
    assert main(_eval(oracle, "--json")) == 0
    assert "eval [" in tty.getvalue() and f"{FRAMES}/{FRAMES}" in tty.getvalue()
    out = json.loads(capsys.readouterr().out)  # stdout is the JSON alone
    assert out["frames"] == FRAMES and out["recall"] == 1.0


def test_eval_shows_no_progress_off_a_terminal(
    oracle: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_eval(oracle, "--json")) == 0
    assert "eval [" not in capsys.readouterr().err


def test_calibrate_says_what_it_fits_on_a_terminal(
    oracle: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def fit(*_: object) -> None:
        raise InputError("samples: the fit failed")

    monkeypatch.setattr("rgbw_service.cli.calibrate.fit_model", fit)
    monkeypatch.setattr("rgbw_service.cli.calibrate.MIN_SAMPLES", 1)  # the 6 samples reach it
    tty = _Tty()
    monkeypatch.setattr("sys.stderr", tty)
    assert main(["calibrate", str(oracle), "-o", str(tmp_path / "m.rgbw")]) == 2
    lines = tty.getvalue().splitlines()
    assert lines[0].startswith("calibrate: fitting 4 antennas on 6 samples")
    assert lines[1].startswith("rgbw calibrate: error: samples:")  # on a line of its own


# -- 2. make bench ----------------------------------------------------------------------------
def test_make_bench_runs_benchmarks_that_exist() -> None:
    text = (ROOT / "Makefile").read_text(encoding="utf-8")
    recipe = re.search(r"^bench:.*\n((?:\t.*\n)+)", text, re.M)
    assert recipe is not None
    commands = [line.split()[1:] for line in recipe.group(1).splitlines()]
    assert commands and all(c[0] == "bench" for c in commands)
    parser = build_parser()
    for c in commands:
        parser.parse_args(c)  # an unknown benchmark exits (argparse: invalid choice)


# -- 3. user errors are exit 2, naming the flag -----------------------------------------------
@pytest.mark.parametrize("value", ["0", "-5"])
def test_eval_window_ms_must_be_positive(
    oracle: Path, value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_eval(oracle, "--window-ms", value)) == 2
    assert f"--window-ms: expected a positive number of ms, got {value}" in capsys.readouterr().err


def test_calibrate_refuses_an_output_in_a_missing_directory(
    oracle: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "nonexistent_dir" / "m.rgbw"
    assert main(["calibrate", str(oracle), "-o", str(out)]) == 2
    assert "--output" in capsys.readouterr().err and not out.parent.exists()


def test_demo_validates_people_before_simulating(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--people", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rgbw demo: error: --people:") and "(got 0)" in err
    assert main(["demo", "--method", "bogus"]) == 2
    assert "--method: unknown method 'bogus'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("detector", "part"),
    [
        ("noisy-truth:-1:2", "SD"),
        ("noisy-truth:nan:0.1", "SD"),
        ("noisy-truth:inf:0.1", "SD"),
        ("noisy-truth:0.1:2", "MISS"),
        ("noisy-truth:0.1:-0.1", "MISS"),
        ("noisy-truth:0.1:nan", "MISS"),
    ],
)
def test_noisy_truth_checks_sd_and_miss(detector: str, part: str) -> None:
    with pytest.raises(InputError, match=f"^--detector {re.escape(detector)}: {part}: expected"):
        noisy_truth(detector)


def test_noisy_truth_accepts_the_edges() -> None:
    d = noisy_truth("noisy-truth:0:1")
    assert (d.sd, d.miss) == (0.0, 1.0)


def test_eval_identity_refuses_a_bad_noisy_truth_before_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # the recording does not even exist: the flag is checked first
    assert main(_identity(tmp_path / "none", "--detector", "noisy-truth:0.1:2")) == 2
    assert "--detector noisy-truth:0.1:2: MISS:" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["rings", "--frames", "0"], "--frames"),
        (["rings", "--frames", "3"], None),  # 3 frames timed after the warm-up
        (["rings", "--step", "0"], "--step"),
        (["rings", "--step", "100"], "--step"),
        (["rings", "--devices", "0"], "--devices"),
        (["track", "--frames", "0"], "--frames"),
        (["track", "--people", "0"], "--people"),
        (["localize", "--frames", "0"], "--frames"),
        (["localize", "--steps", "0"], "--steps"),
    ],
)
def test_bench_arguments(
    argv: list[str], flag: str | None, capsys: pytest.CaptureFixture[str]
) -> None:
    fast = ["--devices", "2", "--step", "0.5"] if argv[0] == "rings" and flag is None else []
    code = main(["bench", *argv, *fast, "--json"])
    if flag is None:
        assert code == 0
        assert json.loads(capsys.readouterr().out)["frames"] == int(argv[2])
    else:
        assert code == 2
        assert capsys.readouterr().err.startswith(f"rgbw bench {argv[0]}: error: {flag}:")


def test_rings_help_says_what_is_timed(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["bench", "rings", "--help"])
    assert "frames timed (+3 warm-up, not timed)" in capsys.readouterr().out


def test_os_errors_are_clean_exit_2(
    oracle: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def factory(site: object, model: object) -> _Oracle:
        raise PermissionError(13, "Permission denied", "/some/file")

    info = MethodInfo("test-oserror", "test only", False, factory)
    monkeypatch.setitem(registry._REGISTRY, info.name, info)
    assert main(["eval", str(oracle), "--method", "test-oserror"]) == 2
    assert capsys.readouterr().err == "rgbw eval: error: /some/file: Permission denied\n"


# -- 4. flags that do not apply ---------------------------------------------------------------
@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--window-ms", "500"], "--window-ms"),
        (["--window-ms", "1000"], "--window-ms"),  # given, though equal to the default
        (["--threshold", "0.5"], "--threshold"),
        (["--breakdown"], "--breakdown"),
        (["--tracked", "temporal"], "--tracked"),
        (["--window-ms", "500", "--breakdown"], "--window-ms, --breakdown"),
    ],
)
def test_identity_refuses_localization_flags(
    tmp_path: Path, extra: list[str], named: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_identity(tmp_path, "--detector", "noisy-truth", *extra)) == 2
    assert f"error: {named}: not applicable to --task identity" in capsys.readouterr().err


def test_localization_refuses_detector(oracle: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(_eval(oracle, "--detector", "cascade")) == 2
    assert "--detector: not applicable to --task localization" in capsys.readouterr().err


def test_localization_warns_of_a_model_the_method_does_not_use(
    oracle: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_eval(oracle, "--model", "m.json", "--json")) == 0
    err = capsys.readouterr().err
    assert "warning: --model: method 'test-oracle' uses no radio model" in err
    assert main(_eval(oracle, "--json")) == 0
    assert "--model" not in capsys.readouterr().err


# -- 5. the right flag is named ---------------------------------------------------------------
def test_unknown_detector_names_detector(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_identity(tmp_path, "--detector", "bogus")) == 2
    assert "error: --detector: unknown method 'bogus'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--lags", "0"], "--lags: expected a number of time steps ≥ 1, got 0"),
        (["--window-ms", "0"], "--window-ms: expected a positive number of ms, got 0"),
        (["--seed", "-1"], "--seed: expected an integer ≥ 0, got -1"),
    ],
)
def test_calibrate_names_the_flag(
    oracle: Path,
    tmp_path: Path,
    extra: list[str],
    message: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["calibrate", str(oracle), "-o", str(tmp_path / "m"), *extra]) == 2
    assert capsys.readouterr().err == f"rgbw calibrate: error: {message}\n"


@pytest.mark.parametrize("value", ["-1", "0", "nan", "inf"])
def test_eval_threshold_names_the_flag(
    oracle: Path, value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_eval(oracle, "--threshold", value)) == 2
    assert "error: --threshold: expected a positive distance" in capsys.readouterr().err


# -- 6. nothing to score ----------------------------------------------------------------------
def test_eval_refuses_a_recording_without_frames(
    oracle: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (oracle / "stream.msgpack").write_bytes(b"")
    assert main(_eval(oracle, "--json")) == 2
    captured = capsys.readouterr()
    assert "no frames of camera 'cam0' to score" in captured.err and captured.out == ""


def test_trilateration_warns_below_three_antennas(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _recording(tmp_path / "two", antennas=2)
    assert main(["eval", str(rec), "--method", "trilateration", "--json"]) == 0
    assert "warning: trilateration needs ≥ 3 antennas" in capsys.readouterr().err


# -- 7. readings left out are reported --------------------------------------------------------
LEFT_OUT = {
    "reading: non-finite RSS": FRAMES - 2,
    "reading: unknown antenna": FRAMES,
}


def test_eval_json_reports_left_out_readings(
    oracle: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_eval(oracle, "--json")) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["left_out"] == LEFT_OUT
    documented = {"method", "frames", "recall", "precision", "f1", "mean_error_m", "threshold_m"}
    assert set(out) == documented | {"at_0.5m", "left_out"}


def test_eval_prints_left_out_readings_on_stderr(
    oracle: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(_eval(oracle)) == 0
    captured = capsys.readouterr()
    assert "left out" not in captured.out
    assert captured.err.splitlines() == [f"left out: {k}: {v}" for k, v in LEFT_OUT.items()]


def test_eval_identity_reports_left_out_readings(
    oracle: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    summary = {"method": "temporal", "accuracy": 1.0}
    monkeypatch.setattr("rgbw_service.track.evaluate.run_recording", lambda *a, **k: None)
    monkeypatch.setattr("rgbw_service.track.evaluate.identity_summary", lambda *a: summary)
    assert main(_identity(oracle, "--detector", "noisy-truth", "--json")) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out) == {**summary, "left_out": LEFT_OUT}
    assert captured.err == ""
    assert main(_identity(oracle, "--detector", "noisy-truth")) == 0
    captured = capsys.readouterr()
    assert captured.err.splitlines() == [f"left out: {k}: {v}" for k, v in LEFT_OUT.items()]


def test_eval_identity_shows_progress_on_a_terminal(
    oracle: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def run_recording(*_: object, progress: Callable[[], None], **__: object) -> None:
        for _ in range(FRAMES):  # noisy truth: one pass, the tracker's
            progress()

    summary = {"method": "temporal", "accuracy": 1.0}
    monkeypatch.setattr("rgbw_service.track.evaluate.run_recording", run_recording)
    monkeypatch.setattr("rgbw_service.track.evaluate.identity_summary", lambda *a: summary)
    tty = _Tty()
    monkeypatch.setattr("sys.stderr", tty)
    assert main(_identity(oracle, "--detector", "noisy-truth", "--json")) == 0
    assert f"{FRAMES}/{FRAMES}" in tty.getvalue()
    assert json.loads(capsys.readouterr().out)["accuracy"] == 1.0
