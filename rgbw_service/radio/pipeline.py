"""From a frame's RSS samples to ring images and W-only positions (paper §3, Fig. 3).

:class:`WPipeline` is fed frame bundles in time order. Per device it keeps the history the
temporal features need (Eq. 4). Each new RSS sample is checked at the boundary (NaN, outside
[−120, 0] dBm, unknown antenna: dropped, counted and logged), turned into closed-form radii
(Eq. 3), corrected (§3.1) and classified per antenna (§3.2) once, when it is first seen.

One r̂ per antenna per frame: the median of the device's *clean* corrected radii of that antenna
over the last ``window_ms`` before the frame (``aggregate="latest"``: the newest clean one). An
antenna with no clean reading in the window gives no ring (unless ``fallback``: when fewer than
two antennas are clean, the least suspicious ones are kept so that the device keeps a
position). Each remaining antenna gives a ring [B_l(r̂), B_h(r̂)] (Eq. 5); the device's image
is the sum of its rings, the frame's W image the sum over devices (Eq. 7), and the device's
position the weighted centre of mass of its ring intersection (footnote 1) when at least two
rings are left.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.radio.model import NoiseMode, RadioModel
from rgbw_service.radio.pathloss import closed_form_radius
from rgbw_service.radio.rings import Ring, RingRasterizer, center_of_mass_spread
from rgbw_service.radio.samples import clean_sample, rss_matrix
from rgbw_service.site.grid import GroundGrid
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire.codec import RssSample

log = logging.getLogger(__name__)

MIN_RINGS = 2
FORGET_MS = 30_000
"""A device not heard for this long is forgotten (its history is dropped)."""
NOISE_THRESHOLD = 1.0
"""Default SVM decision value above which a reading is dropped as noise. Chosen on a validation
crowd session (seed 11) that is not among the sessions reported in the README; at 0 (the SVM's
own boundary) the classifier drops about 40 % of readings and localization gets worse."""
FIXED_HALF_WIDTH_M = 0.5
"""Half-width of uncorrected rings (no model: no fitted bounds)."""


@dataclass(frozen=True)
class DeviceW:
    """The W data of one device at one frame.

    Attributes
    ----------
    device : device id
    rings : the rings of its clean antennas (may be empty)
    image : uint8 ndarray of shape (ny, nx), the pixel-wise sum of ``rings``
    position : W-only position (x, y), metres: centre of mass of the ring intersection, or
        None with fewer than two rings
    error_m : weighted RMS size of that intersection, metres (None without a position)
    radii : antenna → the radius the ring is drawn around (r̂, or r when uncorrected)
    """

    device: str
    rings: tuple[Ring, ...]
    image: np.ndarray
    position: tuple[float, float] | None
    error_m: float | None
    radii: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class FrameW:
    """The W data of a frame: every device heard in the window and W of Eq. 7.

    ``image`` is a float32 ndarray of shape (ny, nx), the sum of the devices' images.
    """

    t: int
    devices: tuple[DeviceW, ...]
    image: np.ndarray


@dataclass
class _DeviceState:
    last_t: int = -(2**62)
    hist_t: list[int] = field(default_factory=list)  # last L−1 samples, for Eq. 4
    hist_r: list[np.ndarray] = field(default_factory=list)
    recent: list[tuple[int, np.ndarray, np.ndarray]] = field(default_factory=list)  # t, r, score


class WPipeline:
    """Stateful W pipeline of one site.

    Parameters
    ----------
    site : the site (antennas, ground grid)
    model : a fitted :class:`RadioModel` of this site; None only with ``correction=False``
        and ``noise_detection=False`` (closed-form radii, rings of fixed width)
    correction : apply the per-antenna power regression (§3.1)
    noise_detection : drop the readings the SVM flags as noisy (§3.2)
    temporal : use the temporal features of Eq. 4 (False: current step only)
    window_ms : readings this recent (before the frame time) are combined into one r̂
    aggregate : ``"median"`` or ``"latest"`` clean reading per antenna
    levels : overlap levels of the centre of mass (:func:`center_of_mass`)
    fallback : when fewer than two antennas have a clean reading in the window, also keep the
        least suspicious readings (lowest SVM score) of the best antennas until two are left,
        instead of giving the device no position
    threshold : a reading is noisy when its SVM decision value exceeds this (0: the SVM's own
        boundary; larger values drop only the more certain outliers; see NOISE_THRESHOLD)
    """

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
        self._state: dict[str, _DeviceState] = {}
        self._counters: Counter[str] = Counter()

    @property
    def counters(self) -> Mapping[str, int]:
        """Rejected readings and degraded devices by reason (counts since construction)."""
        return dict(self._counters)

    # -- per sample ---------------------------------------------------------------------------
    def _ingest(self, device: str, samples: list[RssSample]) -> None:
        st = self._state.setdefault(device, _DeviceState())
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
    def _radii(self, st: _DeviceState, t: int) -> np.ndarray:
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
        st = self._state.get(device, _DeviceState())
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
