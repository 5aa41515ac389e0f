"""rgbw site init | calibrate-camera | show, and the calibration core."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from rgbw_service.cli import site as site_cli
from rgbw_service.errors import InputError, SiteError
from rgbw_service.site import load_site, pinhole_P, project
from rgbw_service.site.calibrate import ImageSize, Intrinsics, calibrate_camera, load_points
from rgbw_service.site.camera import normalized_P
from rgbw_service.site.default import default_site
from rgbw_service.site.setup import plot_site

SIZE = ImageSize(width=640, height=480)
TRUE_P = pinhole_P(
    x=-1.0, y=-1.0, z=3.0, yaw_deg=45.0, tilt_deg=35.0, hfov_deg=90.0, width=640, height=480
)


def run(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="rgbw")
    site_cli.register(parser.add_subparsers(dest="command"))
    ns = parser.parse_args(list(argv))
    code: int = ns.func(ns)
    return code


def scene(n: int, *, ground: bool = False, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = np.column_stack(
        [
            rng.uniform(0.5, 7.5, n),
            rng.uniform(0.5, 7.5, n),
            np.zeros(n) if ground else rng.uniform(0, 2, n),
        ]
    )
    uv, depth = project(TRUE_P, X)
    assert (depth > 0).all()
    return X, uv


# -- calibration ------------------------------------------------------------------------------
def test_P_recovered_from_six_points_without_intrinsics() -> None:
    X, uv = scene(6)
    cal = calibrate_camera(X, uv, size=SIZE)
    np.testing.assert_allclose(cal.P, normalized_P(TRUE_P), rtol=0, atol=1e-7)
    assert cal.rms < 1e-6


def test_P_recovered_from_four_ground_points_with_intrinsics() -> None:
    X, uv = scene(4, ground=True)
    cal = calibrate_camera(X, uv, size=SIZE, intrinsics=Intrinsics.from_hfov(90.0, SIZE))
    np.testing.assert_allclose(cal.P, normalized_P(TRUE_P), rtol=0, atol=1e-7)


def test_noisy_points_are_refined_below_the_noise() -> None:
    X, uv = scene(20, seed=3)
    noisy = uv + np.random.default_rng(4).normal(0.0, 0.5, uv.shape)
    cal = calibrate_camera(X, noisy, size=SIZE)
    # 2-D noise of σ = 0.5 px per axis has an rms norm of 0.71 px; the fit leaves less
    assert cal.rms < 0.7
    uv_fit, _ = project(cal.P, X)
    assert np.abs(uv_fit - uv).max() < 1.0


@pytest.mark.parametrize(
    ("world", "pixels", "intrinsics", "reason"),
    [
        (
            scene(5)[0],
            scene(5)[1],
            None,
            "at least 6 correspondences are needed without intrinsics",
        ),
        (scene(3)[0], scene(3)[1], Intrinsics.from_hfov(90.0, SIZE), "at least 4 correspondences"),
        (
            np.column_stack([np.linspace(0, 7, 8), np.linspace(0, 7, 8), np.zeros(8)]),
            np.column_stack([np.linspace(0, 600, 8), np.linspace(10, 400, 8) ** 1.1]),
            None,
            "lie on one line",
        ),
        (scene(10, ground=True)[0], scene(10, ground=True)[1], None, "all points lie on one plane"),
        (np.vstack([scene(6)[0][:5], scene(6)[0][:1]]), scene(6)[1], None, "points 0 and 5"),
        (
            scene(6)[0],
            np.column_stack([np.arange(6.0), 2 * np.arange(6.0)]),
            None,
            "pixels lie on one line",
        ),
        (
            np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 3, 0]], dtype=float),
            project(TRUE_P, np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 3, 0]], dtype=float))[0],
            Intrinsics.from_hfov(90.0, SIZE),
            "three of four coplanar points lie on one line",
        ),
        (np.full((6, 3), np.nan), np.zeros((6, 2)), None, "finite"),
    ],
    ids=[
        "too few",
        "too few with K",
        "collinear",
        "coplanar without K",
        "repeated",
        "pixels on a line",
        "3 of 4 on a line",
        "NaN",
    ],
)
def test_degenerate_input_is_refused_with_the_reason(
    world: np.ndarray, pixels: np.ndarray, intrinsics: Intrinsics | None, reason: str
) -> None:
    with pytest.raises(InputError, match=reason):
        calibrate_camera(world, pixels, size=SIZE, intrinsics=intrinsics)


def write_points(path: Path, X: np.ndarray, uv: np.ndarray, **extra: object) -> Path:
    doc = {
        "schema": "rgbw.calib-points/1",
        "image": {"width": 640, "height": 480},
        "points": [
            {"world": list(x), "pixel": list(p), "label": f"mark {i}"}
            for i, (x, p) in enumerate(zip(X.tolist(), uv.tolist(), strict=True))
        ],
        **extra,
    }
    path.write_text(json.dumps(doc))
    return path


def test_calibrate_camera_command_updates_a_site(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    X, uv = scene(8)
    pts = write_points(tmp_path / "points.json", X, uv)
    site_file = tmp_path / "site.json"
    site_file.write_text(default_site().to_json())
    out = tmp_path / "calibrated.json"
    assert (
        run(
            [
                "site",
                "calibrate-camera",
                "--points",
                str(pts),
                "--site",
                str(site_file),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "reprojection error: rms 0.000 px" in text
    cam = load_site(out).camera()
    assert (cam.width, cam.height) == (160, 120)  # P rescaled to the site's mask
    expected = pinhole_P(
        x=-1.0, y=-1.0, z=3.0, yaw_deg=45.0, tilt_deg=35.0, hfov_deg=90.0, width=160, height=120
    )
    np.testing.assert_allclose(normalized_P(cam.matrix), normalized_P(expected), atol=1e-6)


def test_calibrate_camera_command_with_fov_on_ground_points(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    X, uv = scene(5, ground=True)
    pts = write_points(tmp_path / "points.json", X, uv)
    assert run(["site", "calibrate-camera", "--points", str(pts), "--hfov", "90"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "method: solvePnP, 5 points"
    P = np.array(json.loads(lines[-1]))
    np.testing.assert_allclose(P, normalized_P(TRUE_P), atol=1e-6)
    with pytest.raises(InputError, match="one plane"):
        run(["site", "calibrate-camera", "--points", str(pts)])


def test_points_file_errors_name_the_field(tmp_path: Path) -> None:
    p = tmp_path / "p.json"
    p.write_text(
        json.dumps(
            {
                "schema": "rgbw.calib-points/1",
                "image": {"width": 640, "height": 480},
                "points": [{"world": [0, 0], "pixel": [1, 2]}],
            }
        )
    )
    with pytest.raises(SiteError, match=r"points\.0\.world"):
        load_points(p)
    p.write_text(json.dumps({"schema": "other"}))
    with pytest.raises(SiteError, match="schema"):
        load_points(p)


# -- init -------------------------------------------------------------------------------------
def test_site_init_from_flags_writes_a_site_that_loads(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "site.json"
    argv = [
        "site", "init", "--site", "hall", "--area", "0,0,10,6", "--step", "0.25",
        "--camera-at=-0.5,-0.5", "--camera-height", "3.5", "--camera-tilt", "30",
        "--camera-hfov", "100", "--antenna", "A1:0,0", "--antenna", "A2:10,6,2",
        "--out", str(out),
    ]  # fmt: skip
    assert run(argv) == 0
    site = load_site(out)
    assert site.site == "hall" and (site.ground.nx, site.ground.ny) == (40, 24)
    assert [(a.id, a.x, a.y, a.z) for a in site.antennas] == [("A1", 0, 0, 2.5), ("A2", 10, 6, 2)]
    assert "sees" in capsys.readouterr().out
    with pytest.raises(InputError, match="--force"):
        run(argv)
    assert run([*argv, "--force"]) == 0


def test_site_init_without_a_terminal_names_the_missing_flag(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="--area: required"):
        run(["site", "init", "--site", "x", "--out", str(tmp_path / "s.json")])


def test_site_init_refuses_impossible_values_via_parse_site(tmp_path: Path) -> None:
    with pytest.raises(SiteError, match="whole number of steps"):
        run(
            [
                "site",
                "init",
                "--site",
                "x",
                "--area",
                "0,0,1.05,1",
                "--step",
                "0.1",
                "--out",
                str(tmp_path / "s.json"),
            ]
        )


def test_site_init_asks_on_a_terminal(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    site_cli.register(parser.add_subparsers())
    ns = parser.parse_args(["site", "init", "--out", str(tmp_path / "s.json")])
    answers = iter(["lab2", "0,0,4", "0,0,4,4", "", "", "", "", "", "", "", "A1:0,0 A2:4,4,3"])
    spec = site_cli.spec_from_args(ns, interactive=True, ask=lambda q: next(answers))
    assert (spec.site, spec.area, spec.step) == (
        "lab2",
        (0.0, 0.0, 4.0, 4.0),
        0.1,
    )  # a bad area asked again
    assert [a.id for a in spec.antennas] == ["A1", "A2"] and spec.antennas[1].z == 3.0
    assert spec.camera.yaw_deg is None


# -- show -------------------------------------------------------------------------------------
def test_site_show_writes_a_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    site_file = tmp_path / "site.json"
    site_file.write_text(default_site().to_json())
    png = tmp_path / "top.png"
    assert run(["site", "show", str(site_file), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    out = capsys.readouterr().out
    assert "grid 80 × 80 cells" in out and "antenna A4" in out


def test_plot_site_without_antennas(tmp_path: Path) -> None:
    site = default_site().model_copy(update={"antennas": ()})
    assert plot_site(site, tmp_path / "a.svg").read_text().lstrip().startswith("<?xml")


@pytest.mark.parametrize("flag", ["-o", "--out", "--output"])
def test_init_takes_the_output_flag_of_the_other_commands(tmp_path: Path, flag: str) -> None:
    """``-o`` and ``--output`` as for simulate, record, calibrate and demo; ``--out`` kept."""
    out = tmp_path / "s.json"
    argv = [
        "site", "init", "--site", "hall", "--area", "0,0,10,6", "--step", "0.25",
        "--camera-at=-0.5,-0.5", "--camera-height", "3.5", "--camera-tilt", "30",
        "--camera-hfov", "100", "--antenna", "A1:0,0", "--antenna", "A2:10,6,2",
        flag, str(out),
    ]  # fmt: skip
    assert run(argv) == 0
    assert load_site(out).site == "hall"
