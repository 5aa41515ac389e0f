"""rgbw-serve: readings of one (device, t) from several antennas, the identity state's TTL at
query time, a fixed vocabulary of ``invalid:<field>`` counters, and the documented counters."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rgbw_service.serve.service import Service
from rgbw_service.site.default import default_site
from rgbw_service.stream import bundle_frames
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.stream.fuser import Fuser
from rgbw_service.transport.publisher import MemoryPublisher
from rgbw_service.wire import codec, keys
from rgbw_service.wire.codec import FgFrame, PersonOut, RssSample

DOCS = Path(__file__).resolve().parents[1] / "docs"
T = 1_750_000_000_000
MASK = np.zeros((2, 2), dtype=bool)


class Clock:
    def __init__(self, t: int) -> None:
        self.t = t

    def __call__(self) -> int:
        return self.t


class Capture:
    """An engine that keeps the frames it was given and locates nobody."""

    def __init__(self) -> None:
        self.frames: list[FrameBundle] = []

    def process(self, frame: FrameBundle) -> list[PersonOut]:
        self.frames.append(frame)
        return []


def _readings(bundle: FrameBundle) -> list[tuple[str, int, str, float]]:
    return sorted((s.device, s.t, a, v) for s in bundle.rss for a, v in s.rss.items())


# -- 1. readings of one (device, t) from several antennas -------------------------------------
def test_gateway_readings_of_one_advertisement_are_all_kept() -> None:
    """One advertisement heard by four gateways, one put per reading: one sample with the four
    antennas (one reading per antenna), nothing counted as a duplicate."""
    fu = Fuser(adaptive=False, window_ms=1000, wait_ms=100)
    for k, a in enumerate(["A1", "A2", "A3", "A4"]):
        fu.push(RssSample(T, "phone", {a: -60.0 - k}), arrival_ms=T + 3 + k)
    fu.push(FgFrame(T + 10, "cam0", MASK), arrival_ms=T + 12)
    [b] = fu.flush()
    assert len(b.rss) == 1
    assert dict(b.rss[0].rss) == {"A1": -60.0, "A2": -61.0, "A3": -62.0, "A4": -63.0}
    assert fu.counters["duplicate_rss"] == 0
    assert fu.counters["rss"] == 4 and fu.counters["merged_rss"] == 3


def test_a_retried_reading_is_a_duplicate() -> None:
    """The same (device, t, antenna) twice is a duplicate; a sample bringing one new antenna
    keeps it and counts the readings it repeats."""
    fu = Fuser(adaptive=False, window_ms=1000, wait_ms=100)
    fu.push(RssSample(T, "phone", {"A1": -60.0}), arrival_ms=T)
    fu.push(RssSample(T, "phone", {"A1": -60.0}), arrival_ms=T + 1)  # retried publish
    assert fu.counters["duplicate_rss"] == 1
    fu.push(RssSample(T, "phone", {"A1": -60.0, "A2": -70.0}), arrival_ms=T + 2)
    assert fu.counters["duplicate_rss"] == 1 and fu.counters["duplicate_readings"] == 1
    fu.push(FgFrame(T, "cam0", MASK), arrival_ms=T + 3)
    [b] = fu.flush()
    assert _readings(b) == [("phone", T, "A1", -60.0), ("phone", T, "A2", -70.0)]


def test_a_reading_of_a_released_sample_is_late_and_kept_merged() -> None:
    fu = Fuser(adaptive=False, window_ms=1000, wait_ms=0)
    fu.push(RssSample(T, "phone", {"A1": -60.0}), arrival_ms=T)
    [first] = fu.push(FgFrame(T, "cam0", MASK), arrival_ms=T)
    assert _readings(first) == [("phone", T, "A1", -60.0)]
    fu.push(RssSample(T, "phone", {"A2": -70.0}), arrival_ms=T + 5)
    assert fu.counters["late_rss"] == 1 and fu.counters["duplicate_rss"] == 0
    [second] = fu.push(FgFrame(T + 66, "cam0", MASK), arrival_ms=T + 66)
    assert _readings(second) == [("phone", T, "A1", -60.0), ("phone", T, "A2", -70.0)]
    assert _readings(first) == [("phone", T, "A1", -60.0)]  # a released bundle never changes


def test_offline_bundling_merges_and_drops_duplicates_alike() -> None:
    msgs: list[FgFrame | RssSample] = [
        RssSample(T, "phone", {"A1": -60.0}),
        RssSample(T, "other", {"A1": -50.0}),
        RssSample(T, "phone", {"A2": -70.0}),
        RssSample(T, "phone", {"A2": -70.0}),  # retried
        FgFrame(T, "cam0", MASK),
    ]
    [b] = list(bundle_frames(msgs, window_ms=1000))
    assert [s.device for s in b.rss] == ["phone", "other"]
    assert _readings(b) == [
        ("other", T, "A1", -50.0),
        ("phone", T, "A1", -60.0),
        ("phone", T, "A2", -70.0),
    ]


@settings(max_examples=50, deadline=None)
@given(
    readings=st.lists(
        st.tuples(st.integers(0, 3000), st.sampled_from(["d0", "d1"]), st.sampled_from("1234")),
        min_size=1,
        max_size=40,
    ),
    frames=st.lists(st.integers(0, 3000), min_size=1, max_size=8, unique=True),
    jitter=st.lists(st.integers(0, 80), min_size=50, max_size=50),
)
def test_live_equals_offline_with_readings_of_one_time_on_several_antennas(
    readings: list[tuple[int, str, str]], frames: list[int], jitter: list[int]
) -> None:
    """Gateway-style streams (one reading per message, often the same (device, t), sometimes
    the same reading twice): the fuser gives exactly the offline bundles' readings, with one
    sample per (device, t)."""
    samples = [RssSample(t, d, {f"A{a}": -40.0 - int(a)}) for t, d, a in readings]
    msgs: list[FgFrame | RssSample] = [*samples, *(FgFrame(t, "cam0", MASK) for t in frames)]
    msgs.sort(key=lambda m: (m.t, isinstance(m, FgFrame)))
    offline = [(b.t, _readings(b)) for b in bundle_frames(msgs, window_ms=700)]
    arrivals = sorted(
        ((m.t + jitter[i % len(jitter)], i, m) for i, m in enumerate(msgs)),
        key=lambda e: (e[0], e[1]),
    )
    fu = Fuser(adaptive=False, window_ms=700, wait_ms=100)
    bundles: list[FrameBundle] = []
    for arr, _, m in arrivals:
        bundles += fu.push(m, arr)
    bundles += fu.flush()
    assert [(b.t, _readings(b)) for b in bundles] == offline
    for b in bundles:  # the one-sample-per-(device, t) shape the radio pipeline relies on
        assert len({(s.device, s.t) for s in b.rss}) == len(b.rss)
    assert fu.counters["duplicate_rss"] == len(readings) - len(set(readings))


def test_service_keeps_four_gateways_readings_of_one_time() -> None:
    """QA's reproduction: four posts of the same (device, t) to antennas A1..A4."""
    site = default_site()
    cam = site.camera(None)
    engine = Capture()
    clock = Clock(T)
    svc = Service(site, engine, MemoryPublisher(), wait_ms=50, clock_ms=clock)
    for k, a in enumerate(site.antenna_ids):
        payload = codec.encode(RssSample(T - 20, "phone-1", {a: -60.0 - k}))
        svc.submit(keys.rss("lab", "phone-1"), payload, arrival_ms=T - 10 + k)
    frame = FgFrame(T, cam.id, np.zeros((cam.height, cam.width), dtype=bool))
    svc.submit(keys.fg("lab", cam.id), codec.encode(frame), arrival_ms=T)
    svc.drain()
    while svc.compute_step(timeout=0):
        pass
    c = svc.snapshot()["counters"]
    assert c.get("fuser:duplicate_rss", 0) == 0 and c["fuser:rss"] == 4
    [b] = engine.frames
    assert [set(s.rss) for s in b.rss] == [set(site.antenna_ids)]


