"""`rgbw replay`'s timing: loops keep pace with the wall clock, a stop ends a long wait at once,
retiming moves every time of a payload; and replay → record gives back the inputs, shifted."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from serve_fakes import T0, write_scene

from rgbw_service.cli.main import main
from rgbw_service.recording import Recording, RecordingWriter
from rgbw_service.serve.record import Recorder
from rgbw_service.serve.replay import LOOP_GAP_MS, replay
from rgbw_service.site.default import default_site
from rgbw_service.transport import MemoryPublisher, build_config, free_port, loopback_settings
from rgbw_service.wire import FgFrame, keys
from rgbw_service.wire.codec import unpack


class _Clock:
    """A fake wall clock, s, that only ``sleep`` moves."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.now += s


def test_a_loop_keeps_capture_time_in_pace_with_the_wall_clock(tmp_path: Path) -> None:
    """Each pass used to restart its schedule at the end of the previous one while its times
    moved on by the span + 67 ms, so capture time ran 67 ms more ahead of the wall clock each
    pass (a `--retime --loop` demo sent frames from the future after a few minutes)."""
    rec = write_scene(tmp_path / "rec", frames=5)
    clock = _Clock()
    sent: list[tuple[float, int]] = []

    class Pub(MemoryPublisher):
        def put(self, key: str, payload: bytes) -> None:
            sent.append((clock.now * 1000.0, unpack(payload)["t"]))

    for speed in (1.0, 2.0):
        sent.clear()
        clock.now = 0.0
        stats = replay(
            rec, Pub(), speed=speed, loop=True, max_passes=4, clock=clock, sleep=clock.sleep
        )
        assert stats.passes == 4 and len(sent) == 4 * sum(1 for _ in rec.iter_raw())
        times = [t for _, t in sent]
        assert times == sorted(times) and len(set(times)) == len(times)
        for wall_ms, t in sent:  # capture time since the start = speed × wall time since it
            assert (t - T0) == pytest.approx(wall_ms * speed, abs=1e-6)
        span = max(p["t"] for _, _, p in rec.iter_raw()) - T0
        assert times[-1] - T0 == 3 * (span + LOOP_GAP_MS) + span


def test_a_stop_during_a_wait_publishes_nothing_more(tmp_path: Path) -> None:
    """Stopped while waiting for the next record, the replay used to publish it anyway."""
    site = default_site()
    with RecordingWriter(tmp_path / "rec", site, truth=False) as w:
        for t in (1000, 61_000):
            w.write(FgFrame(t=t, camera="cam0", mask=np.zeros((120, 160), dtype=bool)))
    stop = threading.Event()

    def sleep(s: float) -> None:
        stop.set()  # Ctrl-C during the minute between the two frames

    pub = MemoryPublisher()
    stats = replay(Recording(tmp_path / "rec"), pub, sleep=sleep, should_stop=stop.is_set)
    assert stats.published == 1 and len(pub.sent) == 1


def test_retiming_moves_the_published_time_of_outputs_too(tmp_path: Path) -> None:
    """`--retime --outputs` (and every loop pass after the first) shifted `t` only, so a
    consumer's lag `published − t` of a replayed output became minus the shift."""
    site = default_site()
    with RecordingWriter(tmp_path / "rec", site, truth=False) as w:
        for k in range(2):
            t = T0 + 66 * k
            w.write(FgFrame(t=t, camera="cam0", mask=np.zeros((120, 160), dtype=bool)))
            w.write_payload(keys.occupancy(site.site), {"t": t, "published": t + 40, "people": []})
    pub = MemoryPublisher()
    replay(
        Recording(tmp_path / "rec"),
        pub,
        speed=float("inf"),
        loop=True,
        max_passes=2,
        offset_ms=10_000,
        outputs=True,
    )
    outs = [unpack(p) for k, p in pub.sent if keys.is_output(k)]
    assert len(outs) == 4 and outs[0]["t"] == T0 + 10_000
    assert [o["published"] - o["t"] for o in outs] == [40] * 4


def test_replay_then_record_gives_the_inputs_shifted(tmp_path: Path) -> None:
    """Two retimed passes recorded back: the inputs of the original, each pass's times shifted
    by the offset (+ the span and the loop gap for the second), nothing lost or repeated."""
    rec = write_scene(tmp_path / "rec", frames=6)
    pub = MemoryPublisher()
    replay(rec, pub, speed=float("inf"), loop=True, max_passes=2, offset_ms=5000)
    recorder = Recorder(tmp_path / "back", rec.site, reorder_ms=0)
    for key, payload in pub.sent:
        recorder.add(key, payload)
    recorder.close()
    assert recorder.counters == {"written": len(pub.sent)}
    original = [(k, p) for _, k, p in rec.iter_raw()]
    span = original[-1][1]["t"] - original[0][1]["t"]
    expected = [
        (k, {**p, "t": p["t"] + shift})
        for shift in (5000, 5000 + span + LOOP_GAP_MS)
        for k, p in original
    ]
    assert [(k, p) for _, k, p in Recording(tmp_path / "back").iter_raw()] == expected


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_replay_stops_at_once_in_a_long_gap(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], sig: signal.Signals
) -> None:
    """Ctrl-C in a 20 s gap between two records was ignored until the next was due (then it was
    published); SIGTERM killed the replay without its summary. Both now end it at once."""
    site = default_site()
    with RecordingWriter(tmp_path / "rec", site, truth=False) as w:
        for t in (1000, 21_000):
            w.write(FgFrame(t=t, camera="cam0", mask=np.zeros((120, 160), dtype=bool)))
    port = free_port()
    got = threading.Event()
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    fallback: list[int] = []
    signal.signal(sig, lambda *_: fallback.append(1))  # if replay does not handle it

    def interrupt() -> None:
        if got.wait(10):  # the first record is out: the replay waits for the second
            os.kill(os.getpid(), sig)

    with zenoh.open(build_config(loopback_settings(listen=port))) as listener:
        sub = listener.declare_subscriber(keys.fg_all("lab"), lambda s: got.set())
        killer = threading.Thread(target=interrupt)
        killer.start()
        try:
            start = time.monotonic()
            code = main(
                ["replay", str(tmp_path / "rec"), "--wait-subscribers", "5",
                 "--connect", f"tcp/127.0.0.1:{port}", "--no-multicast-scouting",
                 "--listen", f"tcp/127.0.0.1:{free_port()}"]
            )  # fmt: skip
            elapsed = time.monotonic() - start
        finally:
            killer.join()
            for s, h in old.items():
                signal.signal(s, h)
            sub.undeclare()
    assert got.is_set() and code == 0 and not fallback and elapsed < 10
    assert "published 1 records in 0 pass(es)" in capsys.readouterr().out
