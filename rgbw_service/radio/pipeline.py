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

Cost (docs/radio.md, "Performance"; docs/serve.md, "Cost per frame"): the work of a frame is
batched over devices. The new readings of all devices are scored in one call per antenna, the
medians of all changed devices come from one sort, the bounds of all their rings from one call
per antenna (only for the r̂ not met before: they are cached per antenna, as RSS comes in whole
dBm and r̂ repeats), their rings are drawn together and their centres of mass found in one pass
over their images. A device whose window holds the same readings as at the previous frame
keeps its previous :class:`DeviceW` (same rings, image and position). The SVM/SVR functions
give a reading the same value alone or in a batch (:meth:`RbfMachine.decision_rows`), so the
output is the one of scoring device by device (``tests/test_radio_equivalence.py``).

The per-device state and its r̂ are in :mod:`.device_state`, the batched ring images and
centres of mass in :mod:`.ring_images`, the output types :class:`DeviceW` and :class:`FrameW`
in :mod:`.wdata` (all importable from here as before).
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Mapping
from typing import Literal

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.radio.device_state import MIN_RINGS as MIN_RINGS
from rgbw_service.radio.device_state import DeviceState, window_radii
from rgbw_service.radio.model import NoiseMode, RadioModel
from rgbw_service.radio.pathloss import closed_form_radius
from rgbw_service.radio.ring_images import centers_of_mass, device_images
from rgbw_service.radio.rings import Ring, RingRasterizer
from rgbw_service.radio.samples import clean_sample, rss_matrix
from rgbw_service.radio.wdata import DeviceW as DeviceW
from rgbw_service.radio.wdata import FrameW as FrameW
from rgbw_service.site.grid import GroundGrid
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire.codec import RssSample

log = logging.getLogger(__name__)

FORGET_MS = 30_000
"""A device not heard for this long is forgotten (its history is dropped)."""
NOISE_THRESHOLD = 1.0
"""Default SVM decision value above which a reading is dropped as noise. Chosen on a validation
crowd session (seed 11) that is not among the sessions reported in the README; at 0 (the SVM's
own boundary) the classifier drops about 40 % of readings and localization gets worse."""
FIXED_HALF_WIDTH_M = 0.5
"""Half-width of uncorrected rings (no model: no fitted bounds)."""
BOUNDS_CACHE = 4096
"""Distinct r̂ per antenna whose bounds are kept (the cache starts again beyond this)."""


