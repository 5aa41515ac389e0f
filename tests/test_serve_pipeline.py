"""The live pipeline on an in-memory bus: no Zenoh, deterministic clock."""

from __future__ import annotations

import time
from pathlib import Path

import msgpack
import numpy as np
from serve_fakes import OracleEngine, write_scene

from rgbw_service.serve.latest import LatestSlot
from rgbw_service.serve.service import Service
from rgbw_service.transport.publisher import MemoryPublisher
from rgbw_service.wire import codec, keys
from rgbw_service.wire.codec import FgFrame, RssSample


class Clock:
    def __init__(self, t: int) -> None:
        self.t = t

    def __call__(self) -> int:
        return self.t


def _feed(service: Service, rec_dir: Path, clock: Clock, delay_ms: int = 20) -> None:
    from rgbw_service.recording import Recording

    for _, key, payload in Recording(rec_dir).iter_raw():
        clock.t = payload["t"] + delay_ms
        service.submit(key, codec.pack(payload))
        service.ingest_step(timeout=0)
        while service.compute_step(timeout=0):
            pass
    service.drain()
    while service.compute_step(timeout=0):
        pass


def test_every_frame_published_with_truth(tmp_path: Path) -> None:
    rec = write_scene(tmp_path)
    pub = MemoryPublisher()
    clock = Clock(0)
    svc = Service(rec.site, OracleEngine(rec), pub, wait_ms=50, clock_ms=clock)
    _feed(svc, tmp_path, clock)
    occ = [codec.decode_occupancy(p) for k, p in pub.sent if k == keys.occupancy("lab")]
    assert len(occ) == 30
    assert [t for t, _, _ in occ] == sorted(t for t, _, _ in occ)
    t, published, people = occ[5]
    assert published >= t and len(people) == 2
    assert {p.device for p in people} == {"aa:bb:cc:00:00:01", None}
    ident = [k for k, _ in pub.sent if k.startswith("rgbw/lab/identity/")]
    assert len(ident) == 30 and set(ident) == {keys.identity("lab", "aa:bb:cc:00:00:01")}
    snap = svc.snapshot()
    assert snap["counters"]["frames_published"] == 30
    assert snap["counters"]["rss_received"] == 8
    assert snap["health"] == "ok" and "p99" in snap["latency_ms"]
    eng = snap["engine_ms"]
    assert 0 <= eng["p50"] <= eng["p99"] <= eng["max"] and eng["cpu_mean"] >= 0
    assert snap["cpu_s"] > 0
    # State for late joiners: the last occupancy and the device's last identity.
    assert svc.state_occupancy() == [p for k, p in pub.sent if k == keys.occupancy("lab")][-1]
    [(skey, sdata)] = svc.state_identity("*")
    assert skey == keys.state_identity("lab", "aa:bb:cc:00:00:01")
    assert msgpack.unpackb(sdata)["device"] == "aa:bb:cc:00:00:01"
    assert svc.state_identity("nobody") == []


def test_malformed_messages_counted_and_good_ones_flow(tmp_path: Path) -> None:
    rec = write_scene(tmp_path, frames=4)
    pub = MemoryPublisher()
    clock = Clock(0)
    svc = Service(rec.site, OracleEngine(rec), pub, wait_ms=0, clock_ms=clock)
    bad = [
        ("rgbw/lab/rss/d1", b"\xc1"),  # not msgpack
        ("rgbw/lab/rss/d1", codec.pack({"t": 1, "device": "d2", "rss": {"A1": -50.0}})),
        ("rgbw/lab/rss/d1", codec.pack({"t": 1, "device": "d1", "rss": {"A9": -50.0}})),
        ("rgbw/shop/rss/d1", codec.pack({"t": 1, "device": "d1", "rss": {"A1": -50.0}})),
        ("rgbw/lab/cam/cam0/fg", codec.encode(FgFrame(1, "cam0", np.zeros((5, 5), bool)))),
    ]
    for k, p in bad:
        svc.submit(k, p, arrival_ms=0)
    svc.submit(
        "rgbw/lab/rss/d1",
        codec.encode(RssSample(2, "d1", {"A1": -50.0, "A2": float("nan")})),
        arrival_ms=0,
    )
    svc.ingest_step(timeout=0)
    c = svc.snapshot()["counters"]
    assert c["invalid"] == 5
    assert c["rejected_readings"] == 2  # A9 unknown, A2 NaN
    assert c["rejected_reading:unknown_antenna"] == 1 and c["rejected_reading:not_finite"] == 1
    assert c["rss_received"] == 1
    _feed(svc, tmp_path, clock)
    assert svc.snapshot()["counters"]["frames_published"] == 4


