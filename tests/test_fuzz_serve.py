"""The daemon's ingest path (``Service.submit`` → ingest → fuser → compute) fed fuzzed inputs:
every message is counted (as invalid by a fixed field, or as received), none makes an
exception escape or a thread die, and a good frame and sample afterwards still give an
occupancy output with that sample. Random device ids leave no state that grows without bound.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_fuzz_wire import ANY_PACKABLE, BAD_IDS, mutated
from test_serve_pipeline import Clock
from track_fakes import ANTENNAS, observation

from rgbw_service.serve.service import INVALID_FIELDS, Service
from rgbw_service.site.default import default_site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.track.identity import TemporalIdentity
from rgbw_service.track.identity.temporal import TemporalParams
from rgbw_service.track.tracker import TrackState
from rgbw_service.transport.publisher import MemoryPublisher
from rgbw_service.wire import codec, keys
from rgbw_service.wire.codec import FgFrame, PersonOut, RssSample

SITE = default_site()
CAM = SITE.camera(None)
T0 = 1_750_000_000_000


class DeviceEngine:
    """One person per device heard in the frame's window (the worst case for per-device
    output state), each carrying it; the bundles it was given are kept."""

    def __init__(self) -> None:
        self.frames: list[FrameBundle] = []

    def process(self, frame: FrameBundle) -> list[PersonOut]:
        self.frames.append(frame)
        devices = sorted({s.device for s in frame.rss})
        return [PersonOut(1.0, 2.0, track=i, device=d) for i, d in enumerate(devices)]


def _service(clock: Clock, **kw: Any) -> tuple[Service, DeviceEngine, MemoryPublisher]:
    engine, pub = DeviceEngine(), MemoryPublisher()
    return Service(SITE, engine, pub, wait_ms=0, clock_ms=clock, **kw), engine, pub


def _bad_key(name: Any) -> list[str]:
    n = str(name)
    return [f"rgbw/lab/rss/{n}", f"rgbw/lab/cam/{n}/fg"]


JUNK_KEYS = [
    "",
    "rgbw",
    "rgbw/lab/rss",
    "rgbw/lab/rss/",
    "rgbw/lab/rss/a/b",
    "rgbw/lab/cam/cam0/fg/x",
    "rgbw/shop/rss/aa:bb",
    "rgbw/lab/occupancy",
    "rgbw/lab/identity/aa:bb",
    "rgbw/lab/rss/**",
    *[k for name in BAD_IDS for k in _bad_key(name)],
]


@st.composite
def fuzzed_input(draw: st.DrawFn) -> tuple[str, bytes]:
    """A (key, payload) as a transport callback would hand it over."""
    how = draw(st.sampled_from(["mutated", "structure", "bytes", "junk key"]))
    if how == "mutated":
        kind, payload = draw(mutated(draw(st.sampled_from(["fg", "rss", "gateway"]))))
        name = payload.get("camera" if kind == "fg" else "device")
        name = name if keys.is_chunk(name) else "aa:bb"
        key = keys.fg("lab", name) if kind == "fg" else keys.rss("lab", name)
        try:
            return key, codec.pack(payload)
        except (OverflowError, TypeError, ValueError):  # not packable: an int beyond 64 bits
            return key, b"\xc1"
    key = draw(st.sampled_from([keys.rss("lab", "aa:bb"), keys.fg("lab", "cam0")]))
    if how == "structure":
        return key, codec.pack(draw(ANY_PACKABLE))
    if how == "bytes":
        return key, draw(st.binary(max_size=40))
    good = codec.encode(RssSample(T0 - 5_000, "aa:bb", {"A1": -50.0}))
    return draw(st.sampled_from(JUNK_KEYS)), good


def _good_frame_and_sample(svc: Service, clock: Clock, t: int) -> None:
    """A sample of phone-1 and then a frame of the site's camera, both valid and in time."""
    clock.t = t
    svc.submit(
        keys.rss("lab", "phone-1"), codec.encode(RssSample(t - 100, "phone-1", {"A1": -60.0}))
    )
    mask = np.zeros((CAM.height, CAM.width), dtype=bool)
    mask[40:80, 50:60] = True
    svc.submit(keys.fg("lab", CAM.id), codec.encode(FgFrame(t, CAM.id, mask)))