def _sample_time(s: RssSample) -> int:
    return s.t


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
        self._state: dict[str, DeviceState] = {}
        self._counters: Counter[str] = Counter()
        self._total = np.zeros(self.grid.shape, dtype=np.int32)  # Σ of ``_summed`` images
        self._summed: dict[str, np.ndarray] = {}
        # antenna index → r̂ → (B_l, B_h); (antenna index, B_l, B_h) → Ring (both bounded)
        self._bounds_cache: list[dict[float, tuple[float, float]]] = [{} for _ in self.antennas]
        self._rings: dict[tuple[int, float, float], Ring] = {}
        self._frame_t: int | None = None  # the last frame's t

    def _device_state(self, dev: str) -> DeviceState:
        st = self._state.get(dev)
        if st is None:
            st = self._state[dev] = DeviceState(len(self.antennas))
        return st

    @property
    def counters(self) -> Mapping[str, int]:
        """Rejected readings and degraded devices by reason (counts since construction)."""
        return dict(self._counters)

    # -- per sample ---------------------------------------------------------------------------
    def _ingest(self, batch: list[tuple[DeviceState, list[RssSample]]]) -> None:
        """Radii (Eq. 3, §3.1) and SVM scores (Eq. 4, §3.2) of the new clean samples of
        several devices at once; appends them to each device's state."""
        rows = [s for _, kept in batch for s in kept]
        rss = rss_matrix(rows, self.antennas)
        r = closed_form_radius(rss, self._rss0, self._beta)  # Eq. 3
        if self.correction:
            assert self.model is not None
            r = self.model.correct_all(r)  # §3.1
        t = np.array([s.t for s in rows], dtype=np.int64)
        score = np.full_like(r, -np.inf)  # SVM decision value, > 0: noisy
        if self.noise_detection:
            assert self.model is not None
            # every device's last L−1 readings, then its new ones; one stacked sequence each
            seq_t: list[np.ndarray] = []
            seq_r: list[np.ndarray] = []
            start: list[np.ndarray] = []
            take: list[np.ndarray] = []
            at = off = 0
            for st, kept in batch:
                h, k = len(st.hist_t), len(kept)
                seq_t += [np.array(st.hist_t, dtype=np.int64), t[at : at + k]]
                seq_r += [*st.hist_r, r[at : at + k]]
                start.append(np.full(h + k, off, dtype=np.int64))
                take.append(np.arange(off + h, off + h + k))
                at, off = at + k, off + h + k
            ht, hr = np.concatenate(seq_t), np.vstack(seq_r)
            X = self.model.features(  # Eq. 4
                ht, hr, temporal=self.temporal, start=np.concatenate(start)
            )[np.concatenate(take)]
            score = self.model.noise_scores(X, temporal=self.temporal)  # §3.2
        keep = self._lags - 1
        at = 0
        for st, kept in batch:
            k = len(kept)
            tk, rk = t[at : at + k], r[at : at + k]
            if keep > 0:
                st.hist_t = (st.hist_t + tk.tolist())[-keep:]
                st.hist_r = (st.hist_r + list(rk))[-keep:]
            st.t = st.t + tk.tolist()
            st.r = np.concatenate((st.r, rk))
            st.score = np.concatenate((st.score, score[at : at + k]))
            at += k

    # -- per frame ----------------------------------------------------------------------------
    def _radii(self, states: list[tuple[DeviceState, int]]) -> np.ndarray:
        """One radius per antenna per device (NaN: none clean) from the first ``n`` readings
        of each (state, n): ndarray of shape (n_devices, α) (:func:`window_radii`)."""
        return window_radii(
            states,
            len(self.antennas),
            threshold=self.threshold,
            fallback=self.fallback,
            aggregate=self.aggregate,
        )

    def _bounds(self, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """[B_l, B_h] of every finite radius (Eq. 5; NaN elsewhere), one call per antenna:
        two ndarrays of the shape of ``radii`` (n_devices, α)."""
        lo = np.full(radii.shape, np.nan)
        hi = np.full(radii.shape, np.nan)
        for j, a in enumerate(self.antennas):
            ok = np.flatnonzero(np.isfinite(radii[:, j]))
            if not ok.size:
                continue
            r = radii[ok, j]
            if self.model is not None and self.correction:
                # r̂ repeats (RSS comes in whole dBm): each distinct r̂ is scored once, and a
                # radius scores the same alone or in a batch, so the cache changes no bit
                cache = self._bounds_cache[j]
                keys = r.tolist()
                miss = [v for v in dict.fromkeys(keys) if v not in cache]
                if miss:
                    if len(cache) + len(miss) > BOUNDS_CACHE:  # full: start again
                        cache.clear()
                        miss = list(dict.fromkeys(keys))
                    mlo, mhi = self.model.bounds(a, np.array(miss), self.mode)  # Eq. 5
                    cache.update(
                        zip(miss, zip(mlo.tolist(), mhi.tolist(), strict=True), strict=True)
                    )
                got = [cache[v] for v in keys]
                lo[ok, j] = [g[0] for g in got]
                hi[ok, j] = [g[1] for g in got]
            else:
                lo[ok, j] = np.maximum(r - FIXED_HALF_WIDTH_M, 0.0)
                hi[ok, j] = r + FIXED_HALF_WIDTH_M
        return lo, hi

    def _images(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Ring images of devices with bounds (n_devices, α) (NaN: no ring): uint8 ndarray
        (n_devices, ny, nx) (:func:`device_images`)."""
        fitted = self.model is not None and self.correction
        return device_images(self.rasterizer, self._axy, lo, hi, fitted=fitted)

    def _ring(self, j: int, lo: float, hi: float) -> Ring:
        """Antenna ``j``'s ring [lo, hi] (one shared immutable object per distinct ring)."""
        key = (j, lo, hi)
        ring = self._rings.get(key)
        if ring is None:
            if len(self._rings) >= BOUNDS_CACHE * len(self.antennas):
                self._rings.clear()
            ring = self._rings[key] = Ring(
                self.antennas[j], float(self._axy[j, 0]), float(self._axy[j, 1]), lo, hi
            )
        return ring

    def _devices(self, todo: list[tuple[str, DeviceState, int]]) -> list[DeviceW]:
        """The W data of devices whose windows are the first ``n`` rows of their states."""
        radii = self._radii([(st, n) for _, st, n in todo])
        lo, hi = self._bounds(radii)
        images = self._images(lo, hi)
        ring_ok = np.isfinite(lo)
        lo_l, hi_l, ok_l = lo.tolist(), hi.tolist(), ring_ok.tolist()
        located = np.flatnonzero(np.count_nonzero(ring_ok, axis=1) >= MIN_RINGS)
        centres = dict(
            zip(
                located.tolist(),
                centers_of_mass(self.grid, images[located], self.levels),
                strict=True,
            )
        )
        radius_ok = np.isfinite(radii)
        out = []
        for i, (dev, st, _) in enumerate(todo):
            rings = tuple(
                self._ring(j, lo_l[i][j], hi_l[i][j]) for j, ok in enumerate(ok_l[i]) if ok
            )
            pos: tuple[float, float] | None = None
            err: float | None = None
            note: str | None = None
            if len(rings) < MIN_RINGS:
                note = f"device-frame: fewer than {MIN_RINGS} clean rings"
            else:
                found = centres[i]
                if found is None:
                    note = "device-frame: rings do not intersect"
                else:
                    pos, err = found
            named = {a: float(radii[i, j]) for j, a in enumerate(self.antennas) if radius_ok[i, j]}
            st.cached, st.note = DeviceW(dev, rings, images[i], pos, err, named), note
            out.append(st.cached)
        return out

    def _frame_devices(self, devices: list[str], t: int) -> tuple[DeviceW, ...]:
        """The W data of known devices at time ``t``, reusing a device's last answer when its
        window holds the same readings."""
        todo: list[tuple[str, DeviceState, int]] = []
        for dev in devices:
            st = self._device_state(dev)
            n = st.window(t, self.window_ms)
            key = (st.base, st.base + n)
            if st.key != key or st.cached is None:
                st.key = key
                todo.append((dev, st, n))
        if todo:
            self._devices(todo)
        out = []
        for dev in devices:
            st = self._state[dev]
            assert st.cached is not None
            if st.note is not None:
                self._counters[st.note] += 1
            out.append(st.cached)
        return tuple(out)

    def device(self, device: str, t: int) -> DeviceW:
        """The W data of a known device at time ``t`` (after its samples were ingested)."""
        return self._frame_devices([device], t)[0]

    def process(self, frame: FrameBundle) -> FrameW:
        """The W data of one frame (frames must come in time order: a frame before the previous
        one, as after a camera's clock was stepped back, starts again from no device state,
        counted as ``frame: before the previous frame, state cleared``)."""
        if self._frame_t is not None and frame.t < self._frame_t:
            # the devices' newest sample times are of the old time: their samples of the new
            # time would be taken as seen until the clock is back where it was
            self._counters["frame: before the previous frame, state cleared"] += 1
            self._state.clear()
            self._summed.clear()
            self._total[:] = 0
        self._frame_t = frame.t
        by_dev: dict[str, list[RssSample]] = {}
        for s in frame.rss:
            by_dev.setdefault(s.device, []).append(s)
        batch: list[tuple[DeviceState, list[RssSample]]] = []
        for dev, samples in by_dev.items():
            st = self._device_state(dev)
            last = st.last_t
            new = sorted([s for s in samples if s.t > last], key=_sample_time)
            if not new:
                continue
            st.last_t = new[-1].t
            kept = [k for s in new if (k := clean_sample(s, self.antennas, self._counters))]
            if kept:
                batch.append((st, kept))
        if batch:
            self._ingest(batch)
        devices = self._frame_devices(sorted(by_dev), frame.t)
        # Eq. 7: W = Σ_devices ring images (integer counts: kept as a running sum)
        now = {d.device: d.image for d in devices}
        for dev, img in self._summed.items():
            if now.get(dev) is not img:
                self._total -= img
        for dev, img in now.items():
            if self._summed.get(dev) is not img:
                self._total += img
        self._summed = now
        stale = [dev for dev, st in self._state.items() if st.last_t < frame.t - FORGET_MS]
        for dev in stale:
            del self._state[dev]
        return FrameW(frame.t, devices, self._total.astype(np.float32))


_centers = centers_of_mass  # its name here before it moved (the tests use it)
