"""rgbw-serve as a long-running daemon: clocks that are off or stepped, a camera that stops,
failures after the engine, and what the operator's status says about them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_serve_merge_ttl_counters import Capture, Clock

from rgbw_service.recording.reader import Recording
from rgbw_service.serve.engine import TrackingEngine, build_engine
from rgbw_service.serve.selfcal import SelfCalibration
from rgbw_service.serve.service import Service
from rgbw_service.site.default import default_site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.stream.fuser import Fuser
from rgbw_service.transport.publisher import MemoryPublisher
from rgbw_service.wire import codec, keys
from rgbw_service.wire.codec import FgFrame, PersonOut, RssSample

T = 1_750_000_000_000
HOUR = 3_600_000
MASK = np.zeros((2, 2), dtype=bool)
GOLDEN = Path(__file__).parent / "data" / "golden_scene"


def _s(t: int, dev: str = "phone") -> RssSample:
    return RssSample(t=t, device=dev, rss={"A1": -60.0})


def _f(t: int) -> FgFrame:
    return FgFrame(t=t, camera="cam0", mask=MASK)


# -- the fuser: clocks off, clocks stepped, a camera down ---------------------------------------
@pytest.mark.parametrize("ahead_ms", [HOUR, 2**63 - T])
def test_samples_of_a_phone_clock_far_ahead_are_counted_and_not_kept(ahead_ms: int) -> None:
    """A phone an hour (or ~2⁶³ ms) ahead: no frame can use its samples before their time;
    they used to stay in the buffer for ever, never counted."""
    fu = Fuser(adaptive=False, wait_ms=0)
    for k in range(3000):
        t = T + 66 * k
        fu.push(_f(t), t)
        fu.push(_s(t + ahead_ms, "ahead"), t)
        fu.push(_s(t - 5, "good"), t)
    assert fu.counters["future_rss"] == 3000
    assert fu.counters["rss"] == 3000  # the good phone's
    assert fu.held_rss <= 20


def test_a_sample_dropped_as_future_is_taken_when_sent_again_in_time() -> None:
    """Its readings were remembered by the duplicate filter although dropped, so a resend once
    the camera had caught up was counted ``duplicate_rss`` and lost."""
    fu = Fuser(adaptive=False, wait_ms=0)
    fu.push(_f(T), T)
    early = _s(T + 15_000)
    fu.push(early, T)
    assert fu.counters["future_rss"] == 1 and fu.counters["rss"] == 0
    fu.push(_f(T + 7_000), T + 7_000)
    fu.push(early, T + 7_000)  # 8 s ahead now: within the 10 s skew
    assert fu.counters["duplicate_rss"] == 0 and fu.counters["rss"] == 1
    fu.push(early, T + 7_000)  # and now it is a duplicate
    assert fu.counters["duplicate_rss"] == 1


def test_buffer_stays_bounded_while_the_camera_is_down() -> None:
    """Ten minutes without frames, five phones at 15 Hz: samples the camera's timeline has left
    behind expire (counted); the frame after the outage still gets its window."""
    fu = Fuser(adaptive=False, wait_ms=0, window_ms=1000)
    fu.push(_f(T), T + 20)
    for k in range(9000):
        t = T + 66 * k
        for d in range(5):
            fu.push(_s(t, f"p{d}"), t + 10)
    assert fu.held_rss <= 5 * (11_000 // 66 + 2)
    assert fu.counters["expired_rss"] > 40_000
    back = T + 66 * 9000
    [b] = fu.push(_f(back), back + 20)
    assert b.t == back and b.devices == ("p0", "p1", "p2", "p3", "p4")
    assert min(s.t for s in b.rss) > back - 1000
    assert fu.counters["late_frames"] == 0 and fu.counters["clock_steps"] == 0


def test_buffer_stays_bounded_before_the_first_frame() -> None:
    """The daemon started while the camera is down: the phones' own delay gives the timeline."""
    fu = Fuser(adaptive=False, wait_ms=0)
    for k in range(5000):
        fu.push(_s(T + 66 * k, f"p{k % 4}"), T + 66 * k + 15)
    assert fu.held_rss <= 4 * (11_000 // 66 + 2)
    assert fu.counters["expired_rss"] > 3000


def test_one_frame_from_the_far_future_does_not_stop_the_service() -> None:
    """A camera clock glitch (one frame at t ≈ 2⁶³): every later frame used to be late, and
    every sample expired, until the daemon was restarted."""
    fu = Fuser(adaptive=False, wait_ms=0)
    out: list[FrameBundle] = []
    for k in range(100):
        t = T + 66 * k
        fu.push(_s(t - 5), t)
        out += fu.push(_f(2**63 - 1 if k == 10 else t), t)
    assert len(out) == 100 and fu.counters["late_frames"] == 0
    assert fu.counters["clock_steps"] == 2  # forward, then back
    assert [b.t for b in out[11:]] == [T + 66 * k for k in range(11, 100)]
    assert all(b.devices == ("phone",) for b in out[12:])


def test_a_camera_clock_stepped_back_by_an_hour_restarts_its_time() -> None:
    """NTP steps the camera back by an hour: frames used to be late for an hour. The frames held
    of the old time are released first, in order; then the new time runs."""
    fu = Fuser(adaptive=False, wait_ms=100)
    out: list[FrameBundle] = []
    for k in range(10):
        out += fu.push(_f(T + 66 * k), T + 66 * k + 5)
    assert fu.pending >= 1
    stepped = T + 660 - HOUR
    out += fu.push(_f(stepped), T + 665)
    assert [b.t for b in out] == [T + 66 * k for k in range(10)]
    out += fu.push(_s(stepped + 20), T + 690) + fu.push(_f(stepped + 66), T + 731)
    out += fu.flush()
    assert [b.t for b in out[10:]] == [stepped, stepped + 66]
    assert out[-1].devices == ("phone",)
    assert fu.counters["clock_steps"] == 1 and fu.counters["late_frames"] == 0


def test_a_frame_only_a_little_late_is_still_late() -> None:
    fu = Fuser(adaptive=False, wait_ms=0)
    fu.push(_f(T), T)
    assert fu.push(_f(T - 5_000), T + 10) == []
    assert fu.counters["late_frames"] == 1 and fu.counters["clock_steps"] == 0


def test_skew_must_be_positive() -> None:
    with pytest.raises(ValueError, match="skew_ms: expected a positive number of ms, got 0"):
        Fuser(skew_ms=0)


# -- the engine after a camera clock step ----------------------------------------------------
def test_engine_starts_again_after_the_camera_clock_went_back() -> None:
    """The tracker refuses a frame before the previous one: after a camera clock step every
    frame would be an engine error. The engine starts its tracks and identities again."""
    site = Recording(GOLDEN / "recording").site
    engine = build_engine(site, method="ring-only", model=GOLDEN / "model.json")
    assert isinstance(engine, TrackingEngine)
    cam = site.camera(None)
    mask = np.zeros((cam.height, cam.width), dtype=bool)
    mask[40:80, 20:30] = True

    def run(t: int) -> list[PersonOut]:
        rss = tuple(RssSample(t - 10, d, dict.fromkeys(site.antenna_ids, -60.0)) for d in "pq")
        return engine.process(FrameBundle(t, cam.id, mask, rss))

    before = [run(T + 66 * k) for k in range(6)]
    after = [run(T - HOUR + 66 * k) for k in range(6)]
    assert engine.restarts == 1
    # track ids go on from the old ones: an LBS backend never sees one reused
    old_ids = {p.track for people in before for p in people}
    new_ids = {p.track for people in after for p in people}
    assert old_ids and new_ids and not old_ids & new_ids
    assert after[-1] and {p.device for p in after[-1]} <= {"p", "q", None}
    assert any(p.device is not None for people in after for p in people)


def test_w_pipeline_after_a_frame_before_the_previous_one_hears_devices_again() -> None:
    """The devices' newest sample times were of the old time: their new samples were taken as
    seen, so a device had no rings until the clock was back where it was."""
    from rgbw_service.radio.model import load_model
    from rgbw_service.radio.pipeline import WPipeline

    site = Recording(GOLDEN / "recording").site
    w = WPipeline(site, load_model(GOLDEN / "model.json", site))
    cam = site.camera(None)
    mask = np.zeros((cam.height, cam.width), dtype=bool)
    reading = dict.fromkeys(site.antenna_ids, -60.0)
    [before] = w.process(FrameBundle(T, cam.id, mask, (RssSample(T - 10, "p", reading),))).devices
    assert len(before.rings) >= 2 and before.position is not None
    back = T - HOUR
    fw = w.process(FrameBundle(back, cam.id, mask, (RssSample(back - 10, "p", reading),)))
    [d] = fw.devices
    assert d.radii == before.radii and d.position == before.position
    assert w.counters["frame: before the previous frame, state cleared"] == 1


# -- the service ---------------------------------------------------------------------------------
def _service(clock: Clock, engine: Any = None, **kw: Any) -> tuple[Service, MemoryPublisher]:
    pub = MemoryPublisher()
    svc = Service(default_site(), engine or Capture(), pub, clock_ms=clock, wait_ms=0, **kw)
    return svc, pub


def _frame(svc: Service, t: int, arrival: int) -> None:
    cam = svc.camera
    mask = np.zeros((cam.height, cam.width), dtype=bool)
    svc.submit(keys.fg("lab", cam.id), codec.encode(FgFrame(t, cam.id, mask)), arrival_ms=arrival)


def _run(svc: Service) -> None:
    svc.ingest_step(timeout=0)
    while svc.compute_step(timeout=0):
        pass


def test_service_publishes_again_after_a_camera_clock_glitch() -> None:
    clock = Clock(T)
    svc, pub = _service(clock)
    for k in range(40):
        clock.t = T + 66 * k
        _frame(svc, 2**63 - 1 if k == 5 else clock.t, clock.t)
        _run(svc)
    c = svc.snapshot()["counters"]
    assert c["frames_published"] == 40 and c.get("fuser:late_frames", 0) == 0
    assert c["fuser:clock_steps"] == 2
    occ = [codec.decode_occupancy(p)[0] for k, p in pub.sent if k == keys.occupancy("lab")]
    assert occ[-1] == T + 66 * 39


def test_identity_state_is_swept_after_frame_time_went_back() -> None:
    """The sweep ran every 10 s of frame time *forward*: after one frame from the far future it
    never ran again, and the identity state of randomised addresses grew for ever."""
    clock = Clock(T)
    svc, _ = _service(clock, identity_ttl_ms=60_000)
    cam = svc.camera
    mask = np.zeros((cam.height, cam.width), dtype=bool)
    svc.publish(FrameBundle(2**63 - 1, cam.id, mask, ()), [PersonOut(1, 1, 1, "glitch")])
    for k in range(300):  # a new address every second for 5 minutes
        clock.t = T + 1000 * k
        svc.publish(FrameBundle(clock.t, cam.id, mask, ()), [PersonOut(1, 1, 1, f"mac{k}")])
    assert len(svc._state_identity) <= 75


def test_a_failed_publish_is_counted_and_the_next_frame_goes_out() -> None:
    clock = Clock(T)
    calls = [0]

    def on_output(frame: FrameBundle, people: list[PersonOut], now: int) -> None:
        calls[0] += 1
        if calls[0] == 1:
            raise RuntimeError("viewer closed")

    svc, _ = _service(clock, on_output=on_output)
    for k in range(3):
        clock.t = T + 66 * k
        _frame(svc, clock.t, clock.t)
        _run(svc)  # used to raise out of compute_step: the compute thread ended
    snap = svc.snapshot()
    assert snap["counters"]["compute_errors"] == 1 and snap["health"] == "degraded"
    assert snap["counters"]["frames_published"] == 3 and calls[0] == 3


def test_a_refit_whose_model_cannot_be_installed_is_an_error_not_a_refit() -> None:
    site = default_site()

    def on_model(model: Any) -> None:
        raise OSError("No space left on device")

    selfcal = SelfCalibration(site, on_model, min_samples=1, min_cells=1, fit=lambda s, x: object())
    cam = site.camera(None)
    mask = np.zeros((cam.height, cam.width), dtype=bool)
    frame = FrameBundle(T, cam.id, mask, (RssSample(T - 10, "p", {"A1": -60.0}),))
    assert selfcal.observe(frame, [PersonOut(2.0, 3.0)]) == 1
    assert selfcal.maybe_refit()
    selfcal.join(5)
    snap = selfcal.snapshot()
    assert snap.get("selfcal:refit_errors") == 1 and "selfcal:refits" not in snap


def test_the_new_counters_are_documented() -> None:
    import re

    text = (Path(__file__).resolve().parents[1] / "docs" / "protocol.md").read_text("utf-8")
    documented = set(re.findall(r"`([a-z_]+(?::[a-z_<>]+)?)`", text))
    assert {"fuser:future_rss", "fuser:clock_steps", "compute_errors"} <= documented


def test_health_recovers_once_the_last_error_is_old() -> None:
    """One transient error marks the daemon degraded for HEALTH_WINDOW_MS, not for ever; the
    counter stays, and ``last_error`` says when it was."""
    from rgbw_service.serve.service import HEALTH_WINDOW_MS

    clock = Clock(T)
    fail = [True]

    def on_output(frame: FrameBundle, people: list[PersonOut], now: int) -> None:
        if fail[0]:
            fail[0] = False
            raise RuntimeError("once")

    svc, _ = _service(clock, on_output=on_output)
    assert svc.snapshot()["health"] == "ok" and "last_error" not in svc.snapshot()
    _frame(svc, clock.t, clock.t)
    _run(svc)
    snap = svc.snapshot()
    assert snap["health"] == "degraded" and snap["last_error"] == T
    clock.t = T + HEALTH_WINDOW_MS
    assert svc.snapshot()["health"] == "degraded"
    clock.t = T + HEALTH_WINDOW_MS + 1
    snap = svc.snapshot()
    assert snap["health"] == "ok" and snap["counters"]["compute_errors"] == 1
    assert snap["last_error"] == T


def test_an_ingest_error_is_counted_and_the_thread_goes_on(monkeypatch: Any) -> None:
    """A bug met by one message (here: the fuser raising once) is counted as ingest_errors
    and marks health degraded; the messages after it are still taken in."""
    clock = Clock(T)
    svc, _ = _service(clock)
    real = svc.fuser.push
    calls = [0]

    def push(msg: Any, arrival: int) -> Any:
        calls[0] += 1
        if calls[0] == 1:
            raise RuntimeError("boom")
        return real(msg, arrival)

    monkeypatch.setattr(svc.fuser, "push", push)
    for k in range(3):
        _frame(svc, T + 66 * k, T + 66 * k)
    assert svc.ingest_step() == 3  # used to raise out of ingest_step: the thread ended
    snap = svc.snapshot()
    assert snap["counters"]["ingest_errors"] == 1 and snap["health"] == "degraded"
    assert snap["counters"]["fuser:frames"] == 2


def test_a_phone_clock_minutes_slow_does_not_raise_the_adaptive_wait() -> None:
    """Its samples look 5 minutes late: they are dropped as expired, and their 'delay' must not
    push the wait estimate (99.9th percentile of delays) to the wait_ms cap for every frame."""
    fu = Fuser(wait_ms=150, min_history=50)
    for k in range(400):
        t = T + 66 * k
        fu.push(_f(t), t + 10)
        fu.push(_s(t + 5, "good"), t + 5 + 30)  # 30 ms of network delay
        if k % 20 == 0:  # 5 % of the samples: a phone whose clock is 5 minutes slow
            fu.push(_s(t + 5 - 300_000, "slow"), t + 5 + 30)
    assert fu.counters["expired_rss"] >= 19
    est = fu.rss_delay_ms
    assert est is not None and est <= 40, est  # was 300 030: every frame held 150 ms