# -- 2. the identity state honours the TTL at query time --------------------------------------
def test_identity_state_drops_devices_older_than_the_ttl_once_frames_stop() -> None:
    site = default_site()
    cam = site.camera(None)
    clock = Clock(T)
    svc = Service(site, Capture(), MemoryPublisher(), clock_ms=clock, identity_ttl_ms=30_000)
    mask = np.zeros((cam.height, cam.width), dtype=bool)
    svc.publish(FrameBundle(T - 40, cam.id, mask, ()), [PersonOut(1.0, 1.0, 1, "old")])
    clock.t = T + 20_000
    svc.publish(FrameBundle(T + 19_960, cam.id, mask, ()), [PersonOut(2.0, 2.0, 2, "new")])
    assert sorted(k.rsplit("/", 1)[1] for k, _ in svc.state_identity("*")) == ["new", "old"]
    clock.t = T + 30_000  # exactly the TTL: still in
    assert len(svc.state_identity("old")) == 1
    clock.t = T + 30_001  # no frame since: the query alone forgets "old"
    assert [k.rsplit("/", 1)[1] for k, _ in svc.state_identity("*")] == ["new"]
    assert svc.state_identity("old") == []
    clock.t = T + 60_000
    assert svc.state_identity("*") == []


# -- 3. invalid:<field> counters come from a fixed vocabulary ---------------------------------
INVALID_FIELDS = {"key", "site", "camera", "device", "t", "width", "height", "mask", "rss"}
INVALID_FIELDS |= {"payload"}


