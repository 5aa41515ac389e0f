"""The parameters of the ``temporal`` identity model and their checks.

:class:`TemporalParams` is read by :mod:`.ring_filter` (the θ filter and ring likelihood) and
by :class:`~rgbw_service.track.identity.temporal.TemporalIdentity` (evidence, chains and
assignment); the symbols are those of :mod:`.temporal`'s docstring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.track import checks


@dataclass(frozen=True)
class TemporalParams:
    """Parameters of the temporal model (defaults chosen on the tuning seeds only, see
    ``docs/tracking.md``).

    Attributes
    ----------
    prior_offset_sd : sd of θ₀ around L (log radius at the half diagonal)
    prior_slope, prior_slope_sd : mean and sd of θ₁ (1 for an unbiased radius)
    offset_walk : q, variance growth of θ₀ per second
    noise_sd : σ₀, log-radius noise beyond the ring's own half-width
    outlier : ε, share of outlying readings
    evidence_weight : γ
    memory_s : τ, s
    switch_penalty, rebirth_penalty, second_device_penalty : c_sw, c_rb, c₂ in nats
    min_score : m₀, nats
    null_prior : π₀
    active_ms : a device not heard for this long is dropped from the assignment, ms
    relink_ms : evidence on a tracklet that died is kept this long (for rebirth links), ms
    position_weight, position_sd, position_ms : β, σ_w (m) and the oldest usable wᵢ (ms)
    confidence_temperature : T, the reported confidence is the posterior of M / T (T > 1
        flattens it; the assignment itself uses M): a calibration of the confidence
    forget_ms : a device not heard for this long is forgotten (its row is reused), ms: its
        scores have decayed by e^(−forget_ms/τ) by then; bounds the state when phones change
        their addresses
    confidence_calibration : (w₀, w₁, w₂) or None: an assigned answer reports
        σ(w₀ + w₁ logit P(j | i) + w₂ ln J), J the number of tracks, instead of the tempered
        posterior P(j | i) (Platt scaling; None: the posterior)
    relink_confidence : a device passes its person's public id to a new track
        (``track.output.DeviceRelinker``) only with at least this confidence; it goes with T,
        which scales the confidence
    """

    prior_offset_sd: float = 0.25
    prior_slope: float = 0.75
    prior_slope_sd: float = 0.35
    offset_walk: float = 0.002
    noise_sd: float = 0.25
    outlier: float = 0.05
    evidence_weight: float = 0.5
    memory_s: float = 20.0
    switch_penalty: float = 2.0
    rebirth_penalty: float = 1.0
    second_device_penalty: float = 3.0
    min_score: float = 0.0
    null_prior: float = 0.1
    active_ms: int = 5000
    relink_ms: int = 30_000
    position_weight: float = 0.0
    position_sd: float = 1.0
    position_ms: int = 1500
    confidence_temperature: float = 1.0
    forget_ms: int = 600_000
    confidence_calibration: tuple[float, float, float] | None = None
    relink_confidence: float = 0.99

    def __post_init__(self) -> None:
        """Refuse impossible values (InputError naming the field); NaN never passes. τ and
        the link penalties may be +inf (no decay; a link never taken)."""
        for name in ("prior_offset_sd", "prior_slope_sd", "noise_sd", "evidence_weight"):
            checks.positive(name, getattr(self, name))
        for name in ("position_sd", "confidence_temperature"):
            checks.positive(name, getattr(self, name))
        checks.positive("memory_s", self.memory_s, finite=False, unit=" (s)")
        for name in ("offset_walk", "second_device_penalty", "position_weight"):
            checks.non_negative(name, getattr(self, name))
        for name in ("switch_penalty", "rebirth_penalty"):
            checks.non_negative(name, getattr(self, name), finite=False, unit=" (nats)")
        checks.finite("prior_slope", self.prior_slope)
        checks.finite("min_score", self.min_score, unit=" (nats)")
        cal = self.confidence_calibration
        if cal is not None and not (
            isinstance(cal, tuple)
            and len(cal) == 3
            and all(checks.is_real(w) for w in cal)
            and all(np.isfinite(w) for w in cal)
        ):
            raise InputError(
                f"confidence_calibration: expected None or three finite numbers (w0, w1, w2), "
                f"got {cal!r}"
            )
        if not (checks.is_real(self.relink_confidence) and 0 < self.relink_confidence <= 1):
            raise InputError(
                f"relink_confidence: expected a value in (0, 1], got {self.relink_confidence}"
            )
        for name in ("outlier", "null_prior"):
            value = getattr(self, name)
            if not (checks.is_real(value) and 0 < value < 1):  # NaN fails
                raise InputError(f"{name}: expected a value in (0, 1), got {value}")
        for name in ("active_ms", "relink_ms", "position_ms", "forget_ms"):
            checks.integer(name, getattr(self, name), minimum=0, unit=" (ms)")
        if self.forget_ms < self.active_ms:
            raise InputError(
                f"forget_ms: expected ≥ active_ms ({self.active_ms}), got {self.forget_ms}"
            )