def _run(svc: Service) -> None:
    svc.ingest_step(timeout=0)
    svc.drain()
    while svc.compute_step(timeout=0):
        pass


def _check_counted(counters: dict[str, int], n: int) -> None:
    """Every message is invalid (by one fixed field) or received; nothing failed inside."""
    assert counters.get("ingest_errors", 0) == 0, counters
    assert counters.get("engine_errors", 0) == 0 and counters.get("compute_errors", 0) == 0
    received = counters.get("rss_received", 0) + counters.get("frames_received", 0)
    assert counters.get("invalid", 0) + received == n, counters
    fields = {k.split(":", 1)[1]: v for k, v in counters.items() if k.startswith("invalid:")}
    assert set(fields) <= INVALID_FIELDS and sum(fields.values()) == counters.get("invalid", 0)


@settings(max_examples=40, deadline=None)
@given(inputs=st.lists(fuzzed_input(), min_size=1, max_size=12))
def test_fuzzed_inputs_are_counted_and_the_service_goes_on(inputs: list[tuple[str, bytes]]) -> None:
    clock = Clock(T0)
    svc, engine, pub = _service(clock)
    for key, payload in inputs:
        svc.submit(key, payload)
    svc.ingest_step(timeout=0)
    _check_counted(svc.snapshot()["counters"], len(inputs))
    _good_frame_and_sample(svc, clock, T0 + 1_000)
    _run(svc)
    occ = [codec.decode_occupancy(p) for k, p in pub.sent if k == keys.occupancy("lab")]
    assert occ and occ[-1][0] == T0 + 1_000
    assert engine.frames[-1].t == T0 + 1_000
    assert "phone-1" in [s.device for s in engine.frames[-1].rss]
    assert "phone-1" in {p.device for p in occ[-1][2]}


def test_the_daemon_threads_survive_a_fuzz_and_publish_after_it() -> None:
    clock = Clock(T0)
    svc, engine, pub = _service(clock)
    inputs: list[tuple[str, bytes]] = []
    kinds = ["fg", "rss", "gateway"]
    for i, name in enumerate(BAD_IDS * 3):
        kind = kinds[i % 3]
        payload = dict(codec.fg_payload(FgFrame(T0, "cam0", np.ones((3, 3), bool))))
        if kind != "fg":
            payload = codec.rss_payload(RssSample(T0, "aa:bb", {"A1": -50.0}))
        payload["camera" if kind == "fg" else "device"] = name
        key = keys.fg("lab", "cam0") if kind == "fg" else keys.rss("lab", "aa:bb")
        inputs.append((key, codec.pack(payload)))
    inputs += [(k, b"\xc1") for k in JUNK_KEYS] + [(keys.rss("lab", "d"), b"\x91" * 5000)]
    svc.start()
    try:
        for key, payload in inputs:
            svc.submit(key, payload)
        _good_frame_and_sample(svc, clock, T0 + 1_000)
        deadline = time.monotonic() + 5
        while not pub.sent and time.monotonic() < deadline:
            clock.t += 10  # the frame's wait is measured on this clock
            time.sleep(0.01)
        assert all(th.is_alive() for th in svc._threads)
    finally:
        svc.stop()
    counters = svc.snapshot()["counters"]
    _check_counted(counters, len(inputs) + 2)
    assert counters["invalid"] == len(inputs) and counters["frames_published"] == 1
    assert [s.device for s in engine.frames[-1].rss] == ["phone-1"]


