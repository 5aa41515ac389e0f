"""Writing a recording when the disk fills up or the file goes away (``rgbw record``,
``rgbw simulate``): the recording keeps its whole records and stays readable, the error names
the file and the cause, nothing lost is left uncounted, and no traceback.

A full disk is simulated by giving ``stream.msgpack`` a byte budget: the file object the writer
opens writes up to it (the last write in part, as a filling disk does) and then raises
``OSError(ENOSPC)``.
"""

from __future__ import annotations

import builtins
import errno
import io
from pathlib import Path
from typing import Any

import pytest

from rgbw_service.cli import record as record_cli
from rgbw_service.cli.main import main
from rgbw_service.errors import RecordingError
from rgbw_service.recording import Recording, RecordingWriter
from rgbw_service.recording import writer as writer_module
from rgbw_service.serve.record import Recorder
from rgbw_service.site.default import default_site
from rgbw_service.transport import free_port
from rgbw_service.wire import RssSample, encode, keys

NOW = 1_800_000_000_000
ENOSPC = "No space left on device"


class _FullDisk(io.RawIOBase):
    """A file that takes ``budget`` bytes, then fails with ENOSPC."""

    def __init__(self, raw: io.FileIO, budget: int) -> None:
        self.raw, self.budget = raw, budget

    def writable(self) -> bool:
        return True

    def fileno(self) -> int:
        return self.raw.fileno()

    def write(self, b: Any) -> int:
        if self.budget <= 0:
            raise OSError(errno.ENOSPC, ENOSPC)
        data = bytes(memoryview(b)[: self.budget])
        n = self.raw.write(data) or 0
        self.budget -= n
        return n

    def close(self) -> None:
        self.raw.close()
        super().close()


def _disk_fills(monkeypatch: pytest.MonkeyPatch, name: str, budget: int) -> None:
    """The writer's ``name`` takes ``budget`` bytes before the disk is full."""
    real = builtins.open

    def fake(file: Any, mode: str = "r", buffering: int = -1, **kw: Any) -> Any:
        if Path(file).name != name or "w" not in mode:
            return real(file, mode, buffering, **kw)
        raw = _FullDisk(real(file, "wb", buffering=0), budget)
        if buffering == 0:
            return raw
        buffered = io.BufferedWriter(raw)
        if "b" in mode:
            return buffered
        return io.TextIOWrapper(buffered, encoding=kw.get("encoding"), newline=kw.get("newline"))

    monkeypatch.setattr(writer_module, "open", fake, raising=False)


def _rss(t: int) -> tuple[str, bytes]:
    return keys.rss("lab", "aa:bb"), encode(RssSample(t=t, device="aa:bb", rss={"A1": -60.0}))


def _count(directory: Path) -> int:
    return sum(1 for _ in Recording(directory).iter_raw())  # a truncated tail would raise


def test_a_full_disk_ends_the_recording_with_its_whole_records_readable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _disk_fills(monkeypatch, "stream.msgpack", 20_000)
    rec = Recorder(tmp_path / "r", default_site(), reorder_ms=100, clock=lambda: NOW)
    for k in range(1000):
        rec.add(*_rss(NOW - 100_000 + 10 * k))  # raises nothing: the failure is kept
    assert rec.error is not None
    rec.add(*_rss(NOW))  # after the failure: counted, not written
    rec.close()
    written, unwritten = rec.counters["written"], rec.counters["unwritten"]
    assert written > 0 and written == _count(tmp_path / "r")  # the summary counts what is kept
    assert written + unwritten == 1001  # every message taken is one or the other
    failure = rec.failure()
    assert failure is not None
    text = str(failure)
    assert str(tmp_path / "r" / "stream.msgpack") in text and ENOSPC in text
    assert f"keeps the {written} records before, whole" in text
    assert f"{unwritten} messages received were not written" in text


