"""Configuration of the scene simulator: one frozen :class:`SimConfig` and its presets.

The top-level fields are the knobs of ``rgbw simulate``; the three parameter blocks
(:class:`CrowdParams`, :class:`ForegroundParams`, :class:`RadioParams`) hold the model
constants. A block left out is filled from the preset (``indoor`` or ``outdoor``), so a config
always carries every value it was simulated with; ``meta.json`` records only the user-facing
settings (``sim.scene.META_FIELDS``), never the blocks.
Every value and the reason for it is documented in ``docs/simulator.md``.
"""

from __future__ import annotations

from typing import Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, model_validator

Preset = Literal["indoor", "outdoor"]

EPOCH_MS = 1_700_000_000_000
"""Capture time of the first frame of every simulated recording (UNIX ms, 2023-11-14)."""


class _Frozen(BaseModel):
    # revalidate_instances: a block made with ``model_copy(update=...)`` (which validates
    # nothing) is checked when passed in, so a misspelt or out-of-range value is refused
    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, revalidate_instances="always"
    )


def _ordered(block: BaseModel, *pairs: tuple[str, str]) -> None:
    """Refuse a block whose ``lo`` field exceeds its ``hi`` field, for each (lo, hi) name pair."""
    for lo, hi in pairs:
        a, b = getattr(block, lo), getattr(block, hi)
        if a > b:
            raise ValueError(f"{lo} ({a}) must not exceed {hi} ({b})")


class CrowdParams(_Frozen):
    """Pedestrian motion (a social-force model with hard non-overlap; ``crowd.py``)."""

    density: float = Field(1.0, gt=0.1, le=3.0, description="people per m² in the crowded zone")
    speed_min: float = Field(1.0, gt=0.2, le=2.0, description="desired walking speed, m/s")
    speed_max: float = Field(1.5, gt=0.2, le=2.5, description="desired walking speed, m/s")
    relax_s: float = Field(0.35, gt=0.05, le=5.0, description="velocity relaxation time τ, s")
    repulse_a: float = Field(2.0, ge=0.0, le=20.0, description="social repulsion strength, m/s²")
    repulse_b: float = Field(0.3, gt=0.01, le=2.0, description="social repulsion range, m")
    anisotropy: float = Field(0.4, ge=0.0, le=1.0, description="weight of people behind (λ)")
    pause_prob: float = Field(0.5, ge=0.0, le=1.0, description="chance to pause at a goal")
    pause_min_s: float = Field(1.0, ge=0.0, le=60.0)
    pause_max_s: float = Field(5.0, ge=0.0, le=120.0)
    stay_mean_s: float = Field(90.0, gt=1.0, le=1e6, description="mean time before leaving, s")
    body_radius_min: float = Field(0.20, gt=0.05, le=0.5, description="metres")
    body_radius_max: float = Field(0.25, gt=0.05, le=0.5, description="metres")
    max_speed: float = Field(2.0, gt=0.5, le=5.0, description="hard cap on speed, m/s")

    @model_validator(mode="after")
    def _ranges(self) -> CrowdParams:
        _ordered(
            self,
            ("speed_min", "speed_max"),
            ("pause_min_s", "pause_max_s"),
            ("body_radius_min", "body_radius_max"),
        )
        if self.max_speed < self.speed_max:
            raise ValueError(f"max_speed ({self.max_speed}) must be ≥ speed_max")
        return self


class ForegroundParams(_Frozen):
    """Background-subtraction degradation of the clean silhouettes (``foreground.py``)."""

    shadow_prob: float = Field(ge=0.0, le=1.0, description="share of shadow pixels flagged")
    shadow_length: float = Field(ge=0.0, le=5.0, description="shadow length / body height")
    hole_rate: float = Field(ge=0.0, le=0.2, description="holes per foreground pixel")
    hole_radius_px: float = Field(gt=0.0, le=10.0, description="largest hole radius, pixels")
    boundary_flip: float = Field(ge=0.0, le=1.0, description="flip chance of boundary pixels")
    miss_prob: float = Field(ge=0.0, le=0.5, description="fg → bg pepper per pixel")
    speckle_prob: float = Field(ge=0.0, le=0.1, description="bg → fg salt per pixel")
    close_px: int = Field(ge=0, le=9, description="closing kernel size (0 = none), pixels")
    blob_rate: float = Field(ge=0.0, le=20.0, description="false blobs born per second")
    blob_mean_s: float = Field(gt=0.0, le=60.0, description="mean false-blob lifetime, s")
    blob_max_px: float = Field(gt=0.0, le=40.0, description="largest false-blob radius, pixels")


