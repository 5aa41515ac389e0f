"""rgbw simulate: a site it cannot simulate, bad output paths and video flags are refused
before anything is simulated."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rgbw_service.cli.main import main
from rgbw_service.site.default import default_site


def _site(path: Path, antennas: int) -> Path:
    data = json.loads(default_site().to_json())
    base = data["antennas"][0]
    data["antennas"] = [dict(base, id=f"A{i}", x=float(i)) for i in range(antennas)]
    path.write_text(json.dumps(data))
    return path


def _fails(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(["simulate", "--seconds", "0.2", *argv]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    return err


@pytest.mark.parametrize("antennas", [0, 5])
def test_site_antenna_count_names_the_site(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], antennas: int
) -> None:
    site = _site(tmp_path / "s.json", antennas)
    err = _fails(["--site", str(site), "-o", str(tmp_path / "rec")], capsys)
    assert f"--site {site}: the simulator simulates sites with 1 to 4 antennas" in err
    assert f"this site lists {antennas}" in err and "--antennas" not in err
    assert not (tmp_path / "rec").exists()


def test_output_that_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "truth.csv"
    f.write_text("t\n")
    assert "-o/--output" in _fails(["-o", str(f)], capsys)
    assert "-o/--output" in _fails(["-o", str(f / "sub")], capsys)
    assert f.read_text() == "t\n"


@pytest.mark.parametrize(
    ("video", "expected"),
    [
        ("v.txt", "--video: expected a file name ending in .avi or .mkv"),
        ("v", "--video: expected a file name ending in .avi or .mkv"),
        ("file/v.avi", "is a file, not a directory"),
    ],
)
def test_video_path_is_checked_before_simulating(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], video: str, expected: str
) -> None:
    (tmp_path / "file").write_text("")
    rec = tmp_path / "rec"
    assert expected in _fails(["-o", str(rec), "--video", str(tmp_path / video)], capsys)
    assert not rec.exists()


def test_video_flags_without_video_and_too_large_a_scale(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = tmp_path / "rec"
    err = _fails(["-o", str(rec), "--video-scale", "2"], capsys)
    assert "--video-scale: only with --video" in err
    err = _fails(["-o", str(rec), "--video-lead-in", "2"], capsys)
    assert "--video-lead-in: only with --video" in err
    err = _fails(
        ["-o", str(rec), "--video", str(tmp_path / "v.avi"), "--video-scale", "30"], capsys
    )
    assert "--video-scale: 30 × the mask size 160×120" in err
    assert not rec.exists()


def test_people_limit_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    err = _fails(["--people", "61", "-o", str(tmp_path / "rec")], capsys)
    assert "--people: input should be less than or equal to 60 (got 61)" in err


def test_crowd_flags_are_refused_with_calibration(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "walk"
    argv = ["--calibration", "--people", "3", "--w-fraction", "0.5", "-o", str(out)]
    err = _fails(argv, capsys)
    assert "--people, --w-fraction: not with --calibration" in err
    assert not out.exists()
    # without them the walk is simulated, and a scene still defaults to 10 people
    assert main(["simulate", "--calibration", "--seconds", "0.2", "-o", str(out)]) == 0
    assert main(["simulate", "--seconds", "0.2", "-o", str(tmp_path / "scene")]) == 0
    meta = json.loads((tmp_path / "scene" / "meta.json").read_text())
    assert meta["config"]["people"] == 10


def test_an_old_recording_is_replaced_only_with_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "scene"
    video = out / "video.avi"
    first = ["--seed", "1", "-o", str(out), "--video", str(video), "--video-scale", "1"]
    assert main(["simulate", "--seconds", "0.2", *first]) == 0
    old = (out / "truth.csv").read_bytes()
    err = _fails(["--seed", "2", "-o", str(out)], capsys)
    assert "-o/--output" in err and "pass --force" in err
    assert (out / "truth.csv").read_bytes() == old  # nothing touched
    # --force replaces the recording and the video this command writes again
    again = ["--seed", "2", "-o", str(out), "--video", str(video), "--video-scale", "1"]
    assert main(["simulate", "--seconds", "0.2", "--force", *again]) == 0
    assert (out / "truth.csv").read_bytes() != old
    # without --video, the old video is a file --force does not delete
    (out / "notes.txt").write_text("mine")
    err = _fails(["--seed", "3", "-o", str(out), "--force"], capsys)
    assert "notes.txt" in err and "video.avi" in err
    assert (out / "notes.txt").exists()


def test_every_bad_flag_is_reported_each_on_its_own_prefixed_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "rec"
    argv = ["simulate", "--people", "0", "--seconds", "0", "--fps", "-1", "-o", str(out)]
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert [line.split(":")[1] for line in lines] == [" error"] * 3, lines
    flags = [line.removeprefix("rgbw simulate: error: ").split(":")[0] for line in lines]
    assert flags == ["--people", "--seconds", "--fps"]
    assert "(got 0)" in lines[0] and "(got -1.0)" in lines[2]
    assert not out.exists()


def test_a_site_file_with_two_problems_gives_two_prefixed_lines(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads(default_site().to_json())
    data["ground"]["step"] = -1
    data["cameras"][0]["width"] = 0
    path = tmp_path / "site.json"
    path.write_text(json.dumps(data))
    assert main(["site", "show", str(path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith(f"rgbw site show: error: {path}: ground.step: ")
    assert lines[1].startswith(f"rgbw site show: error: {path}: cameras.0.width: ")
