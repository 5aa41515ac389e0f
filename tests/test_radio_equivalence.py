"""The batched W pipeline against the device-by-device one it replaced: identical output.

``ReferenceWPipeline`` is ``WPipeline`` as of commit 4f7b805 (one device, one antenna and one
SVM/SVR call at a time), kept verbatim apart from its name. Both run on simulated recordings
with bursts, dropouts, bad readings, silent gaps and devices that come and go; every frame's
rings, radii, positions, device images, W image and the counters must be identical.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import numpy as np
import pytest

from rgbw_service.errors import InputError
from rgbw_service.radio.methods import STEPS, pipeline_for
from rgbw_service.radio.model import ModelParams, NoiseMode, RadioModel, fit_model
from rgbw_service.radio.pathloss import closed_form_radius
from rgbw_service.radio.pipeline import (
    FIXED_HALF_WIDTH_M,
    FORGET_MS,
    MIN_RINGS,
    NOISE_THRESHOLD,
    DeviceW,
    FrameW,
    WPipeline,
)
from rgbw_service.radio.rings import Ring, RingRasterizer, center_of_mass_spread
from rgbw_service.radio.samples import clean_sample, rss_matrix
from rgbw_service.radio.synthetic import synthetic_walk, to_rss_samples
from rgbw_service.site.default import default_site
from rgbw_service.site.grid import GroundGrid
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire.codec import RssSample

log = logging.getLogger(__name__)
MASK = np.zeros((4, 4), dtype=bool)


@lru_cache(maxsize=1)
def _fitted() -> tuple[Site, RadioModel]:
    site = default_site()
    return site, fit_model(
        site,
        synthetic_walk(site, seconds=120, seed=1),
        ModelParams(svc_grid=False, max_train=500, lags=3),
    )


def _recording(site: Site, seed: int) -> list[RssSample]:
    """Eight devices; two of them leave for longer than FORGET_MS, some readings are bad."""
    rng = np.random.default_rng(seed)
    walk = synthetic_walk(site, seconds=50, devices=8, rate_hz=5.0, burst_prob=0.08, seed=seed)
    out = []
    for s in to_rss_samples(walk):
        rel = s.t - int(walk.t[0])
        if s.device in ("dev1", "dev2") and 8_000 < rel < 8_000 + FORGET_MS + 2_000:
            continue
        if s.device == "dev3" and 20_000 < rel < 23_000:
            continue  # a short silence
        rss = dict(s.rss)
        if s.device == "dev4" and 30_000 < rel < 33_000:
            rss = {"A2": rss.get("A2", -70.0)}  # heard by one antenna: one ring for a while
        u = rng.random()
        if u < 0.02:
            rss["A1"] = float("nan")
        elif u < 0.04:
            rss["A9"] = -60.0
        elif u < 0.06:
            rss = {a: v for a, v in list(rss.items())[:1]}  # one antenna only
        out.append(RssSample(s.t, s.device, rss))
    return out


def _frames(samples: list[RssSample], fps: float = 15.0) -> list[FrameBundle]:
    times = np.array([s.t for s in samples])
    out = []
    for t in np.arange(samples[0].t + 500, samples[-1].t, 1000 / fps).astype(int):
        lo, hi = np.searchsorted(times, [t - 1000, t], side="right")
        out.append(FrameBundle(int(t), "cam0", MASK, tuple(samples[lo:hi])))
    return out


def _assert_same(new: FrameW, ref: FrameW) -> None:
    assert new.t == ref.t
    assert np.array_equal(new.image, ref.image) and new.image.dtype == ref.image.dtype
    assert [d.device for d in new.devices] == [d.device for d in ref.devices]
    for a, b in zip(new.devices, ref.devices, strict=True):
        assert a.rings == b.rings, a.device
        assert dict(a.radii) == dict(b.radii), a.device
        assert a.position == b.position and a.error_m == b.error_m, a.device
        assert a.image.dtype == b.image.dtype and np.array_equal(a.image, b.image), a.device


CONFIGS: list[dict[str, object]] = [
    {},
    {"aggregate": "latest"},
    {"fallback": False},
    {"threshold": 0.0, "levels": 2},
    {"temporal": False},
    {"noise_detection": False},
]


@pytest.mark.parametrize(("seed", "config"), list(enumerate(CONFIGS, start=3)))
def test_batched_pipeline_equals_device_by_device(seed: int, config: dict[str, object]) -> None:
    site, model = _fitted()
    new, ref = WPipeline(site, model, **config), ReferenceWPipeline(site, model, **config)  # type: ignore[arg-type]
    frames = _frames(_recording(site, seed))
    changed = 0
    for fb in frames:
        a, b = new.process(fb), ref.process(fb)
        _assert_same(a, b)
        changed += sum(len(d.rings) for d in a.devices)
    assert changed > 0 and len(frames) > 500
    assert new.counters == ref.counters
    assert any(k.startswith("reading:") for k in ref.counters)
    assert any(k.startswith("device-frame:") for k in ref.counters)


def test_batched_pipeline_without_model_equals_device_by_device() -> None:
    site, _ = _fitted()
    new, ref = (
        pipeline_for(site, None, STEPS[0]),
        ReferenceWPipeline(site, None, correction=False, noise_detection=False),
    )
    for fb in _frames(_recording(site, 5)):
        _assert_same(new.process(fb), ref.process(fb))
    assert new.counters == ref.counters


def test_svm_scores_do_not_depend_on_the_batch() -> None:
    """What lets the pipeline batch: a reading scores the same alone or among others."""
    _, model = _fitted()
    rng = np.random.default_rng(0)
    machines = [*model.noise_["temporal"], *model.noise_["current"]]
    machines += [m for pair in model.bounds_["temporal"] for m in pair]
    for m in machines:
        for n in (2, 7, 33, 100):
            X = m.mean + m.scale * rng.normal(size=(n, m.n_features))
            alone = np.array([m.decision_rows(X[i : i + 1])[0] for i in range(n)])
            assert np.array_equal(m.decision_rows(X), alone)
            assert np.allclose(m.decision(X), alone, rtol=1e-9, atol=1e-9)


# -- the reference: WPipeline as of commit 4f7b805 -------------------------------------------
@dataclass
class _RefState:
    last_t: int = -(2**62)
    hist_t: list[int] = field(default_factory=list)  # last L−1 samples, for Eq. 4
    hist_r: list[np.ndarray] = field(default_factory=list)
    recent: list[tuple[int, np.ndarray, np.ndarray]] = field(default_factory=list)  # t, r, score


class ReferenceWPipeline:
    """The W pipeline before batching (commit 4f7b805), device by device."""

    def __init__(
        self,
        site: Site,
        model: RadioModel | None,
        *,
        correction: bool = True,
        noise_detection: bool = True,
        temporal: bool = True,
        window_ms: int = 1000,
        aggregate: Literal["median", "latest"] = "median",
        levels: int = 1,
        fallback: bool = True,
        threshold: float = NOISE_THRESHOLD,
    ) -> None:
        if model is None and (correction or noise_detection):
            raise InputError("model: correction and noise detection need a fitted radio model")
        if noise_detection and not correction:
            raise InputError("noise_detection: the classifiers work on corrected radii")
        if model is not None and model.antenna_ids != site.antenna_ids:
            raise InputError(
                f"model: fitted for antennas {model.antenna_ids}, site has {site.antenna_ids}"
            )
        if window_ms <= 0:
            raise InputError(f"window_ms: expected a positive number of ms, got {window_ms}")
        if aggregate not in ("median", "latest"):
            raise InputError(f"aggregate: expected 'median' or 'latest', got {aggregate!r}")
        self.site, self.model = site, model
        self.correction, self.noise_detection, self.temporal = correction, noise_detection, temporal
        self.window_ms, self.aggregate, self.levels = window_ms, aggregate, levels
        self.fallback, self.threshold = fallback, float(threshold)
        self.mode: NoiseMode = (
            ("temporal" if temporal else "current") if noise_detection else "none"
        )
        self.grid = GroundGrid(site.ground)
        self.rasterizer = RingRasterizer(self.grid)
        self.antennas = site.antenna_ids
        self._axy = site.antenna_xy
        self._rss0 = np.array([a.rss0 for a in site.antennas], dtype=float)
        self._beta = np.array([a.beta for a in site.antennas], dtype=float)
        self._lags = model.params.lags_of(temporal) if model is not None else 1
        self._state: dict[str, _RefState] = {}
        self._counters: Counter[str] = Counter()

    @property
    def counters(self) -> Mapping[str, int]:
        """Rejected readings and degraded devices by reason (counts since construction)."""
        return dict(self._counters)

    # -- per sample ---------------------------------------------------------------------------
    def _ingest(self, device: str, samples: list[RssSample]) -> None:
        st = self._state.setdefault(device, _RefState())
        new = [s for s in samples if s.t > st.last_t]
        if not new:
            return
        st.last_t = new[-1].t
        kept = [k for s in new if (k := clean_sample(s, self.antennas, self._counters))]
        if not kept:
            return
        rss = rss_matrix(kept, self.antennas)
        r = closed_form_radius(rss, self._rss0, self._beta)  # Eq. 3
        if self.correction:
            assert self.model is not None
            r = self.model.correct_all(r)  # §3.1
        t = np.array([s.t for s in kept], dtype=np.int64)
        score = np.full_like(r, -np.inf)  # SVM decision value, > 0: noisy
        if self.noise_detection:
            assert self.model is not None
            ht = np.concatenate([np.array(st.hist_t, dtype=np.int64), t])
            hr = np.vstack([*st.hist_r, r]) if st.hist_r else r
            X = self.model.features(ht, hr, temporal=self.temporal)[-len(kept) :]  # Eq. 4
            score = self.model.noise_scores(X, temporal=self.temporal)  # §3.2
        keep = self._lags - 1
        if keep > 0:
            st.hist_t = (st.hist_t + t.tolist())[-keep:]
            st.hist_r = (st.hist_r + list(r))[-keep:]
        for i in range(len(kept)):
            st.recent.append((int(t[i]), r[i], score[i]))

    # -- per frame ----------------------------------------------------------------------------
    def _radii(self, st: _RefState, t: int) -> np.ndarray:
        """One radius per antenna (NaN: none clean) from the readings in (t − window, t]."""
        st.recent = [e for e in st.recent if e[0] > t - self.window_ms]
        rows = [e for e in st.recent if e[0] <= t]
        out = np.full(len(self.antennas), np.nan)
        if not rows:
            return out
        R = np.array([e[1] for e in rows])
        S = np.where(np.isfinite(R), np.array([e[2] for e in rows]), np.inf)
        clean = self.threshold >= S
        if self.fallback and np.count_nonzero(clean.any(axis=0)) < MIN_RINGS:
            # Too few clean antennas: also trust the least suspicious readings of the
            # antennas with the lowest noise score, until MIN_RINGS antennas are left.
            best = S.min(axis=0)
            for j in np.argsort(best, kind="stable"):
                if np.count_nonzero(clean.any(axis=0)) >= MIN_RINGS or not np.isfinite(best[j]):
                    break
                clean[:, j] |= S[:, j] == best[j]
        for j in range(len(self.antennas)):
            vals = R[clean[:, j], j]
            if vals.size:
                out[j] = vals[-1] if self.aggregate == "latest" else float(np.median(vals))
        return out

    def _rings(self, radii: np.ndarray) -> tuple[Ring, ...]:
        rings = []
        for j, a in enumerate(self.antennas):
            r = radii[j]
            if not np.isfinite(r):
                continue
            if self.model is not None and self.correction:
                lo_a, hi_a = self.model.bounds(a, np.array([r]), self.mode)  # Eq. 5
                lo, hi = float(lo_a[0]), float(hi_a[0])
            else:
                lo, hi = max(r - FIXED_HALF_WIDTH_M, 0.0), r + FIXED_HALF_WIDTH_M
            rings.append(Ring(a, float(self._axy[j, 0]), float(self._axy[j, 1]), lo, hi))
        return tuple(rings)

    def device(self, device: str, t: int) -> DeviceW:
        """The W data of a known device at time ``t`` (after its samples were ingested)."""
        st = self._state.get(device, _RefState())
        radii = self._radii(st, t)
        rings = self._rings(radii)
        image = self.rasterizer.device_image(rings)
        pos: tuple[float, float] | None = None
        err: float | None = None
        if len(rings) < MIN_RINGS:
            self._counters[f"device-frame: fewer than {MIN_RINGS} clean rings"] += 1
        else:
            found = center_of_mass_spread(self.grid, image, levels=self.levels)
            if found is None:
                self._counters["device-frame: rings do not intersect"] += 1
            else:
                pos, err = found
        named = {a: float(radii[j]) for j, a in enumerate(self.antennas) if np.isfinite(radii[j])}
        return DeviceW(device, rings, image, pos, err, named)

    def process(self, frame: FrameBundle) -> FrameW:
        """The W data of one frame (frames must come in time order)."""
        by_dev: dict[str, list[RssSample]] = {}
        for s in frame.rss:
            by_dev.setdefault(s.device, []).append(s)
        for dev, samples in by_dev.items():
            self._ingest(dev, sorted(samples, key=lambda s: s.t))
        devices = tuple(self.device(dev, frame.t) for dev in sorted(by_dev))
        image = np.zeros(self.grid.shape, dtype=np.float32)
        for d in devices:
            image += d.image  # Eq. 7: W = Σ_devices ring images
        stale = [k for k, st in self._state.items() if st.last_t < frame.t - FORGET_MS]
        for k in stale:
            del self._state[k]
        return FrameW(frame.t, devices, image)
