"""Clock offsets, clock policy, rate limits and settings of the phone bridge."""

from __future__ import annotations

import math

import pytest
from pydantic import ValidationError

from phone_bridge.clock import ClockPolicy, Correction, OffsetEstimator
from phone_bridge.ratelimit import RateLimiter
from phone_bridge.settings import BridgeSettings


def test_offset_is_the_median_of_a_window() -> None:
    est = OffsetEstimator(window=3, max_sources=10)
    assert [est.observe("d", o) for o in (100, 5000, 120, 130, 9000)] == [100, 2550, 120, 130, 130]
    assert est.estimate("d") == 130 and est.estimate("other") is None


def test_offset_sources_are_bounded() -> None:
    est = OffsetEstimator(window=3, max_sources=2)
    for s in ("a", "b", "c"):
        est.observe(s, 1)
    assert est.estimate("a") is None and est.estimate("c") == 1


@pytest.mark.parametrize(
    ("estimate", "correction"),
    [
        (0, Correction(0)),
        (500, Correction(0)),
        (-500, Correction(0)),
        (501, Correction(501)),
        (-300_000, Correction(-300_000)),
    ],
)
def test_clock_policy_corrects_small_skews(estimate: int, correction: Correction) -> None:
    policy = ClockPolicy(
        tolerance_ms=500, max_skew_ms=300_000, max_age_ms=60_000, max_ahead_ms=2000
    )
    assert policy.correction(estimate) == correction


def test_clock_policy_rejects_beyond_the_bound_and_far_timestamps() -> None:
    policy = ClockPolicy(
        tolerance_ms=500, max_skew_ms=300_000, max_age_ms=60_000, max_ahead_ms=2000
    )
    assert policy.correction(300_001).reason is not None
    assert policy.check(1000, 61_000) is None
    assert policy.check(999, 61_000) == "timestamp is 60.0 s old; at most 60 s"
    assert policy.check(3001, 1000) == "timestamp is 2.0 s ahead of the server clock; at most 2 s"


def test_token_bucket() -> None:
    rl = RateLimiter(rate=2.0, burst=4.0, max_keys=10)
    assert rl.acquire("k", 4, now=0.0) == 0.0
    assert rl.acquire("k", 1, now=0.0) == pytest.approx(0.5)
    assert rl.acquire("k", 1, now=0.5) == 0.0
    assert rl.acquire("other", 4, now=0.5) == 0.0
    assert rl.acquire("k", 10, now=100.0) == math.inf  # more than a full bucket: never
    assert RateLimiter.retry_after(0.01) == 1 and RateLimiter.retry_after(2.2) == 3


def test_settings_refuse_inconsistent_limits() -> None:
    with pytest.raises(ValidationError, match="device_burst"):
        BridgeSettings(max_samples=2000)
    with pytest.raises(ValidationError, match="clock_tolerance_ms"):
        BridgeSettings(clock_tolerance_ms=10, max_clock_skew_ms=5)
    with pytest.raises(ValidationError):
        BridgeSettings(max_sample=3)  # type: ignore[call-arg]


def test_clock_reason_says_behind_or_ahead() -> None:
    """The reason says which way the device's clock is off (a signed offset read backwards)."""
    from phone_bridge.clock import ClockPolicy

    policy = ClockPolicy(tolerance_ms=500, max_skew_ms=300_000, max_age_ms=86_400_000,
                         max_ahead_ms=60_000)  # fmt: skip
    behind = policy.correction(3_600_000).reason
    ahead = policy.correction(-3_600_000).reason
    assert behind is not None and "3600.0 s behind the server's" in behind
    assert ahead is not None and "3600.0 s ahead of the server's" in ahead
