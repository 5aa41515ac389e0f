"""The operator's walkthrough (README, docs/site_tools.md): calibrate -o and --force, site init's
early refusals, and the demo and benchmarks opening their sessions through open_session."""

from __future__ import annotations

import argparse
import ast
import socket
from pathlib import Path

import pytest
from test_site_tools_errors import _asker

from rgbw_service.bench import gil
from rgbw_service.cli import site as site_cli
from rgbw_service.cli.main import main
from rgbw_service.errors import InputError
from rgbw_service.radio.model import load_model
from rgbw_service.recording.reader import Recording
from rgbw_service.sim import SimConfig, simulate
from rgbw_service.site.setup import describe, starter_site
from rgbw_service.transport import TransportError

PACKAGE = Path(__file__).resolve().parents[1] / "rgbw_service"


# -- rgbw calibrate -o: an existing model file is kept unless --force ---------------------------
def test_calibrate_refuses_an_existing_model_file_unless_forced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    walk = simulate(SimConfig(calibration=True, seconds=30.0, fps=5.0, seed=3), tmp_path / "w")
    model = tmp_path / "model.rgbw"
    model.write_text("the model of last week")
    argv = ["calibrate", str(walk), "-o", str(model), "--no-grid", "--lags", "1"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == (
        f"rgbw calibrate: error: --output {model}: the file exists; pass --force to overwrite it\n"
    )
    assert model.read_text() == "the model of last week"
    assert main([*argv, "--force"]) == 0
    assert load_model(model, Recording(walk).site).antenna_ids == ("A1", "A2", "A3", "A4")


# -- rgbw site init on a terminal: a blind camera is known before the antennas are asked --------
def _ns(*flags: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    site_cli.register(parser.add_subparsers())
    return parser.parse_args(["site", "init", *flags])


CAMERA_QUESTIONS = 6  # position, height, tilt, field of view, heading, mask


def test_a_blind_camera_is_asked_again_before_the_antennas(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # heading 225° from the corner (0, 0) looks away from the area
    blind = ["", "", "", "", "225", ""]
    again = ["", "", "", "", "centre", ""]  # Enter keeps the last answers, shown as defaults
    asked, ask = _asker(["h", "0,0,8,8", "", *blind, *again, "A1:0,0"])
    spec = site_cli.spec_from_args(_ns(), interactive=True, ask=ask)
    assert spec.camera.yaw_deg is None and [a.id for a in spec.antennas] == ["A1"]
    assert len(asked) == 3 + 2 * CAMERA_QUESTIONS + 1
    assert "[225]" in asked[3 + CAMERA_QUESTIONS + 4]  # the heading, asked again
    assert asked[-1].startswith("antennas")  # asked once, after a camera that sees the ground
    err = capsys.readouterr().err
    assert "camera cam0 sees none of the ground area" in err and "asking" in err


def test_a_blind_camera_given_by_flags_stops_before_the_antennas() -> None:
    asked, ask = _asker(["h", "0,0,8,8", "", "A1:0,0"])
    flags = ["--camera-at", "0,0", "--camera-height", "3", "--camera-tilt", "35"]
    flags += ["--camera-hfov", "90", "--camera-yaw", "225", "--mask", "160x120"]
    with pytest.raises(InputError, match=r"sees none of the ground.*pass --allow-blind-camera"):
        site_cli.spec_from_args(_ns(*flags), interactive=True, ask=ask)
    assert not any(q.startswith("antennas") for q in asked)


def test_a_blind_camera_allowed_is_not_asked_again() -> None:
    asked, ask = _asker(["h", "0,0,8,8", "", "", "", "", "", "225", "", ""])
    spec = site_cli.spec_from_args(_ns("--allow-blind-camera"), interactive=True, ask=ask)
    assert spec.camera.yaw_deg == 225.0 and len(asked) == 3 + CAMERA_QUESTIONS + 1


def test_a_step_that_does_not_grid_the_area_is_asked_again(
    capsys: pytest.CaptureFixture[str],
) -> None:
    asked, ask = _asker(["h", "0,0,8,8", "0.3", "0.25", *[""] * CAMERA_QUESTIONS, ""])
    spec = site_cli.spec_from_args(_ns(), interactive=True, ask=ask)
    assert spec.step == 0.25 and asked[3].startswith("grid step")
    assert "--step: the x extent 8 m is not a whole number of steps of 0.3 m" in (
        capsys.readouterr().err
    )


def test_a_camera_at_the_corner_is_not_shown_at_minus_zero() -> None:
    spec = site_cli.spec_from_args(_ns("--site", "h", "--area", "0,0,8,8"), interactive=False)
    assert "camera cam0: 160×120 px at (0.00, 0.00, 3.00) m" in describe(starter_site(spec))


# -- the demo and the benchmarks open their sessions through open_session ------------------------
def _calls_zenoh_open(path: Path) -> bool:
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "open"
            and isinstance(node.func.value, ast.Name)
            and node.func.value.id == "zenoh"
        ):
            return True
    return False


@pytest.mark.parametrize(
    "module", sorted([*PACKAGE.glob("demo/*.py"), *PACKAGE.glob("bench/*.py")]), ids=str
)
def test_no_zenoh_open_outside_open_session(module: Path) -> None:
    assert not _calls_zenoh_open(module)


def test_a_bench_session_that_cannot_open_is_a_one_line_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    with socket.socket() as taken:  # the port the bench's first session would listen on
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        monkeypatch.setattr(gil, "free_port", lambda: taken.getsockname()[1])
        with pytest.raises(TransportError, match=r"cannot open the Zenoh session \(mode peer"):
            gil._hops(0.1, 10.0)