class OutsiderParams(_Frozen):
    """Where the outsiders are and how much a wall takes (``sim/outsiders.py``)."""

    near_m: float = Field(1.5, ge=1.0, le=50.0, description="closest, beyond the ground's edge")
    far_m: float = Field(8.0, ge=1.0, le=100.0, description="farthest, beyond the ground's edge")
    wall_db: float = Field(6.0, ge=0.0, le=40.0, description="wall loss on every link, dB")
    standing: float = Field(0.5, ge=0.0, le=1.0, description="share who do not move")
    speed_min: float = Field(0.3, ge=0.0, le=2.0, description="walkers' speed, m/s")
    speed_max: float = Field(1.2, ge=0.0, le=2.5, description="walkers' speed, m/s")
    turn_rate: float = Field(0.8, ge=0.0, le=5.0, description="heading diffusion, rad/√s")

    @model_validator(mode="after")
    def _ranges(self) -> OutsiderParams:
        _ordered(self, ("near_m", "far_m"), ("speed_min", "speed_max"))
        return self


class RadioParams(_Frozen):
    """The RSS channel (``radio.py``); dB values are deviations from the true law."""

    rss0_bias: float = Field(ge=-30.0, le=30.0, description="mean true − nominal rss0, dB")
    rss0_spread: float = Field(ge=0.0, le=10.0, description="per-antenna rss0 spread (sd), dB")
    beta_true: float = Field(gt=1.0, le=6.0, description="mean true path-loss exponent")
    beta_spread: float = Field(ge=0.0, le=1.0, description="per-antenna β half-range")
    aniso_db: float = Field(ge=0.0, le=15.0, description="antenna pattern amplitude, dB")
    phone_sd: float = Field(ge=0.0, le=15.0, description="per-phone offset sd, dB")
    body_db: float = Field(ge=0.0, le=30.0, description="carrier's body loss, antenna behind")
    person_db: float = Field(ge=0.0, le=20.0, description="loss per person crossing the LOS")
    crowd_max_db: float = Field(ge=0.0, le=40.0, description="cap of the crowd loss, dB")
    shadow_sd: float = Field(ge=0.0, le=15.0, description="Gauss–Markov shadowing sd, dB")
    shadow_tau_s: float = Field(gt=0.0, le=60.0, description="shadowing correlation time, s")
    rician_k_db: float = Field(ge=-20.0, le=30.0, description="small-scale fading K-factor")
    burst_rate: float = Field(ge=0.0, le=5.0, description="multipath bursts per link per s")
    burst_mean_s: float = Field(gt=0.0, le=30.0, description="mean burst duration, s")
    burst_scale_db: float = Field(ge=0.0, le=30.0, description="Student-t scale of a burst")
    burst_dof: float = Field(gt=1.0, le=100.0, description="Student-t degrees of freedom")
    burst_neg: float = Field(ge=0.0, le=1.0, description="share of destructive bursts")
    rate_min_hz: float = Field(gt=0.1, le=20.0, description="per-phone sample rate, Hz")
    rate_max_hz: float = Field(gt=0.1, le=20.0, description="per-phone sample rate, Hz")
    jitter: float = Field(ge=0.0, le=0.5, description="interval jitter, share of the interval")
    drop_prob: float = Field(ge=0.0, le=1.0, description="per-antenna dropout probability")
    floor_dbm: float = Field(ge=-120.0, le=-60.0, description="receiver sensitivity, dBm")
    phone_z_min: float = Field(ge=0.0, le=2.0, description="phone height (pocket), m")
    phone_z_max: float = Field(ge=0.0, le=2.0, description="phone height (hand), m")

    @model_validator(mode="after")
    def _ranges(self) -> RadioParams:
        if self.rate_min_hz > self.rate_max_hz:
            raise ValueError("rate_min_hz must not exceed rate_max_hz")
        if self.phone_z_min > self.phone_z_max:
            raise ValueError("phone_z_min must not exceed phone_z_max")
        return self


