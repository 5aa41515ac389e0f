"""The JSON bodies of the phone bridge's API, as pydantic models.

The request models describe the documented shape (they feed the OpenAPI description). The
bridge reads requests in two steps (:mod:`phone_bridge.ingest`): the envelope as a whole, then
each sample on its own, so that one bad sample is reported in ``rejected`` instead of failing
the batch.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from rgbw_service.wire.codec import RSS_MAX_DBM, RSS_MIN_DBM, T_MAX

CHUNK_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9_.:\-]*$"
"""A key-expression chunk (``rgbw_service.wire.keys.is_chunk``), as a JSON Schema pattern: the
ids of sites, antennas and devices."""

_Dbm = Annotated[float, Field(ge=RSS_MIN_DBM, le=RSS_MAX_DBM)]

_T = (
    "capture time, UNIX milliseconds (an int64), by the clock of the device (phone or gateway) "
    "that took it"
)
_SENT = (
    "the client's clock when it sent this request, UNIX ms (optional; improves the bridge's "
    "estimate of the client's clock offset)"
)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PhoneSample(_Model):
    """One sample of a phone: the RSS of every antenna it heard at ``t``."""

    t: int = Field(ge=0, le=T_MAX, description=_T, examples=[1735732800123])
    rss: dict[str, _Dbm] = Field(
        min_length=1,
        json_schema_extra={"propertyNames": {"pattern": CHUNK_PATTERN}},
        description="antenna id (of the site file) → RSS in dBm, in [−120, 0] (a bad reading "
        "is rejected, the sample published with the others)",
        examples=[{"A1": -61.5, "A2": -70.0}],
    )


class PhoneBatch(_Model):
    """A batch of one phone's samples (``POST /v1/sites/{site}/phones/{device}/rss``)."""

    samples: list[PhoneSample] = Field(description="at most max_samples (default 1000)")
    sent: int | None = Field(default=None, ge=0, le=T_MAX, description=_SENT)


class GatewayReading(_Model):
    """One reading of a gateway antenna: the RSS at which it heard ``device`` at ``t``."""

    t: int = Field(ge=0, le=T_MAX, description=_T, examples=[1735732800123])
    device: str = Field(
        pattern=CHUNK_PATTERN,
        description="the phone's id (a key-expression chunk: letters, digits, '_.:-')",
        examples=["phone-7f3a"],
    )
    rss: float = Field(
        ge=RSS_MIN_DBM, le=RSS_MAX_DBM, description="RSS in dBm, in [−120, 0]", examples=[-68.0]
    )


class GatewayBatch(_Model):
    """A batch of one antenna's readings (``POST /v1/sites/{site}/gateways/{antenna}/rss``)."""

    readings: list[GatewayReading] = Field(description="at most max_samples (default 1000)")
    sent: int | None = Field(default=None, ge=0, le=T_MAX, description=_SENT)


class Rejection(_Model):
    """Why one sample (or one reading of it) was not published."""

    index: int = Field(description="position of the sample in the batch, from 0")
    field: str = Field(description="path of the offending field, e.g. samples.3.rss.A9")
    reason: str


class Accepted(_Model):
    """Answer to a batch: how many samples were published, and what was left out."""

    accepted: int = Field(description="samples published (each with its good readings)")
    rejected: list[Rejection]


class ErrorItem(_Model):
    """One reason a request was refused as a whole."""

    field: str = Field(description="e.g. body, samples, path.site, headers.authorization")
    reason: str


class ErrorBody(_Model):
    """Body of every 4xx/5xx answer."""

    errors: list[ErrorItem]


class Health(_Model):
    """``GET /v1/health``."""

    status: Literal["ok"] = Field(description="'ok': the bridge is up", examples=["ok"])
    zenoh: Literal["connected", "disconnected"] = Field(
        description="'connected' or 'disconnected': whether the bridge's Zenoh session reaches "
        "a router or peer (while disconnected, batches are refused with 503)",
        examples=["connected"],
    )
    site: str
    version: str
    uptime_s: float
