"""``rgbw record`` and a publisher whose clock is far ahead (``serve/record.py``, *Clocks*).

One gateway an hour ahead moved the reorder buffer's horizon an hour on: every other message
was then written at once in arrival order and any slightly out-of-order one was dropped as late.
A gateway a few seconds ahead did the same on a smaller scale; so did one behind, the other way.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rgbw_service.cli import record as record_cli
from rgbw_service.cli.main import main
from rgbw_service.recording import Recording
from rgbw_service.serve.record import Recorder
from rgbw_service.site.default import default_site
from rgbw_service.transport import free_port
from rgbw_service.wire import RssSample, encode, keys

NOW = 1_800_000_000_000  # the recorder's (injected) wall clock, UNIX ms
HOUR = 3_600_000


def _rss(t: int, device: str = "aa:bb") -> tuple[str, bytes]:
    return keys.rss("lab", device), encode(RssSample(t=t, device=device, rss={"A1": -60.0}))


def _times(directory: Path) -> list[tuple[str, int]]:
    return [(p["device"], p["t"]) for _, _, p in Recording(directory).iter_raw()]


def test_a_publisher_an_hour_ahead_is_counted_future_and_reordering_goes_on(
    tmp_path: Path,
) -> None:
    clock = [NOW]
    rec = Recorder(tmp_path / "r", default_site(), reorder_ms=2000, clock=lambda: clock[0])
    rec.add(*_rss(NOW - 50))
    rec.add(*_rss(NOW + HOUR, "gw"))  # a gateway whose clock is an hour ahead
    for dt in (100, 300, 200, 400):  # 200 arrives after 300: reordered, not late
        clock[0] = NOW + dt + 20
        rec.add(*_rss(NOW + dt))
    rec.add(*_rss(NOW + HOUR + 500, "gw"))
    rec.close()
    assert rec.counters == {"written": 5, "future": 2}
    assert _times(tmp_path / "r") == [("aa:bb", NOW + dt) for dt in (-50, 100, 200, 300, 400)]


def test_past_times_are_reordered_as_before(tmp_path: Path) -> None:
    """A replay with the recorded (past) times: far behind the recorder's clock, all kept."""
    rec = Recorder(tmp_path / "r", default_site(), reorder_ms=100, clock=lambda: NOW)
    for t in (1_000, 1_050, 1_020, 1_200, 1_130, 1_010):  # 1_010 after 1_200 was seen: late
        rec.add(*_rss(t))
    rec.close()
    assert rec.counters == {"written": 5, "late": 1}
    assert [t for _, t in _times(tmp_path / "r")] == [1_000, 1_020, 1_050, 1_130, 1_200]


def test_capture_time_running_faster_than_the_wall_clock_is_recorded(tmp_path: Path) -> None:
    """``rgbw replay --retime --speed 10``: capture time runs ahead of the recorder's clock
    (here by up to 90 s), step by step; nothing is future."""
    clock = [NOW]
    rec = Recorder(tmp_path / "r", default_site(), reorder_ms=0, clock=lambda: clock[0])
    for k in range(1001):
        clock[0] = NOW + 10 * k
        rec.add(*_rss(NOW + 100 * k))
    rec.close()
    assert rec.counters == {"written": 1001}


def test_the_summary_line_counts_future(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    class Ahead(Recorder):
        def __init__(self, *a: Any, **kw: Any) -> None:
            super().__init__(*a, **kw, clock=lambda: NOW)
            self.add(*_rss(NOW))
            self.add(*_rss(NOW + HOUR, "gw"))

    monkeypatch.setattr(record_cli, "Recorder", Ahead)
    site = tmp_path / "site.json"
    site.write_text(default_site().to_json(), encoding="utf-8")
    loopback = ["--no-multicast-scouting", "--listen", f"tcp/127.0.0.1:{free_port()}"]
    out = tmp_path / "rec"
    assert main(["record", "--site", str(site), "-o", str(out), "--seconds", "0.2", *loopback]) == 0
    assert "wrote 1 records; late 0, invalid 0, future 1" in capsys.readouterr().out
    assert _times(out) == [("aa:bb", NOW)]


def test_a_pause_in_a_fast_replay_is_no_clock_ahead(tmp_path: Path) -> None:
    """Capture time 10 times as fast as the recorder's clock, then a 200 s pause of the
    recording (20 s of the wall clock): the records after it are written, not future."""
    clock = [NOW]
    rec = Recorder(tmp_path / "r", default_site(), reorder_ms=0, clock=lambda: clock[0])
    times = [NOW + 100 * k for k in range(300)] + [NOW + 230_000 + 100 * k for k in range(10)]
    for t in times:
        clock[0] = NOW + (t - NOW) // 10
        rec.add(*_rss(t))
    rec.close()
    assert rec.counters == {"written": len(times)}


def _two_publishers(tmp_path: Path, offset_ms: int) -> Recorder:
    """A phone every 100 ms delivered 0–300 ms late (so out of order), and a gateway every
    200 ms whose clock is ``offset_ms`` off the recorder's; 60 s."""
    rng = np.random.default_rng(0)
    events = [
        (NOW + 100 * k + int(rng.integers(0, 300)), "aa:bb", NOW + 100 * k) for k in range(600)
    ]
    events += [
        (NOW + 200 * k + int(rng.integers(0, 50)), "gw", NOW + 200 * k + offset_ms)
        for k in range(300)
    ]
    clock = [NOW]
    rec = Recorder(tmp_path / "r", default_site(), reorder_ms=2000, clock=lambda: clock[0])
    for arrival, device, t in sorted(events):
        clock[0] = arrival
        rec.add(*_rss(t, device))
    rec.close()
    return rec


@pytest.mark.parametrize("offset_ms", [3000, 9000, -1500, -5000])
def test_a_publisher_seconds_off_makes_no_other_message_late(
    tmp_path: Path, offset_ms: int
) -> None:
    """A gateway 3 s ahead made 583 of the phone's 600 messages late: the horizon followed
    the newest capture time of all. It follows the slowest active key now."""
    rec = _two_publishers(tmp_path, offset_ms)
    assert rec.counters == {"written": 900}
    times = _times(tmp_path / "r")
    assert [t for d, t in times if d == "aa:bb"] == [NOW + 100 * k for k in range(600)]
    assert [t for _, t in times] == sorted(t for _, t in times)


def test_a_late_message_is_logged_once_per_key(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    rec = Recorder(tmp_path / "r", default_site(), reorder_ms=0, clock=lambda: NOW)
    with caplog.at_level(logging.WARNING):
        for t in (NOW, NOW - 10, NOW - 20, NOW - 30):
            rec.add(*_rss(t))
    rec.close()
    assert rec.counters == {"written": 1, "late": 3}
    (line,) = [r.getMessage() for r in caplog.records if "older than" in r.getMessage()]
    assert line.endswith("further late ones of this key are only counted")
