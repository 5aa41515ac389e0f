"""A venue operator sets up a 12 × 6 m shop (docs/site_tools.md): site init, calibrate-camera
with points of a known 1920 × 1080 camera, site show. Each test pins one defect found in QA."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest
from test_site_tools_errors import _asker

from rgbw_service.cli import site as site_cli
from rgbw_service.cli.main import main
from rgbw_service.errors import SiteError
from rgbw_service.site import load_site, pinhole_P, project
from rgbw_service.site.camera import camera_center
from rgbw_service.site.setup import CameraSpec, SiteSpec, describe, starter_site

W, H = 1920, 1080
CENTRE = (-0.2, -0.2, 3.5)
TRUE_P = pinhole_P(
    x=CENTRE[0], y=CENTRE[1], z=CENTRE[2], yaw_deg=26.0, tilt_deg=28.0, hfov_deg=87.0,
    width=W, height=H,
)  # fmt: skip
# tape crosses on the floor and marks on shelves, all in the camera's view
WORLD = [(x, y, 0.0) for x in (4.0, 7.0, 10.0) for y in (1.0, 3.0, 5.0)]
WORLD += [(1.0, 3.0, 0.0), (1.0, 5.0, 0.0), (3.0, 2.0, 1.2), (6.0, 4.0, 0.9), (9.0, 1.5, 2.0)]
WORLD += [(5.0, 5.0, 1.5), (2.0, 4.0, 2.2)]


def _points(tmp_path: Path, *, extra: tuple[tuple[float, float, float], ...] = ()) -> Path:
    X = np.array(WORLD + list(extra), dtype=float)
    uv, depth = project(TRUE_P, X)
    assert (depth > 0).all()
    uv = uv + np.random.default_rng(3).normal(0.0, 0.7, uv.shape)
    doc = {
        "schema": "rgbw.calib-points/1",
        "image": {"width": W, "height": H},
        "points": [
            {"world": list(w), "pixel": list(p), "label": f"mark {i}"}
            for i, (w, p) in enumerate(zip(X.tolist(), uv.tolist(), strict=True))
        ],
    }
    path = tmp_path / "points.json"
    path.write_text(json.dumps(doc))
    return path


def _shop(tmp_path: Path) -> Path:
    out = tmp_path / "shop.json"
    argv = ["site", "init", "--site", "shop", "--area", "0,0,12,6", "--camera-at=-0.2,-0.2"]
    argv += ["--camera-height", "3.5", "--camera-tilt", "30", "--camera-hfov", "95"]
    argv += ["--antenna", "A1:0,0", "--antenna", "A2:12,0", "--antenna", "A3:12,6"]
    argv += ["--antenna", "A4:0,6", "--out", str(out)]
    assert main(argv) == 0
    return out


def _one_error(capsys: pytest.CaptureFixture[str]) -> str:
    captured = capsys.readouterr()
    assert captured.out == "" and "Traceback" not in captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


# -- a mask of another aspect ratio than the image: the camera agent would refuse its frames ---
def test_a_mask_of_another_aspect_than_the_image_is_refused_before_the_fit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pts, site, out = _points(tmp_path), _shop(tmp_path), tmp_path / "cal.json"
    capsys.readouterr()
    argv = ["site", "calibrate-camera", "--points", str(pts)]
    assert main([*argv, "--mask", "160x120"]) == 2
    err = _one_error(capsys)
    assert "--mask: expected a mask of the 1920×1080 image's aspect ratio" in err
    assert "e.g. 160x90" in err and "got 160x120" in err
    # the site camera's own mask (init's default 160×120) is checked the same way
    assert main([*argv, "--site", str(site), "--out", str(out)]) == 2
    err = _one_error(capsys)
    assert f"--site {site}: camera cam0's mask" in err and "pass --mask" in err
    assert not out.exists()


def test_calibrated_P_reproduces_the_known_camera(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pts, site, out = _points(tmp_path), _shop(tmp_path), tmp_path / "cal.json"
    capsys.readouterr()
    argv = ["site", "calibrate-camera", "--points", str(pts), "--site", str(site)]
    assert main([*argv, "--out", str(out), "--mask", "160x90"]) == 0
    text = capsys.readouterr().out
    rms = float(text.split("rms ")[1].split(" px")[0])
    assert rms < 1.5  # σ = 0.7 px per axis
    cam = load_site(out).camera()
    assert (cam.width, cam.height) == (160, 90)
    np.testing.assert_allclose(camera_center(cam.matrix), CENTRE, atol=0.05)
    # the calibrated P of the mask projects like the true camera, downsized 12×
    X = np.array(WORLD)
    uv_true = project(TRUE_P, X)[0] * (160 / W)
    np.testing.assert_allclose(project(cam.matrix, X)[0], uv_true, atol=0.2)


# -- a pixel outside the image: a wrong `image` size or a typo, not a point the camera saw -----
def test_a_pixel_outside_the_image_is_refused_naming_the_point(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pts = _points(tmp_path, extra=((1.0, 1.0, 0.0),))  # projects below the image (v ≈ 1311)
    assert main(["site", "calibrate-camera", "--points", str(pts), "--hfov", "87"]) == 2
    err = _one_error(capsys)
    assert f"{pts}: points.{len(WORLD)}.pixel: expected (u, v) inside the image" in err
    assert "0 ≤ v ≤ 1080" in err and "got [" in err


# -- a --step flag that does not grid the area: the error names --step, before the camera ------
def _init_ns(*flags: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    site_cli.register(parser.add_subparsers())
    return parser.parse_args(["site", "init", *flags])


def test_a_step_flag_that_does_not_grid_the_area_names_the_flag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "s.json"
    argv = ["site", "init", "--site", "shop", "--area", "0,0,12,6", "--step", "0.7"]
    assert main([*argv, "--out", str(out)]) == 2
    err = _one_error(capsys)
    assert err.startswith("rgbw site init: error: --step: the x extent 12 m is not a whole")
    assert not out.exists()
    # on a terminal: refused before the camera's questions are asked
    asked, ask = _asker(["shop", "0,0,12,6", *[""] * 7])
    with pytest.raises(SiteError, match=r"^--step: the x extent 12 m"):
        site_cli.spec_from_args(_init_ns("--step", "0.7"), interactive=True, ask=ask)
    assert len(asked) == 2  # the site id and the area only


# -- the summary: a camera that sees a sliver of the ground is not "0%" ------------------------
def test_the_summary_never_shows_0_percent_for_a_camera_that_sees_some() -> None:
    camera = CameraSpec(x=-0.2, y=-0.2, height=3.5, tilt_deg=30, hfov_deg=95, yaw_deg=152)
    site = starter_site(SiteSpec(site="shop", area=(0, 0, 12, 6), camera=camera))
    assert "sees under 1% of the ground" in describe(site)


# -- one mark off the floor is not enough without intrinsics: say so, not "P is degenerate" ----
def test_a_single_point_off_the_floor_is_refused_with_the_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = json.loads(_points(tmp_path).read_text())
    doc["points"] = [p for p in doc["points"] if p["world"][2] == 0.0] + [doc["points"][-1]]
    pts = tmp_path / "one_off.json"
    pts.write_text(json.dumps(doc))
    assert main(["site", "calibrate-camera", "--points", str(pts)]) == 2
    err = _one_error(capsys)
    assert f"all but point {len(doc['points']) - 1} lie on one plane" in err
    assert "at least two points off that plane" in err
