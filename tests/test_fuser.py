"""The live fuser: bounded wait, out-of-order and late samples, nothing dropped silently."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rgbw_service.stream import bundle_frames
from rgbw_service.stream.fuser import Fuser
from rgbw_service.wire import FgFrame, RssSample

MASK = np.zeros((2, 2), dtype=bool)


def _f(t: int, cam: str = "cam0") -> FgFrame:
    return FgFrame(t=t, camera=cam, mask=MASK)


def _s(t: int, dev: str = "d") -> RssSample:
    return RssSample(t=t, device=dev, rss={"A1": -60.0})


def test_frame_waits_for_samples_in_flight() -> None:
    fu = Fuser(adaptive=False, window_ms=1000, wait_ms=100)
    assert fu.push(_f(1000), arrival_ms=1005) == []
    assert fu.push(_s(950, "late-but-in-time"), arrival_ms=1050) == []
    out = fu.poll(1105)
    assert [b.t for b in out] == [1000]
    assert out[0].devices == ("late-but-in-time",)
    assert fu.counters["late_rss"] == 0


def test_late_samples_are_counted_and_kept_for_later_frames() -> None:
    fu = Fuser(adaptive=False, window_ms=1000, wait_ms=0)
    assert [b.t for b in fu.push(_f(1000), 1000)] == [1000]
    fu.push(_s(990, "x"), 1200)
    assert fu.counters["late_rss"] == 1
    out = fu.push(_f(1066), 1300)
    assert out[0].devices == ("x",)  # 990 is in (66, 1066]


def test_duplicates_late_frames_and_expired_samples() -> None:
    fu = Fuser(adaptive=False, window_ms=500, wait_ms=0)
    fu.push(_s(900), 900)
    fu.push(_s(900), 901)
    assert fu.counters["duplicate_rss"] == 1
    fu.push(_f(1000), 1000)
    fu.push(_f(1000), 1001)
    assert fu.counters["duplicate_frames"] == 1
    fu.push(_f(2000), 2000)
    assert fu.push(_f(1500), 2100) == []
    assert fu.counters["late_frames"] == 1
    fu.push(_s(1200, "old"), 2200)  # no frame to come can use it: t ≤ 2001 − 500
    assert fu.counters["expired_rss"] == 1


def test_output_in_capture_order_across_out_of_order_frames() -> None:
    fu = Fuser(adaptive=False, window_ms=1000, wait_ms=50)
    fu.push(_f(1066), 1070)
    fu.push(_f(1000), 1080)  # arrived after a newer frame, but within the wait
    out = fu.poll(2000)
    assert [b.t for b in out] == [1000, 1066]
    assert fu.counters["late_frames"] == 0


def test_rejects_bad_settings() -> None:
    with pytest.raises(ValueError, match="window_ms"):
        Fuser(adaptive=False, window_ms=0)
    with pytest.raises(ValueError, match="wait_ms"):
        Fuser(wait_ms=-1)
    with pytest.raises(ValueError, match="delay_quantile"):
        Fuser(delay_quantile=0.1)


@settings(max_examples=50, deadline=None)
@given(
    times=st.lists(st.integers(0, 5000), min_size=1, max_size=40),
    frames=st.lists(st.integers(0, 5000), min_size=1, max_size=10, unique=True),
    jitter=st.lists(st.integers(0, 80), min_size=50, max_size=50),
)
def test_equals_offline_bundling_when_delays_are_within_the_wait(
    times: list[int], frames: list[int], jitter: list[int]
) -> None:
    """With every message delayed by less than the wait, the fuser gives exactly the offline
    bundles: the same frames with the same samples."""
    samples = [_s(t, f"d{i}") for i, t in enumerate(times)]
    msgs: list[FgFrame | RssSample] = [*samples, *(_f(t) for t in frames)]
    msgs.sort(key=lambda m: (m.t, isinstance(m, FgFrame)))
    offline = [(b.t, b.devices) for b in bundle_frames(msgs, window_ms=700)]
    arrivals = sorted(
        ((m.t + jitter[i % len(jitter)], i, m) for i, m in enumerate(msgs)),
        key=lambda e: (e[0], e[1]),
    )
    fu = Fuser(adaptive=False, window_ms=700, wait_ms=100)
    live = []
    for arr, _, m in arrivals:
        live += [(b.t, b.devices) for b in fu.push(m, arr)]
    live += [(b.t, b.devices) for b in fu.flush()]
    assert live == offline
    assert fu.counters["late_frames"] == 0


def test_adaptive_wait_holds_frames_only_as_long_as_rss_delays_need() -> None:
    fu = Fuser(window_ms=1000, wait_ms=150, min_history=10, margin_ms=5)
    assert fu.hold_ms(0) == 150  # no history yet: the full bound
    for k in range(40):  # samples arrive 2–8 ms after capture
        fu.push(_s(1000 + 20 * k, f"d{k}"), arrival_ms=1000 + 20 * k + 2 + k % 7)
    assert fu.rss_delay_ms == 8
    assert fu.hold_ms(0) == 13  # 8 ms + 5 ms margin
    assert fu.hold_ms(4) == 9  # the frame's own delay counts as waiting
    assert fu.hold_ms(50) == 0
    fu.push(_f(2000), arrival_ms=2001)
    assert fu.next_release == 2001 + 12
    assert fu.poll(2012) == [] and [b.t for b in fu.poll(2013)] == [2000]
    # A sample slower than the estimate is late, counted, and kept for later frames.
    fu.push(_s(1995, "slow"), arrival_ms=2100)
    assert fu.counters["late_rss"] == 1
    out = fu.push(_f(2066), arrival_ms=2200) + fu.poll(3000)
    assert [b.t for b in out] == [2066] and "slow" in out[0].devices


def test_adaptive_wait_never_exceeds_the_bound() -> None:
    fu = Fuser(window_ms=1000, wait_ms=100, min_history=10)
    for k in range(40):  # a slow link: samples arrive 400 ms late
        fu.push(_s(1000 + 20 * k, f"d{k}"), arrival_ms=1400 + 20 * k)
    assert fu.rss_delay_ms == 400 and fu.hold_ms(0) == 100


@settings(max_examples=100, deadline=None)
@given(
    values=st.lists(st.integers(0, 40), max_size=300),
    capacity=st.integers(1, 12),
    same_slot=st.booleans(),
)
def test_recent_keys_remembers_exactly_the_last_distinct_keys(
    values: list[int], capacity: int, same_slot: bool
) -> None:
    """The same answers as a FIFO of the last ``capacity`` distinct keys (a dict), also when
    every key has the same home slot in the index (one long probe run)."""
    from rgbw_service.stream.recent import RecentKeys

    def key(v: int) -> object:
        # ints hash to themselves: multiples of 32 share slot 0 of an index of ≤ 32 slots
        return 32 * v if same_slot else ("rss", f"d{v}", v)

    recent = RecentKeys(capacity)
    ref: dict[object, None] = {}
    for v in values:
        new = key(v) not in ref
        assert recent.add(key(v)) is new
        if new:
            ref[key(v)] = None
            if len(ref) > capacity:
                del ref[next(iter(ref))]
        assert len(recent) == len(ref)
        assert [key(w) in recent for w in range(41)] == [key(w) in ref for w in range(41)]


def test_recent_keys_rejects_a_capacity_below_one() -> None:
    from rgbw_service.stream.recent import RecentKeys

    with pytest.raises(ValueError, match="capacity"):
        RecentKeys(0)


def test_recent_keys_tells_apart_every_time_of_one_name() -> None:
    """Keys are compared by hash: the fuser's (kind, name, t) of one name never collide."""
    from rgbw_service.stream.recent import RecentKeys

    times = range(1_765_000_000_000, 1_765_000_000_000 + 20_000)  # UNIX ms
    recent = RecentKeys(len(times))
    assert all(recent.add(("rss", "02:00:00:00:00:01", t)) for t in times)
    assert len(recent) == len(times) and ("rss", "02:00:00:00:00:01", times[0]) in recent