def test_engine_errors_do_not_stop_the_service(tmp_path: Path) -> None:
    rec = write_scene(tmp_path, frames=5)

    class Flaky(OracleEngine):
        def process(self, frame):  # type: ignore[no-untyped-def]
            if len(self.seen) == 2:
                self.seen.append(frame.t)
                raise RuntimeError("boom")
            return super().process(frame)

    pub = MemoryPublisher()
    clock = Clock(0)
    svc = Service(rec.site, Flaky(rec), pub, wait_ms=0, clock_ms=clock)
    _feed(svc, tmp_path, clock)
    snap = svc.snapshot()
    assert snap["counters"]["engine_errors"] == 1 and snap["health"] == "degraded"
    assert snap["counters"]["frames_published"] == 4


def test_slow_engine_processes_newest_frame_and_counts_skips(tmp_path: Path) -> None:
    rec = write_scene(tmp_path, frames=30)
    pub = MemoryPublisher()
    engine = OracleEngine(rec, delay_s=0.02)
    svc = Service(rec.site, engine, pub, wait_ms=0)
    svc.start()
    try:
        from rgbw_service.recording import Recording

        for _, key, payload in Recording(tmp_path).iter_raw():
            svc.submit(key, codec.pack(payload))
            time.sleep(0.002)  # frames arrive every ~4 ms, the engine takes 20 ms
        deadline = time.monotonic() + 5
        while svc.slot.put_count < 30 and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.1)
    finally:
        svc.stop()
    snap = svc.snapshot()["counters"]
    assert snap["frames_skipped"] > 0  # the engine keeps up with a third of the frames
    assert snap["frames_published"] + snap["frames_skipped"] == 30
    assert engine.seen == sorted(engine.seen)


def test_latest_slot() -> None:
    slot: LatestSlot[int] = LatestSlot(capacity=2)
    assert slot.get(timeout=0) is None
    for i in range(5):
        slot.put(i)
    assert slot.skipped == 3 and len(slot) == 2
    assert slot.get(timeout=0) == 3 and slot.get(timeout=0) == 4
    slot.close()
    assert slot.get(timeout=1) is None


def test_replay_keeps_the_schedule_and_shifts_loops(tmp_path: Path) -> None:
    from rgbw_service.recording import Recording
    from rgbw_service.serve.replay import replay

    rec = write_scene(tmp_path, frames=5, period_ms=100)
    now = [0.0]
    slept: list[float] = []

    def sleep(s: float) -> None:
        slept.append(round(s, 6))
        now[0] += s

    pub = MemoryPublisher()
    stats = replay(rec, pub, speed=2.0, loop=True, max_passes=2, clock=lambda: now[0], sleep=sleep)
    assert stats.passes == 2 and stats.published == 2 * 6
    # Frames 100 ms apart at speed 2 are published 50 ms apart.
    assert 0.05 in slept
    ts = [msgpack.unpackb(p)["t"] for _, p in pub.sent]
    assert ts == sorted(ts)  # the second pass is shifted after the first
    first = [p for _, p in pub.sent[:6]]
    original = [codec.pack(p) for _, _, p in Recording(tmp_path).iter_raw()]
    assert first == original  # byte for byte


