"""The bridge's core, free of HTTP: check a decoded batch and turn it into wire messages.

Rules (``docs/phone_bridge.md``):

- A sample whose shape is wrong (``t`` not an integer, ``rss`` not an object, ...) is rejected,
  one entry per problem, ``field`` being its path (``samples.3.t``).
- Each RSS reading is checked on its own: not a number (a string, ``null``, a boolean),
  NaN/Infinity (Python's JSON reader accepts those literals), outside [−120, 0] dBm, or an
  antenna the site does not list. A bad reading is listed as ``samples.3.rss.A9`` and the
  sample is still published with its good readings; a sample left without any is not.
- The source's clock offset is estimated (:mod:`phone_bridge.clock`) and the timestamps are
  shifted by it when it is a small skew; a timestamp still too far from the server clock, or a
  clock too far off, rejects the sample as ``samples.3.t``. A request whose own offset is beyond
  ``max_clock_skew_ms`` enters the estimate only when the source's previous one was beyond too.
- A gateway reading becomes a one-antenna sample of its device; its problems are listed as
  ``readings.3.t``, ``readings.3.device``, ``readings.3.rss``.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, StrictInt, ValidationError

from phone_bridge.clock import ClockPolicy, OffsetEstimator
from phone_bridge.schemas import Rejection
from phone_bridge.settings import BridgeSettings
from rgbw_service.site import Site
from rgbw_service.wire import keys
from rgbw_service.wire.codec import T_MAX, RssSample, encode, split_rss_values


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class PhoneEnvelope(_Strict):
    samples: list[Any]
    sent: StrictInt | None = Field(default=None, ge=0, le=T_MAX)


class GatewayEnvelope(_Strict):
    readings: list[Any]
    sent: StrictInt | None = Field(default=None, ge=0, le=T_MAX)


# times are UNIX ms in [0, 2**63 - 1], what the wire payload holds (docs/protocol.md); a
# larger one would also overflow the clock arithmetic and stay in the source's offset estimate
class _SampleShape(_Strict):
    t: int = Field(ge=0, le=T_MAX)
    rss: dict[str, Any] = Field(min_length=1)


class _ReadingShape(_Strict):
    t: int = Field(ge=0, le=T_MAX)
    device: str
    rss: Any


def _describe(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, str):
        shown = value if len(value) <= 20 else value[:17] + "..."
        return f"string {shown!r}"
    return type(value).__name__


def _shape_errors(exc: ValidationError, prefix: str, index: int) -> list[Rejection]:
    out = []
    for err in exc.errors(include_url=False):
        loc = ".".join(str(p) for p in err["loc"])
        path = f"{prefix}.{index}" + (f".{loc}" if loc else "")
        if err["type"] == "missing":
            reason = "field required"
        elif err["type"] == "extra_forbidden":
            reason = "unknown field"
        elif err["type"] == "model_type":
            reason = f"expected an object, got {_describe(err['input'])}"
        else:
            reason = f"{err['msg']} (got {_describe(err['input'])})"
        out.append(Rejection(index=index, field=path, reason=reason))
    return out


def _number(value: Any) -> float | str:
    """A reading as a float, or the reason it is not a number of dBm."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"expected a number (dBm), got {_describe(value)}"
    try:
        return float(value)
    except OverflowError:  # an integer literal beyond a float's range (JSON allows it)
        shown = str(value) if len(str(value)) <= 20 else str(value)[:17] + "..."
        return f"RSS {shown} dBm outside [-120, 0]"


@dataclass
class Counters:
    """What the bridge did since it started (thread-safe snapshot for the status queryable)."""

    requests: int = 0
    accepted: int = 0
    rejected: int = 0
    refused: dict[int, int] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def add_samples(self, *, accepted: int, rejected: int) -> None:
        """Count the published samples and the rejected items of one batch."""
        with self._lock:
            self.accepted += accepted
            self.rejected += rejected

    def add_response(self, status: int) -> None:
        """Count one HTTP response (any route); a status of 400 or more is a refusal."""
        with self._lock:
            self.requests += 1
            if status >= 400:
                self.refused[status] = self.refused.get(status, 0) + 1

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return {
                "requests": self.requests,
                "accepted_samples": self.accepted,
                "rejected_items": self.rejected,
                "refused_requests": {str(k): v for k, v in sorted(self.refused.items())},
            }


@dataclass(frozen=True)
class Outcome:
    """Messages to publish, as ``(key, msgpack bytes)``, and the rejections of a batch."""

    messages: list[tuple[str, bytes]]
    rejected: list[Rejection]