def test_a_failure_at_close_keeps_the_records_written_before(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The reorder buffer written at the end meets the full disk."""
    _disk_fills(monkeypatch, "stream.msgpack", 150)
    rec = Recorder(tmp_path / "r", default_site(), reorder_ms=10**9, clock=lambda: NOW)
    for k in range(20):
        rec.add(*_rss(NOW - 1000 + k))
    assert rec.error is None
    rec.close()
    assert rec.error is not None
    assert rec.counters["written"] == _count(tmp_path / "r") > 0
    assert rec.counters["written"] + rec.counters["unwritten"] == 20


def test_a_stream_removed_while_recording_is_an_error_not_a_silent_loss(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "r", default_site(), reorder_ms=0, clock=lambda: NOW)
    rec.add(*_rss(NOW - 10))
    (tmp_path / "r" / "stream.msgpack").unlink()  # e.g. rm -r of the directory
    rec.add(*_rss(NOW - 5))
    rec.close()
    failure = rec.failure()
    assert failure is not None and "was removed while it was written" in str(failure)
    assert rec.counters == {"written": 0, "unwritten": 2}


def test_the_writer_raises_the_same_error_after_a_failure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _disk_fills(monkeypatch, "stream.msgpack", 100)
    w = RecordingWriter(tmp_path / "r", default_site(), truth=False)
    with pytest.raises(RecordingError, match=ENOSPC) as first:
        for k in range(1000):
            key, payload = _rss(NOW + k)
            w.write_raw(key, NOW + k, payload)
    key, payload = _rss(NOW + 5000)
    with pytest.raises(RecordingError) as again:
        w.write_raw(key, NOW + 5000, payload)
    assert str(again.value) == str(first.value)
    w.close()  # closes the file, raises nothing more
    assert _count(tmp_path / "r") == w.records


def test_rgbw_record_on_a_full_disk_prints_the_summary_and_exits_2(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    class Busy(Recorder):
        """Takes 1000 messages as soon as it opens (a busy bus)."""

        def __init__(self, *a: Any, **kw: Any) -> None:
            super().__init__(*a, **kw, clock=lambda: NOW)
            for k in range(1000):
                self.add(*_rss(NOW - 100_000 + 10 * k))

    _disk_fills(monkeypatch, "stream.msgpack", 20_000)
    monkeypatch.setattr(record_cli, "Recorder", Busy)
    site = tmp_path / "site.json"
    site.write_text(default_site().to_json(), encoding="utf-8")
    out = tmp_path / "rec"
    loopback = ["--no-multicast-scouting", "--listen", f"tcp/127.0.0.1:{free_port()}"]
    argv = ["record", "--site", str(site), "-o", str(out), "--seconds", "30", *loopback]
    assert main([*argv, "--reorder-ms", "100"]) == 2  # at once, not after 30 s
    captured = capsys.readouterr()
    kept = _count(out)
    assert f"wrote {kept} records; late 0, invalid 0, future 0" in captured.out
    (line,) = captured.err.strip().splitlines()
    assert line.startswith(f"rgbw record: error: {out / 'stream.msgpack'}: cannot write: {ENOSPC}")
    assert f"{1000 - kept} messages received were not written" in line


def test_simulate_on_a_full_disk_removes_the_incomplete_recording(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A shorter recording whose meta.json says --seconds must not pass for a whole one."""
    _disk_fills(monkeypatch, "stream.msgpack", 30_000)
    out = tmp_path / "rec"
    assert main(["simulate", "--seconds", "3", "--people", "2", "-o", str(out)]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(
        f"rgbw simulate: error: {out / 'stream.msgpack'}: cannot write: {ENOSPC}"
    )
    assert line.endswith(f"removed the incomplete recording in {out}")
    assert not out.exists()  # the run made it


def test_simulate_with_truth_csv_failing_keeps_an_existing_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _disk_fills(monkeypatch, "truth.csv", 500)
    out = tmp_path / "rec"
    out.mkdir()
    assert main(["simulate", "--seconds", "2", "--people", "2", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{out / 'truth.csv'}: cannot write: {ENOSPC}" in err and "Traceback" not in err
    assert out.is_dir() and not any(out.iterdir())
