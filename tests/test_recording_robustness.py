"""Recordings from elsewhere: a truncated tail, records without a time, masks of the wrong size,
truth.csv that is not UTF-8 or describes frames the stream lacks, repeated frames, no RSS; each
gives one clear error line (exit 2) or is counted, never silently dropped."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest

from rgbw_service.cli.main import main
from rgbw_service.errors import RecordingError
from rgbw_service.methods import MethodInfo, registry
from rgbw_service.recording import Recording, RecordingWriter
from rgbw_service.site.default import default_site
from rgbw_service.stream import FrameBundle
from rgbw_service.transport import free_port
from rgbw_service.wire import FgFrame, keys

FRAMES = 4


def _recording(directory: Path, *, rss: bool = True, repeat_frames: bool = False) -> Path:
    """FRAMES frames of cam0 at 10 Hz with one person in view, and an RSS sample per frame."""
    site = default_site()
    with RecordingWriter(directory, site) as w:
        for k in range(FRAMES):
            t = 1000 + 100 * k
            if rss:
                w.write_payload(
                    keys.rss(site.site, "dev0"), {"t": t, "device": "dev0", "rss": {"A1": -60.0}}
                )
            frame = FgFrame(t=t, camera="cam0", mask=np.zeros((120, 160), dtype=bool))
            w.write(frame)
            if repeat_frames:
                w.write(frame)
            w.write_truth(t, 0, 2.0, 3.0 + 0.1 * k, "dev0")
    return directory


def _append(directory: Path, *records: object) -> None:
    with open(directory / "stream.msgpack", "ab") as f:
        for r in records:
            f.write(msgpack.packb(r, use_bin_type=True))


class _Oracle:
    def __init__(self, rec: Recording) -> None:
        self.by_t = {f.t: f.xy for f in rec.truth_frames()}

    def localize(self, frame: FrameBundle) -> np.ndarray:
        return self.by_t.get(frame.t, np.zeros((0, 2)))


def _eval_error(capsys: pytest.CaptureFixture[str], rec: Path) -> str:
    """Run ``rgbw eval`` expecting exit 2; its one stderr line."""
    assert main(["eval", str(rec), "--method", "trilateration"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rgbw eval: error: "), err
    return err[0]


# -- stream.msgpack -------------------------------------------------------------------------------
GOOD = bytes(
    msgpack.packb(
        ["rgbw/lab/rss/d", {"t": 5, "device": "d", "rss": {"A1": -50.0}}], use_bin_type=True
    )
)


@pytest.mark.parametrize("cut", [1, 2, 16, 20, 30, len(GOOD) - 1])
def test_a_truncated_tail_is_reported_with_where_to_cut(tmp_path: Path, cut: int) -> None:
    """Wherever a killed recorder stopped inside the last record, readers say so (the
    unpacker's position alone does not tell) and give the size of the whole records."""
    _recording(tmp_path)
    (tmp_path / "stream.msgpack").write_bytes(GOOD + GOOD[:cut])
    seen = []
    with pytest.raises(RecordingError) as err:
        for i, _, _ in Recording(tmp_path).iter_raw():
            seen.append(i)
    assert seen == [0]
    assert "record 1: truncated" in str(err.value)
    assert f"cut the file to {len(GOOD)} bytes" in str(err.value)


def test_eval_refuses_a_truncated_tail_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _recording(tmp_path / "rec")
    stream = rec / "stream.msgpack"
    size = stream.stat().st_size
    stream.write_bytes(stream.read_bytes() + b"\x92")  # the recorder died after one byte
    line = _eval_error(capsys, rec)
    assert f"{stream}: record {2 * FRAMES}: truncated" in line
    assert f"cut the file to {size} bytes" in line


@pytest.mark.parametrize(
    ("payload", "got"),
    [
        ({"published": 1, "people": []}, "got no t field"),
        ({"t": 2000.5, "published": 1, "people": []}, "got float 2000.5"),
        ({"t": -1, "published": 1, "people": []}, "got int -1"),
    ],
)
def test_every_record_needs_an_integer_time(tmp_path: Path, payload: object, got: str) -> None:
    """Outputs too: they are replayed and must be in time order like the inputs."""
    rec = _recording(tmp_path)
    _append(rec, [keys.occupancy("lab"), payload])
    with pytest.raises(RecordingError) as err:
        list(Recording(rec).iter_raw())
    assert f"record {2 * FRAMES}: t: expected an integer ≥ 0" in str(err.value)
    assert got in str(err.value)


def test_eval_refuses_a_mask_of_another_size_than_its_camera(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _recording(tmp_path / "rec")
    mask = np.packbits(np.zeros(64, dtype=bool)).tobytes()
    payload = {"t": 5000, "camera": "cam0", "width": 8, "height": 8, "mask": mask}
    _append(rec, [keys.fg("lab", "cam0"), payload])
    line = _eval_error(capsys, rec)
    assert f"stream.msgpack: record {2 * FRAMES}: width, height: expected 160×120" in line
    assert "got 8×8" in line


def test_replay_reads_the_recording_before_opening_a_session(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    rec = _recording(tmp_path / "rec")
    _append(rec, ["rgbw/lab/rss/dev0", {"t": 9000, "device": "dev0", "rss": "loud"}])

    def no_session(*_: object) -> None:
        raise AssertionError("a session was opened for a malformed recording")

    monkeypatch.setattr("rgbw_service.cli.replay.open_session", no_session)
    assert main(["replay", str(rec), "--wait-subscribers", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rgbw replay: error: ")
    assert f"stream.msgpack: record {2 * FRAMES}: rss: expected a map" in err[0]


# -- truth.csv ------------------------------------------------------------------------------------
def test_truth_that_is_not_utf8_names_the_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _recording(tmp_path / "rec")
    (rec / "truth.csv").write_bytes(b"t,person,x,y,device\n1000,0,2.0,3.0,d\xe9v0\n")
    line = _eval_error(capsys, rec)
    assert "truth.csv: line 2: expected UTF-8 text, got byte 0xe9 at column 17" in line


def test_truth_with_a_byte_order_mark_is_read(tmp_path: Path) -> None:
    rec = _recording(tmp_path)
    (rec / "truth.csv").write_bytes(b"\xef\xbb\xbft,person,x,y,device\r\n1000,0,2.0,3.0,\r\n")
    rows = list(Recording(rec).truth_rows())
    assert [(r.t, r.device, r.line) for r in rows] == [(1000, None, 2)]


@pytest.mark.parametrize(
    ("text", "line", "t"),
    [
        ("1000,0,2,3,\n1050,0,2,3,\n", 3, 1050),  # between two frames
        ("1000,0,2,3,\n1300,0,2,3,\n9000,0,2,3,\n9000,1,2,3,\n", 4, 9000),  # after the last
    ],
)
def test_eval_refuses_truth_at_a_time_without_a_frame(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, line: int, t: int
) -> None:
    rec = _recording(tmp_path / "rec")
    (rec / "truth.csv").write_text("t,person,x,y,device\n" + text)
    err = _eval_error(capsys, rec)
    assert f"truth.csv: line {line}: t={t}: expected the time of a frame of camera 'cam0'" in err


# -- what eval counts ---------------------------------------------------------------------------
def test_eval_uses_a_repeated_frame_once_and_counts_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A frame recorded twice (a retried publish) is scored once, as the live fuser drops it;
    scored twice, its copy had no truth and the oracle's detections became false positives."""
    rec = _recording(tmp_path / "rec", repeat_frames=True)
    registry.available()
    info = MethodInfo("test-oracle", "test only", False, lambda site, m: _Oracle(Recording(rec)))
    monkeypatch.setitem(registry._REGISTRY, info.name, info)
    assert main(["eval", str(rec), "--method", info.name, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames"] == FRAMES
    assert out["recall"] == 1.0 and out["precision"] == 1.0
    assert out["left_out"] == {"duplicate_frames": FRAMES}


def test_eval_warns_when_a_method_using_w_has_no_rss(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = _recording(tmp_path / "rec", rss=False)
    assert main(["eval", str(rec), "--method", "trilateration"]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "no RSS samples: trilateration (W only) runs without W" in err
    assert main(["eval", str(rec), "--method", "scoop"]) == 0  # RGB only: nothing to say
    assert "no RSS samples" not in capsys.readouterr().err


# -- rgbw record ----------------------------------------------------------------------------------
def test_record_stops_cleanly_on_sigterm(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``kill`` (SIGTERM, as a service manager stops it) ends the recording as Ctrl-C does:
    the summary is printed and the file closed. Dying on it lost the reorder buffer and the
    file buffer, and could leave a truncated last record."""
    site = tmp_path / "site.json"
    site.write_text(default_site().to_json(), encoding="utf-8")
    out = tmp_path / "rec"
    loopback = ["--no-multicast-scouting", "--listen", f"tcp/127.0.0.1:{free_port()}"]
    fallback: list[int] = []
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGTERM, lambda *_: fallback.append(1))  # if record does not handle it

    def terminate() -> None:
        deadline = time.monotonic() + 5
        while not (out / "stream.msgpack").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGTERM)

    killer = threading.Thread(target=terminate)
    killer.start()
    try:
        start = time.monotonic()
        code = main(["record", "--site", str(site), "-o", str(out), "--seconds", "8", *loopback])
        elapsed = time.monotonic() - start
    finally:
        killer.join()
        for s, h in old.items():
            signal.signal(s, h)
    assert code == 0 and not fallback and elapsed < 6
    assert "wrote 0 records" in capsys.readouterr().out