def test_5000_random_device_ids_leave_bounded_state() -> None:
    """Valid samples of 5000 device ids never seen again, 500 a second for 10 s, with frames at
    15 fps: the fuser's buffer holds what the frames' windows need, the counters are of fixed
    names, and the identity state forgets after its TTL."""
    clock = Clock(T0)
    svc, _, _ = _service(clock, identity_ttl_ms=60_000)
    mask = np.zeros((CAM.height, CAM.width), dtype=bool)
    held = []
    for i in range(5000):
        t = T0 + 2 * i
        clock.t = t
        dev = f"junk-{i:04d}:{'x' * 40}"
        svc.submit(keys.rss("lab", dev), codec.encode(RssSample(t - 20, dev, {"A1": -60.0})))
        if i % 33 == 0:
            svc.submit(keys.fg("lab", CAM.id), codec.encode(FgFrame(t, CAM.id, mask)))
            _run(svc)
            held.append(svc.fuser.held_rss)
    _run(svc)
    counters = svc.snapshot()["counters"]
    _check_counted(counters, 5000 + 152)
    # a frame's window is 1 s: about 500 samples, never all 5000
    assert max(held) <= 600 and svc.fuser.held_rss <= 600
    assert len(counters) < 20  # no counter named after a device
    # every device heard before the last frame was published once ...
    assert len(svc._state_identity) == 4984  # (samples 0 to 4983)
    t = T0 + 10_000
    for _ in range(3):  # ... and is forgotten a TTL later
        t += 40_000
        clock.t = t
        svc.submit(keys.fg("lab", CAM.id), codec.encode(FgFrame(t, CAM.id, mask)))
        _run(svc)
    assert svc.fuser.held_rss == 0 and len(svc._state_identity) == 0
    assert svc.state_identity("*") == []


def _identity_model_after_junk(n: int) -> tuple[TemporalIdentity, list[TrackState], int]:
    """The identity model after ``n`` device ids heard once each within 2 s (then silent)."""
    rng = np.random.default_rng(0)
    model = TemporalIdentity(ANTENNAS, 5.66, TemporalParams(forget_ms=20_000))
    tracks = [
        TrackState(0, k, k, np.array(xy), np.zeros(2), np.eye(2) * 0.01, True, 1.0, 0.2)
        for k, xy in enumerate([(2.0, 2.0), (6.0, 6.0)])
    ]
    for k in range(20):
        junk = [observation(f"junk-{k}-{j}", np.array([2.0, 2.0]), rng) for j in range(n // 20)]
        model.observe(1_000_000 + 100 * k, junk, tracks)
    return model, tracks, 1_000_000 + 100 * k


def _state_bytes(model: TemporalIdentity) -> int:
    return sum(a.nbytes for a in (model._score, model._m, model._P, model._t, model._has))


def test_the_identity_model_forgets_random_device_ids_after_forget_ms() -> None:
    """The bound the engine has: per-device state is kept ``forget_ms`` after a device was last
    heard (10 min by default; the radio pipeline's 30 s), whatever the number of devices."""
    model, tracks, t = _identity_model_after_junk(5000)
    assert len(model._row) == 5000 and model._has.shape[0] >= 5000
    model.observe(t + 40_000, [], tracks)
    assert len(model._row) == 0 and model._last == {} and model._first == {}


def test_the_identity_model_gives_memory_back_once_junk_ids_are_forgotten() -> None:
    model, tracks, t = _identity_model_after_junk(5000)
    assert _state_bytes(model) > 20e6
    model.observe(t + 40_000, [], tracks)
    assert _state_bytes(model) < 1e6


def test_giving_rows_back_changes_no_score_posterior_or_assignment(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Two devices heard throughout, 400 junk ids heard once and forgotten: the model that
    compacts its rows and one that keeps them answer the same at every frame."""

    def run() -> list[tuple[np.ndarray, dict[str, Any]]]:
        rng = np.random.default_rng(1)
        model = TemporalIdentity(ANTENNAS, 5.66, TemporalParams(forget_ms=20_000))
        tracks = [
            TrackState(0, k, k, np.array(xy), np.zeros(2), np.eye(2) * 0.01, True, 1.0, 0.2)
            for k, xy in enumerate([(2.0, 2.0), (6.0, 6.0)])
        ]
        out = []
        for k in range(120):
            t = 1_000_000 + 500 * k
            obs = [observation(d, tracks[i].xy, rng) for i, d in enumerate(("a", "b"))]
            if k < 4:
                obs += [observation(f"junk-{k}-{j}", np.array([2.0, 2.0]), rng) for j in range(100)]
            model.observe(t, obs, tracks)
            got = model.assign(t, tracks)
            out.append((model.scores(["a", "b"], tracks), {d: got[d] for d in sorted(got)}))
        return out

    compacted = run()
    monkeypatch.setattr(TemporalIdentity, "_compact_rows", lambda self: None)
    kept = run()
    assert len(compacted) == len(kept)
    for (s1, a1), (s2, a2) in zip(compacted, kept, strict=True):
        np.testing.assert_array_equal(s1, s2)
        assert a1 == a2