def preset_blocks(preset: Preset) -> dict[str, BaseModel]:
    """The parameter blocks of a preset: ``{"crowd": …, "foreground": …, "radio": …}``.

    ``indoor`` is an electronically dense university building (strong multipath, dense
    reflectors, diffuse lighting); ``outdoor`` a courtyard (milder multipath, sun shadows).
    """
    crowd = CrowdParams()
    if preset == "indoor":
        fg = ForegroundParams(
            shadow_prob=0.6,
            shadow_length=0.35,
            hole_rate=0.012,
            hole_radius_px=2.5,
            boundary_flip=0.25,
            miss_prob=0.03,
            speckle_prob=0.003,
            close_px=3,
            blob_rate=0.4,
            blob_mean_s=1.5,
            blob_max_px=6.0,
        )
        radio = RadioParams(
            rss0_bias=3.8,
            rss0_spread=2.0,
            beta_true=2.5,
            beta_spread=0.15,
            aniso_db=3.0,
            phone_sd=3.0,
            body_db=8.0,
            person_db=3.0,
            crowd_max_db=10.0,
            shadow_sd=4.0,
            shadow_tau_s=3.0,
            rician_k_db=3.0,
            burst_rate=0.10,
            burst_mean_s=1.5,
            burst_scale_db=7.0,
            burst_dof=2.5,
            burst_neg=0.6,
            rate_min_hz=2.0,
            rate_max_hz=5.0,
            jitter=0.15,
            drop_prob=0.08,
            floor_dbm=-100.0,
            phone_z_min=0.8,
            phone_z_max=1.3,
        )
    elif preset == "outdoor":
        # The courtyard differs from the building only in these: sun shadows, more false blobs
        # (moving shade), milder multipath and a steadier channel.
        indoor = preset_blocks("indoor")
        fg = ForegroundParams.model_validate(
            {
                **indoor["foreground"].model_dump(),
                "shadow_prob": 0.8,
                "shadow_length": 0.9,
                "hole_rate": 0.010,
                "boundary_flip": 0.3,
                "speckle_prob": 0.004,
                "blob_rate": 0.6,
                "blob_mean_s": 1.0,
            }
        )
        radio = RadioParams.model_validate(
            {
                **indoor["radio"].model_dump(),
                "rss0_bias": 3.9,
                "beta_true": 2.6,
                "shadow_sd": 3.5,
                "shadow_tau_s": 4.0,
                "rician_k_db": 6.0,
                "burst_rate": 0.05,
                "burst_mean_s": 1.0,
                "burst_scale_db": 6.0,
                "burst_dof": 3.0,
                "drop_prob": 0.06,
            }
        )
    else:  # pragma: no cover - guarded by the Literal type
        raise ValueError(f"preset: expected 'indoor' or 'outdoor', got {preset!r}")
    return {"crowd": crowd, "foreground": fg, "radio": radio}


_B = TypeVar("_B", bound=BaseModel)


def _block(preset: Preset, kind: type[_B]) -> _B:
    for block in preset_blocks(preset).values():
        if isinstance(block, kind):
            return block
    raise TypeError(kind)  # pragma: no cover


class SimConfig(_Frozen):
    """Everything a simulated recording depends on; same config → same bytes.

    Parameters
    ----------
    preset : ``"indoor"`` (strong multipath) or ``"outdoor"`` (milder), as in the paper §6.1.
    people : number of people kept in the scene (the crowded zone has about this many m²).
    w_fraction : share of people carrying a phone (the W modality), in [0, 1].
    antennas : antennas of the default site (1–4); a given site must list this many.
    seconds, fps : duration and camera frame rate.
    seed : seed of every random draw.
    calibration : the labelled-data session of §3: one person with a phone walking the whole
        area (``people`` and ``w_fraction`` are then ignored, but still written to
        ``meta.json``; ``rgbw simulate --calibration`` refuses them).
    outsiders : people with a phone outside the area, heard through a wall and never in the
        truth (``sim/outsiders.py``; 0: none, as in the paper).
    crowd, foreground, radio : model parameters; left out, they are the preset's.
    outside : where the outsiders are (:class:`OutsiderParams`; the same for both presets).
    """

    preset: Preset = "indoor"
    people: int = Field(10, ge=1, le=60)
    w_fraction: float = Field(1.0, ge=0.0, le=1.0)
    antennas: int = Field(4, ge=1, le=4)
    seconds: float = Field(60.0, gt=0.0, le=24 * 3600.0)
    fps: float = Field(15.0, gt=0.0, le=120.0)
    seed: int = Field(0, ge=0, lt=2**63)
    calibration: bool = False
    outsiders: int = Field(0, ge=0, le=500)
    # left out, ``_fill_preset`` takes them from the preset (the factories are a fallback)
    crowd: CrowdParams = Field(default_factory=CrowdParams)
    foreground: ForegroundParams = Field(default_factory=lambda: _block("indoor", ForegroundParams))
    radio: RadioParams = Field(default_factory=lambda: _block("indoor", RadioParams))
    outside: OutsiderParams = Field(default_factory=OutsiderParams)

    @model_validator(mode="before")
    @classmethod
    def _fill_preset(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        preset = data.get("preset", "indoor")
        if preset not in ("indoor", "outdoor"):
            return data  # the field validator reports it
        out = dict(data)
        for name, block in preset_blocks(preset).items():
            if out.get(name) is None:
                out[name] = block
        return out

    @model_validator(mode="after")
    def _no_outsiders_on_the_walk(self) -> SimConfig:
        if self.calibration and self.outsiders:
            raise ValueError(
                f"outsiders ({self.outsiders}) must be 0 on a calibration walk: its labelled "
                "data is the one walker's phone"
            )
        return self

    @property
    def n_frames(self) -> int:
        """Number of camera frames: one every 1/fps s in [0, seconds)."""
        return max(1, int(self.seconds * self.fps - 1e-9) + 1)

    def frame_time(self, k: int) -> int:
        """Capture time of frame ``k``: ``EPOCH_MS + round(k · 1000 / fps)``, UNIX ms."""
        return EPOCH_MS + round(k * 1000.0 / self.fps)

    @property
    def end_time(self) -> int:
        """End of the recording (exclusive), UNIX ms."""
        return EPOCH_MS + round(self.seconds * 1000.0)