def test_duplicate_filter_memory_is_flat_once_full(monkeypatch: pytest.MonkeyPatch) -> None:
    """Once the duplicate filter holds its last N keys, more messages allocate nothing more
    in the fuser: a dict used as that FIFO grew its table again at ~1.75 N insertions and
    rebuilt it every ~2.5 N (the daemon's memory stepped up every few minutes)."""
    import tracemalloc

    from rgbw_service.stream import fuser as fuser_module
    from rgbw_service.stream import recent as recent_module

    cap = 2000
    monkeypatch.setattr(fuser_module, "_DEDUP_MEMORY", cap)
    fu = Fuser(adaptive=False, window_ms=200, wait_ms=0, delay_history=100)
    devices = [f"dev{i}" for i in range(50)]
    ours = [
        tracemalloc.Filter(True, fuser_module.__file__),
        tracemalloc.Filter(True, recent_module.__file__),
    ]

    def run(start: int, n: int) -> None:
        for k in range(start, start + n):  # one sample a ms, a frame every 50 ms
            fu.push(_s(k, devices[k % 50]), arrival_ms=k)
            if k % 50 == 49:
                fu.push(_f(k), arrival_ms=k)

    def traced() -> int:
        snap = tracemalloc.take_snapshot().filter_traces(ours)
        return sum(s.size for s in snap.statistics("filename"))

    tracing = tracemalloc.is_tracing()
    tracemalloc.start()
    try:
        run(0, cap + cap // 4)  # full
        full = traced()
        run(cap + cap // 4, 8 * cap)
        later = traced()
    finally:
        if not tracing:
            tracemalloc.stop()
    assert fu.counters["duplicate_rss"] == 0 and len(fu._seen) == cap
    assert later - full < 4096, f"the fuser grew by {later - full} bytes once full"
