"""rgbw site init | calibrate-camera | show: bad input is refused with the flag, before any work."""

from __future__ import annotations

import argparse
import io
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from rgbw_service.cli import site as site_cli
from rgbw_service.cli.main import main
from rgbw_service.errors import InputError
from rgbw_service.site import load_site, pinhole_P, project
from rgbw_service.site.default import default_site

INIT = ["site", "init", "--site", "x", "--area", "0,0,8,8"]


def _err(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


# -- interactive init -------------------------------------------------------------------------
def _asker(answers: list[str]) -> tuple[list[str], site_cli.Ask]:
    """An ``ask`` that answers in turn, then hits end of input; it records the questions."""
    asked: list[str] = []
    it: Iterator[str] = iter(answers)

    def ask(question: str) -> str:
        asked.append(question)
        try:
            return next(it)
        except StopIteration:
            raise EOFError from None

    return asked, ask


def _init_ns(tmp_path: Path) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    site_cli.register(parser.add_subparsers())
    return parser.parse_args(["site", "init", "--out", str(tmp_path / "s.json")])


def test_empty_antennas_answer_means_none(tmp_path: Path) -> None:
    asked, ask = _asker(["h", "0,0,6,4", *[""] * 8])
    spec = site_cli.spec_from_args(_init_ns(tmp_path), interactive=True, ask=ask)
    assert spec.antennas == () and len(asked) == 10
    assert asked[-1].endswith("(empty: none): ")  # no misleading "[]"


def test_end_of_input_is_a_clean_error(tmp_path: Path) -> None:
    _, ask = _asker(["h", "0,0,6,4"])
    with pytest.raises(InputError, match="end of input before an answer to 'grid step"):
        site_cli.spec_from_args(_init_ns(tmp_path), interactive=True, ask=ask)


def test_each_answer_is_checked_when_given(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # bad height, tilt, heading and mask are each asked again at once, with the reason
    answers = ["", "a/b", "h", "0,0,6,4", "", "", "0", "", "90", "", "", "abc", "90", "0x5", ""]
    asked, ask = _asker([*answers, ""])
    spec = site_cli.spec_from_args(_init_ns(tmp_path), interactive=True, ask=ask)
    assert spec.camera.yaw_deg == 90.0 and spec.camera.tilt_deg == 35.0
    assert (spec.camera.width, spec.camera.height_px) == (160, 120)
    err = capsys.readouterr().err
    assert "an answer is needed" in err
    assert "--site: expected a non-empty key-expression chunk" in err
    assert "--camera-height: expected a height above the ground in metres, > 0, got '0'" in err
    assert "--camera-tilt: expected degrees below the horizon, in (-90, 90), got '90'" in err
    assert "--camera-yaw: expected a heading in degrees from +x, or 'centre', got 'abc'" in err
    assert "--mask: expected a width and a height of 1 to 4096 pixels, got '0x5'" in err
    assert len(asked) == len(answers) + 1


def test_init_on_a_terminal_at_end_of_input_exits_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.setattr("sys.stdin", Tty("h\n0,0,6,4\n\n\n\n\n\nabc\n"))
    out = tmp_path / "t.json"
    assert main(["site", "init", "--out", str(out)]) == 2
    err = _err(capsys)
    assert "--camera-yaw: expected a heading" in err and "end of input" in err
    assert not out.exists()


# -- init flags -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--camera-tilt", "90"], "--camera-tilt: expected degrees below the horizon"),
        (["--camera-hfov", "0"], "--camera-hfov: expected a field of view in degrees"),
        (["--mask", "0x0"], "--mask: expected a width and a height of 1 to 4096 pixels"),
        (["--mask", "99999x120"], "--mask: expected a width and a height of 1 to 4096 pixels"),
        (["--camera-height", "nan"], "--camera-height: expected a height above the ground"),
        (["--camera-height", "0"], "--camera-height: expected a height above the ground"),
        (["--camera-height", "-2"], "--camera-height: expected a height above the ground"),
        (["--camera-yaw", "abc"], "--camera-yaw: expected a heading"),
        (["--beta", "9"], "--beta: expected a path-loss exponent in (1, 6], got '9'"),
        (["--rss0", "5"], "--rss0: expected an RSS at 1 m in dBm, from -120 to 0, got '5'"),
        (["--step", "abc"], "--step: expected a grid step in metres"),
        (["--area", "0,0,nan,3"], "--area: expected 4 comma-separated numbers"),
        (["--area", "5,0,1,3"], "--area: expected X0,Y0,X1,Y1 with X1 > X0 and Y1 > Y0"),
        (["--site", "a/b"], "--site: expected a non-empty key-expression chunk"),
        (["--antenna", "A1:0,0", "--antenna", "A1:1,1"], "--antenna: the id 'A1' is given twice"),
        (["--antenna", "a/b:0,0"], "--antenna: expected an ID that is a non-empty"),
    ],
)
def test_init_errors_name_the_flag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], expected: str
) -> None:
    out = tmp_path / "s.json"
    assert main([*INIT, *extra, "--out", str(out)]) == 2
    err = _err(capsys)
    assert expected in err
    assert len(err.strip().splitlines()) == 1  # one problem, one line
    assert "cameras: Tuple" not in err and "_deg" not in err
    assert not out.exists()