def test_spoofed_payloads_make_a_fixed_set_of_invalid_counters() -> None:
    site = default_site()
    svc = Service(site, Capture(), MemoryPublisher(), clock_ms=Clock(T))
    for k in range(20):  # 20 spoofed device names: one counter
        payload = codec.pack({"t": T, "device": f"spoof{k}", "rss": {"A1": -50.0}})
        svc.submit(keys.rss("lab", "phone-1"), payload, arrival_ms=T)
    bad = [
        ("rgbw/lab:x" + str(k) + "/rss/d1", codec.pack({"t": T, "device": "d1", "rss": {}}))
        for k in range(3)
    ]
    bad += [
        (keys.rss("lab", "d1"), codec.pack({"t": T, "device": "d1", "rss": {f"x{k}": "s"}}))
        for k in range(3)
    ]
    bad += [
        (keys.rss("lab", "d1"), codec.pack({"t": T, "device": "d1", "rss": {f"Z{k}": -50.0}}))
        for k in range(3)
    ]
    bad += [
        (keys.fg("lab", "cam0"), codec.encode(FgFrame(T, f"cam{k}", MASK))) for k in range(1, 4)
    ]
    bad += [(keys.fg("lab", "cam0"), codec.encode(FgFrame(T, "cam0", MASK)))]
    bad += [("rgbw/lab/other/" + str(k), b"\x80") for k in range(3)]
    bad += [(keys.rss("lab", "d1"), b"\xc1"), (keys.rss("lab", "d1"), codec.pack([1]))]
    bad += [(keys.rss("lab", "d1"), codec.pack({"t": -k, "device": "d1"})) for k in range(1, 4)]
    for key, payload in bad:
        svc.submit(key, payload, arrival_ms=T)
    svc.ingest_step(timeout=0)
    c = svc.snapshot()["counters"]
    assert c["invalid:device"] == 20
    invalid = {k.split(":", 1)[1]: v for k, v in c.items() if k.startswith("invalid:")}
    assert set(invalid) <= INVALID_FIELDS, set(invalid) - INVALID_FIELDS
    assert sum(invalid.values()) == c["invalid"] == 20 + len(bad)
    assert invalid["site"] == 3 and invalid["camera"] == 3 and invalid["key"] == 3
    assert invalid["rss"] == 6  # not numbers (3), no usable reading (3: unknown antennas)
    assert invalid["mask"] == 1 and invalid["payload"] == 2 and invalid["t"] == 3


# -- 4. the documented counters ---------------------------------------------------------------
def test_every_status_counter_is_documented() -> None:
    """Each counter the serve status carries is named in docs/protocol.md."""
    from rgbw_service.serve.selfcal import SelfCalibration

    site = default_site()
    cam = site.camera(None)
    selfcal = SelfCalibration(site, on_model=lambda m: None)
    selfcal.counters.update({"moments": 1, "samples": 1, "refits": 1, "refit_errors": 1})
    svc = Service(site, Capture(), MemoryPublisher(), clock_ms=Clock(T), selfcal=selfcal)
    for name in ("frames", "rss", "released_frames", "merged_rss", "duplicate_readings"):
        svc.fuser.counters[name] += 1
    mask = np.zeros((cam.height, cam.width), dtype=bool)
    svc.submit(keys.fg("lab", cam.id), codec.encode(FgFrame(T, cam.id, mask)), arrival_ms=T)
    svc.submit(keys.rss("lab", "d"), codec.encode(RssSample(T, "e", {"A1": -5.0})), arrival_ms=T)
    svc.ingest_step(timeout=0)
    text = (DOCS / "protocol.md").read_text(encoding="utf-8")
    documented = set(re.findall(r"`([a-z_]+(?::[a-z_<>]+)?)`", text))
    counters = {re.sub(r"^invalid:.*", "invalid:<field>", k) for k in svc.snapshot()["counters"]}
    assert counters - documented == set()
    for doc in ("protocol.md", "serve.md"):  # logged at INFO: shown with -v
        assert (
            "-v"
            in re.sub(r"\s+", " ", (DOCS / doc).read_text(encoding="utf-8")).split("every 30 s")[1][
                :80
            ]
        )


def test_identity_sweep_and_query_share_one_clock_in_a_fast_replay() -> None:
    """At replay speed 10 frame time runs 10× ahead of the service clock. The memory sweep
    must not forget a device that the query still answers for (both use ``clock_ms``)."""
    site = default_site()
    cam = site.camera(None)
    clock = Clock(T)
    svc = Service(site, Capture(), MemoryPublisher(), clock_ms=clock, identity_ttl_ms=30_000)
    mask = np.zeros((cam.height, cam.width), dtype=bool)
    svc.publish(FrameBundle(T, cam.id, mask, ()), [PersonOut(1.0, 1.0, 1, "early")])
    for k in range(1, 9):  # 80 s of frame time in 8 s of service clock
        clock.t = T + 1_000 * k
        svc.publish(FrameBundle(T + 10_000 * k, cam.id, mask, ()), [PersonOut(2, 2, 2, "late")])
    assert sorted(k.rsplit("/", 1)[1] for k, _ in svc.state_identity("*")) == ["early", "late"]
    clock.t = T + 30_001  # now the query forgets "early"; the next sweep may drop it
    assert [k.rsplit("/", 1)[1] for k, _ in svc.state_identity("*")] == ["late"]
    svc.publish(FrameBundle(T + 100_000, cam.id, mask, ()), [PersonOut(2, 2, 2, "late")])
    assert "early" not in svc._state_identity
