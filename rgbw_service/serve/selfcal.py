"""Live self-calibration (paper §3: "we adjust the learned model automatically at test time").

While the service runs, the moments when the camera sees exactly one person and exactly one
device is heard are labelled data: that device's RSS samples near the frame time, labelled with
the person's position. :class:`SelfCalibration` collects them (through the radio issue's
:class:`~rgbw_service.radio.samples.SampleCollector`, which checks every reading), and once
enough samples cover enough of the area it refits the radio model in a background thread. The
new model is handed to ``on_model``, which the engine applies between two frames (an atomic
swap: a frame is processed with one model or the other, never a mix).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from typing import Any

import numpy as np

from rgbw_service.radio.samples import LabelledSamples, SampleCollector
from rgbw_service.site.model import Site
from rgbw_service.stream.frames import FrameBundle
from rgbw_service.wire.codec import PersonOut, RssSample

log = logging.getLogger(__name__)

FitFn = Callable[[Site, LabelledSamples], Any]


def _default_fit(site: Site, samples: LabelledSamples) -> Any:
    from rgbw_service.radio.model import fit_model

    return fit_model(site, samples)


class SelfCalibration:
    """Collect labelled samples from single-person moments and refit periodically.

    Parameters
    ----------
    site : the site
    on_model : receives each refitted model (called from the refit thread)
    max_age_ms : only samples at most this much older than the frame are labelled with the
        person's position at the frame (people move about 1 m/s)
    min_samples : samples needed before the first refit
    min_cells : distinct 1 m × 1 m cells the samples must cover before a refit
    refit_every_s : least time between two refits
    max_samples : the newest this many labelled samples are kept (older ones are forgotten)
    fit : the fitting function (default: the radio issue's ``fit_model``)
    """

    def __init__(
        self,
        site: Site,
        on_model: Callable[[Any], None],
        *,
        max_age_ms: int = 250,
        min_samples: int = 600,
        min_cells: int = 16,
        refit_every_s: float = 120.0,
        max_samples: int = 20_000,
        fit: FitFn = _default_fit,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.site = site
        self.on_model = on_model
        self.max_age_ms = max_age_ms
        self.min_samples = min_samples
        self.min_cells = min_cells
        self.refit_every_s = refit_every_s
        self.fit = fit
        self.clock = clock
        self.collector = SampleCollector(site)  # checks readings; counts the bad ones
        self._kept: deque[tuple[RssSample, tuple[float, float]]] = deque(maxlen=max_samples)
        self.counters: Counter[str] = Counter()
        self._last_t: dict[str, int] = {}  # device → newest sample time labelled
        self._cells: set[tuple[int, int]] = set()
        self._last_refit: float | None = None
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def observe(self, frame: FrameBundle, people: list[PersonOut]) -> int:
        """Label the frame's fresh samples if it is a single-person, single-device moment;
        returns the number of samples added."""
        if len(people) != 1 or len(frame.devices) != 1:
            return 0
        p = people[0]
        added = 0
        with self._lock:
            if len(self._last_t) > 1024:  # older than max_age_ms: never labelled again
                horizon = frame.t - self.max_age_ms
                self._last_t = {d: t for d, t in self._last_t.items() if t >= horizon}
            for s in frame.rss:
                if frame.t - s.t > self.max_age_ms or s.t <= self._last_t.get(s.device, -1):
                    continue
                self._last_t[s.device] = s.t
                if self.collector.add(s, (p.x, p.y)):
                    self._kept.append((s, (p.x, p.y)))
                    added += 1
                    self._cells.add((int(np.floor(p.x)), int(np.floor(p.y))))
            if len(self.collector) > 2 * len(self._kept):  # between refits: stay bounded
                self._rebuild_collector()
        self.counters["moments"] += 1
        self.counters["samples"] += added
        return added

    @property
    def ready(self) -> bool:
        """Whether enough labelled data covers enough of the area for a refit."""
        return len(self._kept) >= self.min_samples and len(self._cells) >= self.min_cells

    @property
    def refitting(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _rebuild_collector(self) -> None:
        """The collector again from the kept window only (memory stays bounded); its counts of
        rejected readings carry over. Call with the lock held."""
        counters = self.collector.counters
        self.collector = SampleCollector(self.site)
        for sample, xy in self._kept:
            self.collector.add(sample, xy)
        self.collector.counters = counters  # the readings were counted when first added

    def maybe_refit(self) -> bool:
        """Start a background refit when due; returns whether one was started."""
        if self.refitting or not self.ready:
            return False
        now = self.clock()
        if self._last_refit is not None and now - self._last_refit < self.refit_every_s:
            return False
        self._last_refit = now
        with self._lock:
            self._rebuild_collector()
            samples = self.collector.samples()
        self._thread = threading.Thread(
            target=self._refit, args=(samples,), name="rgbw-selfcal", daemon=True
        )
        self._thread.start()
        return True

    def _refit(self, samples: LabelledSamples) -> None:
        t0 = time.monotonic()
        try:
            model = self.fit(self.site, samples)
            # saving the model or building the engine on it may fail too (a full disk)
            self.on_model(model)
        except Exception as exc:  # a failed refit keeps the current model
            self.counters["refit_errors"] += 1
            log.warning("self-calibration refit on %d samples failed: %s", len(samples), exc)
            return
        self.counters["refits"] += 1
        pr = getattr(model, "position_radius_", None)
        log.warning(
            "self-calibration: refitted the radio model on %d samples (%d cells) in %.1f s; "
            "W-only position radius %s",
            len(samples),
            len(self._cells),
            time.monotonic() - t0,
            "not measured" if pr is None else f"{pr.m:.2f} m",
        )

    def join(self, timeout: float | None = None) -> None:
        """Wait for a running refit (tests, shutdown)."""
        if self._thread is not None:
            self._thread.join(timeout)

    def snapshot(self) -> dict[str, int]:
        # a copy first: the refit thread may add a key while the status is read
        out = {f"selfcal:{k}": v for k, v in dict(self.counters).items()}
        out["selfcal:collected"] = len(self._kept)
        out["selfcal:cells"] = len(self._cells)
        return out