def test_identity_state_forgets_devices_after_the_ttl() -> None:
    """Phones that change their addresses: the state queryable keeps only the devices updated
    within ``identity_ttl_ms``, and memory holds little more (swept every 10 s of frame time)."""
    import pytest

    from rgbw_service.errors import InputError
    from rgbw_service.site.default import default_site
    from rgbw_service.stream.frames import FrameBundle
    from rgbw_service.wire.codec import PersonOut

    class NoEngine:
        def process(self, frame: FrameBundle) -> list[PersonOut]:
            return []

    site = default_site()
    cam = site.camera(None)
    mask = np.zeros((cam.height, cam.width), dtype=bool)
    now = [0]  # live: the service clock follows frame time (here 20 ms behind)
    svc = Service(
        site, NoEngine(), MemoryPublisher(), identity_ttl_ms=30_000, clock_ms=lambda: now[0]
    )
    for k in range(120):  # a new address every second for 2 minutes
        t = 1_000_000 + 1000 * k
        now[0] = t + 20
        svc.publish(FrameBundle(t, cam.id, mask, ()), [PersonOut(1.0, 1.0, 7, f"mac-{k}")])
    kept = [k.rsplit("/", 1)[1] for k, _ in svc.state_identity("*")]
    assert "mac-119" in kept and "mac-0" not in kept
    assert len(kept) <= 30 + 1
    assert len(svc._state_identity) <= 30 + 10 + 1  # memory: what the sweep has not reached
    with pytest.raises(InputError, match="--identity-ttl-s: expected a positive time"):
        Service(site, NoEngine(), MemoryPublisher(), identity_ttl_ms=0)


def test_serve_cli_passes_the_identity_ttl(tmp_path: Path) -> None:
    """``rgbw serve --identity-ttl-s`` reaches the service; a bad value is refused by name."""
    import pytest

    from rgbw_service.cli.main import build_parser
    from rgbw_service.cli.serve import build_service
    from rgbw_service.errors import InputError

    write_scene(tmp_path, frames=2)
    base = ["serve", "--site", str(tmp_path / "site.json"), "--method", "trilateration"]
    base += ["--identity", "none", "--no-warm-up", "--no-self-calibration"]
    args = build_parser().parse_args([*base, "--identity-ttl-s", "90"])
    assert build_service(args, MemoryPublisher()).identity_ttl_ms == 90_000
    default = build_service(build_parser().parse_args(base), MemoryPublisher())
    assert default.identity_ttl_ms == 3_600_000
    assert default.fuser.skew_ms == 10_000  # and --skew-ms reaches the fuser
    args = build_parser().parse_args([*base, "--skew-ms", "60000"])
    assert build_service(args, MemoryPublisher()).fuser.skew_ms == 60_000
    with pytest.raises(InputError, match="--identity-ttl-s: expected a positive time, got -1 s"):
        bad = build_parser().parse_args([*base, "--identity-ttl-s", "-1"])
        build_service(bad, MemoryPublisher())


def test_serve_cli_isolated_first_reaches_the_tracker(tmp_path: Path) -> None:
    """``rgbw serve --isolated-first`` sets the live tracker's associator (off by default, as
    in ``LOCALIZER_TRACKING``); without tracking there is no tracker to set: refused."""
    import pytest

    from rgbw_service.cli.main import build_parser
    from rgbw_service.cli.serve import build_service
    from rgbw_service.errors import InputError
    from rgbw_service.serve.engine import TrackingEngine

    golden = Path(__file__).parent / "data" / "golden_scene"
    base = ["serve", "--site", str(golden / "recording"), "--model", str(golden / "model.json")]
    base += ["--method", "ring-only", "--no-warm-up", "--no-self-calibration"]
    for flags, want in (([], False), (["--isolated-first"], True)):
        engine = build_service(build_parser().parse_args([*base, *flags]), MemoryPublisher()).engine
        assert isinstance(engine, TrackingEngine) and engine.tracking.isolated_first is want
        assert engine.pipeline.tracker.associator.isolated_first is want  # type: ignore[attr-defined]
    with pytest.raises(InputError, match="--isolated-first: a tracker option"):
        bad = build_parser().parse_args([*base, "--identity", "none", "--isolated-first"])
        build_service(bad, MemoryPublisher())
