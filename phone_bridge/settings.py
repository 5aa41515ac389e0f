"""The limits and policies of the phone bridge, as one typed, frozen settings object."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator


class BridgeSettings(BaseModel):
    """Limits of the HTTP ingest (``docs/phone_bridge.md`` explains each one).

    Sizes
        ``max_body_bytes`` per request body; ``max_samples`` per batch (phone samples or
        gateway readings).
    Clock (milliseconds)
        ``clock_window`` batches enter each source's median offset estimate; an estimated
        offset at most ``clock_tolerance_ms`` in size is taken for network and buffering delay
        and left alone; a larger one, up to ``max_clock_skew_ms``, is corrected; beyond that the
        source's samples are rejected. After correction a sample must lie within
        ``max_age_ms`` before and ``max_ahead_ms`` after the server's clock.
    Rate limits (token buckets)
        ``token_rate``/``token_burst`` requests per second per token; ``device_rate``/
        ``device_burst`` samples per second per phone; ``gateway_rate``/``gateway_burst``
        readings per second per gateway antenna. ``max_tracked_sources`` clock estimates and
        buckets are kept (the least recently used is dropped; a long id is kept as a digest).
    Connections (``phone-bridge serve``: uvicorn)
        at most ``max_connections`` open at once (beyond, requests are answered 503); a
        connection must deliver a request's headers within ``header_timeout_s`` of being opened
        or of its previous answer, and the body within ``body_timeout_s`` of the headers (408),
        or it is closed: a client that sends slowly (slowloris) cannot hold connections open.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    max_body_bytes: int = Field(default=1_048_576, ge=1024, le=64 * 1_048_576)
    max_samples: int = Field(default=1000, ge=1, le=100_000)

    clock_window: int = Field(default=15, ge=1, le=1000)
    clock_tolerance_ms: int = Field(default=500, ge=0)
    max_clock_skew_ms: int = Field(default=300_000, ge=0)
    max_age_ms: int = Field(default=120_000, ge=1)
    max_ahead_ms: int = Field(default=2_000, ge=0)

    token_rate: float = Field(default=50.0, gt=0.0)
    token_burst: float = Field(default=100.0, ge=1.0)
    device_rate: float = Field(default=50.0, gt=0.0)
    device_burst: float = Field(default=1000.0, ge=1.0)
    gateway_rate: float = Field(default=2000.0, gt=0.0)
    gateway_burst: float = Field(default=5000.0, ge=1.0)
    max_tracked_sources: int = Field(default=100_000, ge=1)

    max_connections: int = Field(default=500, ge=1)
    header_timeout_s: float = Field(default=10.0, gt=0.0, le=3600.0)
    body_timeout_s: float = Field(default=30.0, gt=0.0, le=3600.0)

    @model_validator(mode="after")
    def _consistent(self) -> BridgeSettings:
        if self.max_clock_skew_ms < self.clock_tolerance_ms:
            raise ValueError(
                f"max_clock_skew_ms ({self.max_clock_skew_ms}) must be at least "
                f"clock_tolerance_ms ({self.clock_tolerance_ms})"
            )
        for name in ("device_burst", "gateway_burst"):
            if getattr(self, name) < self.max_samples:
                raise ValueError(
                    f"{name} ({getattr(self, name):g}) must be at least max_samples "
                    f"({self.max_samples}), or a full batch could never be accepted"
                )
        return self
