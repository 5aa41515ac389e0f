"""The streaming commands' user errors, output directory, replay of outputs and start-up wait."""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import zenoh
from serve_fakes import T0, write_scene

from rgbw_service.camera.subtract import ForegroundExtractor
from rgbw_service.cli import serve as serve_cli
from rgbw_service.cli.main import build_parser, main
from rgbw_service.errors import InputError
from rgbw_service.recording import Recording, RecordingWriter
from rgbw_service.recording.output import prepare_output
from rgbw_service.serve.record import Recorder
from rgbw_service.serve.replay import first_time, replay
from rgbw_service.site.default import default_site
from rgbw_service.stream.fuser import Fuser
from rgbw_service.transport import MemoryPublisher, build_config, free_port, loopback_settings
from rgbw_service.wire import FgFrame, keys

DOCS = Path(__file__).resolve().parent.parent / "docs"


def _loopback() -> list[str]:
    return ["--no-multicast-scouting", "--listen", f"tcp/127.0.0.1:{free_port()}"]


@pytest.fixture
def no_session(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if a command opens a Zenoh session (bad flags must be refused before)."""

    def refuse(*_: Any, **__: Any) -> None:
        raise AssertionError("a Zenoh session was opened")

    monkeypatch.setattr(zenoh, "open", refuse)


def _old_recording(directory: Path) -> None:
    write_scene(directory, frames=3)
    (directory / "meta.json").write_text('{"schema": "rgbw.sim/1"}', encoding="utf-8")


# -- rgbw record -o ---------------------------------------------------------------------------
def test_record_refuses_an_existing_recording_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_session: None
) -> None:
    out = tmp_path / "over"
    _old_recording(out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    site = str(out / "site.json")
    assert main(["record", "--site", site, "-o", str(out), "--seconds", "1", *_loopback()]) == 2
    err = capsys.readouterr().err
    assert f"-o {out}: the directory exists and is not empty; pass --force" in err
    assert "Traceback" not in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_record_refuses_a_file_as_output(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_session: None
) -> None:
    _old_recording(tmp_path / "rec")
    truth = tmp_path / "rec" / "truth.csv"
    site = str(tmp_path / "rec" / "site.json")
    assert main(["record", "--site", site, "-o", str(truth), *_loopback()]) == 2
    assert f"-o {truth}: exists and is not a directory" in capsys.readouterr().err


def test_force_replaces_only_a_recording(tmp_path: Path) -> None:
    out = tmp_path / "over"
    _old_recording(out)
    prepare_output(out, force=True)
    assert list(out.iterdir()) == []
    prepare_output(tmp_path / "new")  # a new directory is fine, and is not created here
    assert not (tmp_path / "new").exists()
    _old_recording(out)
    (out / "video.avi").write_bytes(b"x")
    with pytest.raises(InputError, match=r"not part of a recording \(video\.avi\)"):
        prepare_output(out, force=True)
    assert (out / "truth.csv").is_file() and (out / "video.avi").is_file()


def test_record_force_leaves_no_stale_truth(tmp_path: Path) -> None:
    out = tmp_path / "over"
    _old_recording(out)
    args = build_parser().parse_args(
        ["record", "--site", str(out / "site.json"), "-o", str(out), "--force", *_loopback()]
    )
    stop = threading.Event()
    stop.set()  # record nothing: the directory must still hold a consistent recording
    assert args.func(args, stop) == 0
    assert sorted(p.name for p in out.iterdir()) == ["site.json", "stream.msgpack"]
    assert not Recording(out).has_truth


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--seconds", "-1"], "--seconds: expected a positive number of seconds, got -1"),
        (["--seconds", "0"], "--seconds: expected a positive number of seconds, got 0"),
        (["--reorder-ms", "-5"], "--reorder-ms: expected 0 or more ms, got -5"),
    ],
)
def test_record_refuses_bad_values_before_a_session(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    no_session: None,
    flags: list[str],
    message: str,
) -> None:
    write_scene(tmp_path / "in", frames=2)
    site = str(tmp_path / "in" / "site.json")
    assert main(["record", "--site", site, "-o", str(tmp_path / "o"), *flags]) == 2
    err = capsys.readouterr().err
    assert f"rgbw record: error: {message}" in err and "Traceback" not in err


def test_recorder_and_fuser_raise_input_errors() -> None:
    with pytest.raises(InputError, match="reorder_ms"):
        Recorder("/nonexistent/never-written", default_site(), reorder_ms=-5)
    with pytest.raises(InputError, match="window_ms"):
        Fuser(window_ms=0)
    with pytest.raises(InputError, match="wait_ms"):
        Fuser(wait_ms=-1)


# -- rgbw-serve ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--window-ms", "0"], "--window-ms: expected a positive number of ms, got 0"),
        (["--wait-ms", "-1"], "--wait-ms: expected 0 or more ms, got -1"),
        (["--skew-ms", "0"], "--skew-ms: expected a positive number of ms, got 0"),
        (["--identity-ttl-s", "nan"], "--identity-ttl-s: expected a positive time, got nan s"),
        (["--camera", "nope"], "--camera: site 'lab' has no camera 'nope'"),
        (["--state-dir", "st"], "--state-dir: only with self-calibration, which needs --model"),
        # the default method, the cascade, needs a model: said before any session opens
        (["--method", "cascade"], "--model: method 'cascade' needs a fitted radio model"),
        (["--model", "missing.json"], "--model missing.json: no such file"),
        # an identity method without a model would be ignored: refused instead
        (["--identity", "hungarian"], "--identity hungarian: needs --model"),
    ],
)
def test_serve_refuses_bad_values_before_a_session(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    no_session: None,
    flags: list[str],
    message: str,
) -> None:
    write_scene(tmp_path, frames=2)
    base = ["--site", str(tmp_path / "site.json"), "--method", "trilateration", *flags]
    assert serve_cli.main([*base, *_loopback()]) == 2  # the rgbw-serve console script
    err = capsys.readouterr().err
    assert f"rgbw-serve: error: {message}" in err and "Traceback" not in err
    assert main(["serve", *base, *_loopback()]) == 2
    assert f"rgbw serve: error: {message}" in capsys.readouterr().err


def _flags(text: str) -> list[str]:
    return re.findall(r"(?<![\w-])--?[a-z][a-z-]*", text)


def test_serve_doc_usage_matches_the_parser(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "100")
    usage = serve_cli.build_parser().format_usage()
    doc = (DOCS / "serve.md").read_text(encoding="utf-8")
    block = doc.split("```", 2)[1]
    assert "usage: rgbw-serve" in block
    assert _flags(block) == _flags(usage)
    assert " ".join(block.split()) == " ".join(usage.split())


# -- rgbw camera --------------------------------------------------------------------------------
def _video(path: Path, frames: int) -> Path:
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15, (320, 240))
    rng = np.random.default_rng(0)
    for _ in range(frames):
        vw.write(rng.integers(60, 200, (240, 320, 3), dtype=np.uint8))
    vw.release()
    return path


def test_camera_refuses_negative_learning_frames(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_session: None
) -> None:
    site = tmp_path / "site.json"
    site.write_text(default_site().to_json(), encoding="utf-8")
    argv = ["camera", "--site", str(site), "--camera", "cam0", "--source", "x.avi"]
    assert main([*argv, "--learning-frames", "-1"]) == 2
    err = capsys.readouterr().err
    assert "rgbw camera: error: --learning-frames: expected 0 or more frames, got -1" in err
    with pytest.raises(InputError, match="learning_frames"):
        ForegroundExtractor(learning_frames=-1)


def test_camera_names_the_flag_of_an_unknown_camera(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], no_session: None
) -> None:
    site = tmp_path / "site.json"
    site.write_text(default_site().to_json(), encoding="utf-8")
    argv = ["camera", "--site", str(site), "--camera", "nope", "--source", "0"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "rgbw camera: error: --camera: site 'lab' has no camera 'nope'" in err


def test_camera_warns_when_the_source_ends_during_learning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    site = tmp_path / "site.json"
    site.write_text(default_site().to_json(), encoding="utf-8")
    video = _video(tmp_path / "v.avi", frames=5)
    argv = ["camera", "--site", str(site), "--camera", "cam0", "--source", str(video)]
    args = build_parser().parse_args([*argv, "--learning-frames", "100", "--max-fps", "1000"])
    assert args.func(args, threading.Event()) == 0
    out = capsys.readouterr()
    assert "captured 5, published 0" in out.out
    assert (
        "rgbw camera: warning: the source ended after 5 frame(s), all used for background "
        "learning (--learning-frames 100): no mask was published"
    ) in out.err


# -- rgbw replay --------------------------------------------------------------------------------
def _with_outputs(directory: Path) -> Recording:
    """Two frames, each followed by what `rgbw record --outputs` records of the daemon."""
    site = default_site()
    with RecordingWriter(directory, site, truth=False) as w:
        w.write_payload(keys.occupancy(site.site), {"t": T0 - 10, "people": []})
        for k in range(2):
            t = T0 + 66 * k
            w.write(FgFrame(t=t, camera="cam0", mask=np.zeros((120, 160), dtype=bool)))
            w.write_payload(keys.occupancy(site.site), {"t": t, "people": []})
            w.write_payload(keys.identity(site.site, "aa:bb"), {"t": t, "device": "aa:bb"})
    return Recording(directory)


def test_replay_skips_recorded_outputs_unless_asked(tmp_path: Path) -> None:
    rec = _with_outputs(tmp_path / "rec")
    pub = MemoryPublisher()
    stats = replay(rec, pub, speed=float("inf"))
    assert [k for k, _ in pub.sent] == [keys.fg("lab", "cam0")] * 2
    assert stats.published == 2 and stats.skipped_outputs == 5
    assert first_time(rec) == T0  # retiming starts at the first published record
    everything = MemoryPublisher()
    stats = replay(rec, everything, speed=float("inf"), outputs=True)
    assert stats.published == 7 and stats.skipped_outputs == 0
    assert sum(keys.is_output(k) for k, _ in everything.sent) == 5


def _run_replay(argv: list[str]) -> None:
    args = build_parser().parse_args(["replay", *argv])
    th = threading.Thread(target=args.func, args=(args,))  # not the main thread: no signals
    th.start()
    th.join(timeout=20)
    assert not th.is_alive()


def test_replay_cli_warns_without_subscribers_and_counts_skipped_outputs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _with_outputs(tmp_path / "rec")
    _run_replay(
        [str(tmp_path / "rec"), "--speed", "inf", "--wait-subscribers", "0.1", *_loopback()]
    )
    out = capsys.readouterr()
    assert "no subscriber of rgbw/lab/cam/cam0/fg after 0.1 s (--wait-subscribers)" in out.err
    assert "published 2 records" in out.out and "skipped 5 recorded output records" in out.out


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--speed", "0"], "--speed: expected a positive factor, got 0"),
        (["--wait-subscribers", "-1"], "--wait-subscribers: expected 0 or more seconds, got -1"),
    ],
)
def test_replay_refuses_bad_values_before_a_session(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    no_session: None,
    flags: list[str],
    message: str,
) -> None:
    write_scene(tmp_path / "rec", frames=2)
    assert main(["replay", str(tmp_path / "rec"), *flags]) == 2
    assert f"rgbw replay: error: {message}" in capsys.readouterr().err


def test_replay_waits_for_a_subscriber_that_comes_late(tmp_path: Path) -> None:
    """Deterministic where the mesh test below is statistical: the only subscriber is declared
    0.8 s after the replay started. Unwaited, an ``--speed inf`` replay of 10 frames is over
    long before that and the subscriber gets nothing; with the start-up wait it gets all."""
    rec = write_scene(tmp_path / "rec", frames=10)
    n = sum(1 for _ in rec.iter_raw())
    port = free_port()
    got: list[int] = []
    with zenoh.open(build_config(loopback_settings(listen=port))) as listener:
        args = build_parser().parse_args(
            ["replay", str(tmp_path / "rec"), "--speed", "inf", "--wait-subscribers", "10",
             "--connect", f"tcp/127.0.0.1:{port}", *_loopback()]
        )  # fmt: skip
        th = threading.Thread(target=args.func, args=(args,))
        started = time.monotonic()
        th.start()
        time.sleep(0.8)
        sub = listener.declare_subscriber("rgbw/lab/**", lambda s: got.append(1))
        th.join(timeout=20)
        assert not th.is_alive()
        deadline = time.monotonic() + 2
        while len(got) < n and time.monotonic() < deadline:
            time.sleep(0.01)
        sub.undeclare()
    assert time.monotonic() - started >= 0.8
    assert len(got) == n


def test_replay_reaches_every_subscriber_of_a_peer_mesh(tmp_path: Path) -> None:
    """A daemon-like peer listens; recorder-like peers connect to it; the replay connects to the
    daemon and learns of the others by gossip. Without the start-up wait about half of such
    runs delivered nothing (or only the later records) to the gossip-found peers; three meshes
    run at once."""
    rec = write_scene(tmp_path / "rec", frames=10)
    n = sum(1 for _ in rec.iter_raw())
    results: list[list[int]] = []

    def mesh() -> None:
        port = free_port()
        with zenoh.open(build_config(loopback_settings(listen=port))) as daemon:
            subs_d = [daemon.declare_subscriber(k, lambda s: None) for k in keys.inputs_all("lab")]
            peers = [zenoh.open(build_config(loopback_settings(connect=[port]))) for _ in range(2)]
            got: list[list[int]] = [[] for _ in peers]
            subs = [
                p.declare_subscriber("rgbw/lab/**", lambda s, g=g: g.append(1))
                for p, g in zip(peers, got, strict=True)
            ]
            time.sleep(0.2)  # the peers' subscribers are declared at the daemon
            connect = ["--connect", f"tcp/127.0.0.1:{port}"]
            _run_replay([str(tmp_path / "rec"), "--speed", "inf", *connect, *_loopback()])
            deadline = time.monotonic() + 2
            while min(map(len, got)) < n and time.monotonic() < deadline:
                time.sleep(0.01)
            results.append([len(g) for g in got])
            for s in [*subs, *subs_d]:
                s.undeclare()
            for p in peers:
                p.close()

    threads = [threading.Thread(target=mesh) for _ in range(3)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=30)
    assert results == [[n, n]] * 3
