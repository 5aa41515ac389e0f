"""Whose clock is off: the fuser names the devices of late, expired and future RSS samples, with
their offset from the camera's timeline, for the status queryable (stream/clocks.py)."""

from __future__ import annotations

import numpy as np
import pytest

from rgbw_service.errors import InputError
from rgbw_service.stream.clocks import ClockWatch
from rgbw_service.stream.fuser import Fuser
from rgbw_service.wire import FgFrame, RssSample

MASK = np.zeros((2, 2), dtype=bool)
DELAY = 40  # network delay of every message, ms
PERIOD = 66  # 15 frames/s


def _run(offsets: dict[str, int], seconds: float = 20.0) -> Fuser:
    """A camera on time and one device per entry of ``offsets`` (its clock's offset, ms: < 0
    behind), each sending a sample every 200 ms."""
    fu = Fuser(window_ms=1000, wait_ms=150)
    for k in range(int(seconds * 1000 / PERIOD)):
        t = 1_000_000 + k * PERIOD
        fu.push(FgFrame(t=t, camera="cam0", mask=MASK), t + DELAY)
        if k % 3 == 0:
            for dev, off in offsets.items():
                fu.push(RssSample(t=t + off, device=dev, rss={"A1": -60.0}), t + DELAY)
    return fu


def test_a_gateway_behind_is_named_with_its_offset() -> None:
    fu = _run({"on-time": 0, "behind-5s": -5000, "ahead-15s": 15_000, "behind-400ms": -400})
    now = 1_000_000 + 20_000
    rows = {r["device"]: r for r in fu.clocks.report(now)}
    assert "on-time" not in rows
    behind = rows["behind-5s"]
    assert behind["expired"] == behind["samples"] > 80 and behind["late"] == behind["future"] == 0
    assert -5000 - DELAY - 50 <= behind["offset_ms"] <= -5000 + 50
    ahead = rows["ahead-15s"]
    assert ahead["future"] == ahead["samples"] > 80
    assert 15_000 - DELAY - 50 <= ahead["offset_ms"] <= 15_000 + 50
    # 400 ms behind: inside the window, but after its frames were released
    slow = rows["behind-400ms"]
    assert slow["late"] == slow["samples"] > 80 and slow["expired"] == 0
    assert -400 - DELAY - 50 <= slow["offset_ms"] <= -400 + 50
    # the counters agree with what the watch noted
    assert fu.counters["expired_rss"] == behind["samples"]
    assert fu.counters["future_rss"] == ahead["samples"]
    assert fu.counters["late_rss"] == slow["samples"]


def test_only_the_horizon_counts_and_quiet_devices_are_forgotten() -> None:
    w = ClockWatch(horizon_ms=1000)
    for t in range(0, 3000, 100):
        w.note("a", "expired", -5000, t)
    w.note("b", "late", -300, 2950)
    rows = w.report(3000)
    assert [r["device"] for r in rows] == ["a", "b"]  # most samples first
    assert rows[0]["samples"] == 9 and rows[0]["last_ms_ago"] == 100  # 2100 … 2900 ms
    assert rows[1] == {
        "device": "b",
        "samples": 1,
        "late": 1,
        "expired": 0,
        "future": 0,
        "offset_ms": -300,
        "last_ms_ago": 50,
    }
    assert w.report(5000) == [] and w.report(5000, top=3) == []


def test_the_watch_is_bounded() -> None:
    w = ClockWatch(max_devices=3)
    for i in range(10):
        w.note(f"d{i}", "future", 20_000, 1000 + i)
    assert sorted(r["device"] for r in w.report(2000)) == ["d7", "d8", "d9"]
    assert len(w.report(2000, top=2)) == 2
    w = ClockWatch(horizon_ms=100)
    for t in range(100_000):  # one device, noted at every ms: only the horizon is kept
        w.note("x", "late", None, t)
    assert w.report(100_000)[0]["samples"] == 99


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"horizon_ms": 0}, "horizon_ms: expected a positive number of ms, got 0"),
        ({"max_devices": 0}, "max_devices: expected 1 or more, got 0"),
    ],
)
def test_bad_settings_are_refused(kwargs: dict[str, int], message: str) -> None:
    with pytest.raises(InputError, match=message):
        ClockWatch(**kwargs)


def test_an_unknown_reason_is_refused() -> None:
    with pytest.raises(InputError, match="reason: expected one of late, expired, future, got 'x'"):
        ClockWatch().note("d", "x", 0, 0)


def test_the_offset_is_nil_until_a_timeline_is_known() -> None:
    w = ClockWatch()
    w.note("d", "expired", None, 10)
    assert w.report(20)[0]["offset_ms"] is None
    w.note("d", "expired", -4000, 30)
    w.note("d", "expired", None, 40)  # an unknown offset keeps the last known one
    assert w.report(50)[0]["offset_ms"] == -4000