def test_init_out_in_a_missing_directory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*INIT, "--out", str(tmp_path / "none" / "a.json")]) == 2
    assert "--out" in _err(capsys)
    assert main([*INIT, "--out", str(tmp_path)]) == 2
    assert "is a directory" in _err(capsys)


def test_init_refuses_a_blind_camera_unless_allowed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.json"
    argv = [*INIT, "--camera-tilt", "-30", "--out", str(out)]
    assert main(argv) == 2
    assert "sees none of the ground area" in _err(capsys) and not out.exists()
    # --force only overwrites: it no longer also accepts a blind camera
    assert main([*argv, "--force"]) == 2
    assert "pass --allow-blind-camera" in _err(capsys) and not out.exists()
    assert main([*argv, "--allow-blind-camera"]) == 0
    assert "warning: camera cam0 sees none of the ground" in _err(capsys)
    assert load_site(out).site == "x"


# -- calibrate-camera -------------------------------------------------------------------------
@pytest.fixture
def points(tmp_path: Path) -> Path:
    P = pinhole_P(
        x=-1.0, y=-1.0, z=3.0, yaw_deg=45.0, tilt_deg=35.0, hfov_deg=90.0, width=640, height=480
    )
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(0.5, 7.5, 8), rng.uniform(0.5, 7.5, 8), rng.uniform(0, 2, 8)])
    uv, _ = project(P, X)
    path = tmp_path / "pts.json"
    doc = {
        "schema": "rgbw.calib-points/1",
        "image": {"width": 640, "height": 480},
        "points": [{"world": w, "pixel": p} for w, p in zip(X.tolist(), uv.tolist(), strict=True)],
    }
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (["--intrinsics", "0,0,320,240"], "--intrinsics: expected FX,FY,CX,CY"),
        (["--hfov", "200"], "--hfov: expected a field of view in degrees"),
        (["--mask", "0x5"], "--mask: expected a width and a height of 1 to 4096 pixels"),
        (["--out", "cal2.json"], "--out: only with --site"),
        (["--camera", "cam0"], "--camera: only with --site"),
        (["--site", "SITE"], "--out: required with --site"),
    ],
)
def test_calibrate_flags_are_checked_before_the_fit(
    tmp_path: Path,
    points: Path,
    capsys: pytest.CaptureFixture[str],
    extra: list[str],
    expected: str,
) -> None:
    site_file = tmp_path / "site.json"
    site_file.write_text(default_site().to_json())
    extra = [str(site_file) if e == "SITE" else e for e in extra]
    assert main(["site", "calibrate-camera", "--points", str(points), *extra]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # nothing was computed or printed
    assert expected in captured.err and "Traceback" not in captured.err
    assert len(captured.err.strip().splitlines()) == 1
    assert not (tmp_path / "cal2.json").exists()


def test_calibrate_out_needs_force_to_overwrite(
    tmp_path: Path, points: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    site_file = tmp_path / "site.json"
    site_file.write_text(default_site().to_json())
    out = tmp_path / "out.json"
    out.write_text("keep me")
    argv = ["site", "calibrate-camera", "--points", str(points), "--site", str(site_file)]
    assert main([*argv, "--out", str(out)]) == 2
    assert "--force" in _err(capsys) and out.read_text() == "keep me"
    assert main([*argv, "--out", str(out), "--force"]) == 0
    assert load_site(out).camera().width == 160
    assert main([*argv, "--out", str(tmp_path / "none" / "x.json")]) == 2
    assert "the directory" in _err(capsys)


# -- show -------------------------------------------------------------------------------------
def test_show_non_utf8_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_bytes(b"\xff\xfe{}")
    assert main(["site", "show", str(bad)]) == 2
    assert f"{bad}: not a UTF-8 text file" in _err(capsys)


@pytest.mark.parametrize(
    ("plot", "expected"),
    [
        ("none/x.png", "--plot: the directory"),
        ("top.xyz", "--plot: expected a file name ending in .png, .svg or .pdf"),
        ("top.pgf", "--plot: expected a file name ending in .png, .svg or .pdf"),
        ("top", "--plot: expected a file name ending in .png, .svg or .pdf"),
    ],
)
def test_show_checks_plot_before_drawing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], plot: str, expected: str
) -> None:
    site_file = tmp_path / "site.json"
    site_file.write_text(default_site().to_json())
    assert main(["site", "show", str(site_file), "--plot", str(tmp_path / plot)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and expected in captured.err
    assert "Traceback" not in captured.err