class Ingest:
    """Checks batches for one site (not thread-safe: call from one thread, the event loop)."""

    def __init__(self, site: Site, settings: BridgeSettings) -> None:
        self.site = site
        self.settings = settings
        self.antennas = frozenset(site.antenna_ids)
        self.offsets = OffsetEstimator(
            window=settings.clock_window,
            max_sources=settings.max_tracked_sources,
            outlier_ms=settings.max_clock_skew_ms,
        )
        self.policy = ClockPolicy(
            tolerance_ms=settings.clock_tolerance_ms,
            max_skew_ms=settings.max_clock_skew_ms,
            max_age_ms=settings.max_age_ms,
            max_ahead_ms=settings.max_ahead_ms,
        )

    def _timestamps(
        self, source: str, ts: Mapping[int, int], sent: int | None, now_ms: int, prefix: str
    ) -> tuple[dict[int, int], list[Rejection]]:
        """Corrected timestamps of the samples that pass the clock checks, and the others."""
        if not ts:
            return {}, []
        observed = now_ms - (sent if sent is not None else max(ts.values()))
        corr = self.policy.correction(self.offsets.observe(source, observed))
        good: dict[int, int] = {}
        bad: list[Rejection] = []
        for i, t in ts.items():
            reason = corr.reason or self.policy.check(t + corr.shift_ms, now_ms)
            if reason is None:
                good[i] = t + corr.shift_ms
            else:
                bad.append(Rejection(index=i, field=f"{prefix}.{i}.t", reason=reason))
        return good, bad

    def phone(self, device: str, env: PhoneEnvelope, now_ms: int) -> Outcome:
        """Check one phone's batch received at ``now_ms``."""
        rejected: list[Rejection] = []
        readings: dict[int, dict[str, float]] = {}
        ts: dict[int, int] = {}
        for i, raw in enumerate(env.samples):
            try:
                s = _SampleShape.model_validate(raw)
            except ValidationError as exc:
                rejected.extend(_shape_errors(exc, "samples", i))
                continue
            ts[i] = s.t
            values: dict[str, float] = {}
            problems: dict[str, str] = {}
            for antenna, v in s.rss.items():
                num = _number(v)
                if isinstance(num, str):
                    problems[antenna] = num
                else:
                    values[antenna] = num
            clean, bad = split_rss_values(RssSample(s.t, device, values), self.antennas)
            problems.update(bad)
            rejected.extend(
                Rejection(index=i, field=f"samples.{i}.rss.{a}", reason=problems[a])
                for a in s.rss
                if a in problems
            )
            if clean is not None:
                readings[i] = dict(clean.rss)
        good_t, bad_t = self._timestamps(f"phone:{device}", ts, env.sent, now_ms, "samples")
        rejected.extend(bad_t)
        key = keys.rss(self.site.site, device)
        messages = [
            (key, encode(RssSample(good_t[i], device, readings[i])))
            for i in sorted(readings)
            if i in good_t
        ]
        rejected.sort(key=lambda r: r.index)
        return Outcome(messages, rejected)

    def gateway(self, antenna: str, env: GatewayEnvelope, now_ms: int) -> Outcome:
        """Check one gateway antenna's batch received at ``now_ms``."""
        rejected: list[Rejection] = []
        good: dict[int, tuple[str, float]] = {}
        ts: dict[int, int] = {}
        for i, raw in enumerate(env.readings):
            try:
                r = _ReadingShape.model_validate(raw)
            except ValidationError as exc:
                rejected.extend(_shape_errors(exc, "readings", i))
                continue
            ok = True
            try:
                keys.check_chunk(r.device, "device")
            except ValueError as exc:
                rejected.append(Rejection(index=i, field=f"readings.{i}.device", reason=str(exc)))
                ok = False
            num = _number(r.rss)
            if isinstance(num, str):
                rejected.append(Rejection(index=i, field=f"readings.{i}.rss", reason=num))
                ok = False
            else:
                _, bad = split_rss_values(RssSample(r.t, r.device, {antenna: num}), None)
                if bad:
                    rejected.append(Rejection(index=i, field=f"readings.{i}.rss", reason=bad[0][1]))
                    ok = False
            ts[i] = r.t
            if ok and not isinstance(num, str):
                good[i] = (r.device, num)
        good_t, bad_t = self._timestamps(f"gateway:{antenna}", ts, env.sent, now_ms, "readings")
        rejected.extend(bad_t)
        messages = [
            (
                keys.rss(self.site.site, dev),
                encode(RssSample(good_t[i], dev, {antenna: v})),
            )
            for i, (dev, v) in sorted(good.items())
            if i in good_t
        ]
        rejected.sort(key=lambda r: r.index)
        return Outcome(messages, rejected)
