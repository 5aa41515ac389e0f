"""Labelled RSS samples: what the radio model is fitted on (paper §3, §6.1).

A labelled sample is one ``<RSS, device>`` sample together with the true ground position of the
device's carrier at the sample's capture time. Offline the truth comes from a recording's
``truth.csv`` (rows are per camera frame; samples fall between frames, so the carrier's position
is interpolated linearly in time). Live, the same container is filled from the moments when RGB
sees exactly one person and one device is heard (:class:`SampleCollector`).

RSS readings are checked at this boundary with :func:`split_rss_values`; every reading left out
is counted by reason in a :class:`Counters` map and logged.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.recording.reader import Recording
from rgbw_service.site.model import Ground, Site
from rgbw_service.wire.codec import RssSample, split_rss_values

log = logging.getLogger(__name__)

MAX_TRUTH_GAP_MS = 500
"""A sample is labelled only when truth rows of its carrier lie on both sides within this gap."""


def reason_kind(reason: str) -> str:
    """Short counter key of a :func:`split_rss_values` reason."""
    if reason.startswith("unknown antenna"):
        return "reading: unknown antenna"
    if "not a finite number" in reason:
        return "reading: non-finite RSS"
    if "outside" in reason:
        return "reading: RSS out of range"
    return "reading: other"


def clean_sample(
    sample: RssSample, antennas: Sequence[str], counters: Counter[str]
) -> RssSample | None:
    """The plausible readings of ``sample`` (None if none), counting and logging the others."""
    kept, bad = split_rss_values(sample, antennas)
    for antenna, reason in bad:
        counters[reason_kind(reason)] += 1
        log.debug("device %s t=%d antenna %s: %s", sample.device, sample.t, antenna, reason)
    if kept is None:
        counters["sample: no valid reading"] += 1
    return kept


def rss_matrix(samples: Sequence[RssSample], antennas: Sequence[str]) -> np.ndarray:
    """RSS of cleaned samples as a matrix, NaN where an antenna did not hear a sample.

    Returns an ndarray of shape (n_samples, n_antennas), dBm, columns in ``antennas`` order.
    """
    col = {a: j for j, a in enumerate(antennas)}
    out = np.full((len(samples), len(antennas)), np.nan)
    for i, s in enumerate(samples):
        for a, v in s.rss.items():
            j = col.get(a)
            if j is not None:
                out[i, j] = v
    return out


@dataclass(frozen=True)
class LabelledSamples:
    """RSS samples with the true position of their carrier.

    Attributes
    ----------
    antennas : antenna ids, the column order of ``rss``
    t : ndarray of shape (n,), int64 capture times, UNIX ms
    device : tuple of n device ids
    rss : ndarray of shape (n, n_antennas), dBm; NaN where the antenna did not hear the sample
    xy : ndarray of shape (n, 2), the carrier's true ground position at ``t``, metres
    """

    antennas: tuple[str, ...]
    t: np.ndarray
    device: tuple[str, ...]
    rss: np.ndarray
    xy: np.ndarray

    def __post_init__(self) -> None:
        for name, dtype in (("t", None), ("rss", np.float64), ("xy", np.float64)):
            value = getattr(self, name)
            if not isinstance(value, np.ndarray):
                object.__setattr__(self, name, np.asarray(value, dtype=dtype))
        if self.t.ndim != 1 or (self.t.size and self.t.dtype.kind not in "iu"):
            raise InputError(
                f"t: expected integer capture times (UNIX ms) of shape (n,), got "
                f"{self.t.dtype} of shape {self.t.shape}"
            )
        n = len(self.t)
        if self.rss.shape != (n, len(self.antennas)):
            raise InputError(
                f"rss: expected shape ({n}, {len(self.antennas)}), got {self.rss.shape}"
            )
        if self.xy.shape != (n, 2) or len(self.device) != n:
            raise InputError(
                f"xy, device: expected shape ({n}, 2) and {n} ids, got {self.xy.shape} and "
                f"{len(self.device)}"
            )
        if np.isinf(self.rss).any():
            raise InputError("rss: expected dBm, NaN where not heard; got infinite values")
        if not np.all(np.isfinite(self.xy)):
            raise InputError("xy: expected finite true positions, metres; got NaN or infinite")

    def __len__(self) -> int:
        return len(self.t)

    def true_radius(self, site: Site) -> np.ndarray:
        """Ground distance carrier → antenna (x, y): ndarray of shape (n, n_antennas), metres."""
        pos = {a.id: (a.x, a.y) for a in site.antennas}
        axy = np.array([pos[a] for a in self.antennas], dtype=float).reshape(-1, 2)
        return np.asarray(np.linalg.norm(self.xy[:, None, :] - axy[None, :, :], axis=2))

    def wire_sample(self, i: int) -> RssSample:
        """Sample ``i`` as the wire's ``RssSample``: the antennas that heard it (NaN left out)."""
        rss = self.rss[i]
        heard = {a: float(v) for a, v in zip(self.antennas, rss, strict=True) if np.isfinite(v)}
        return RssSample(int(self.t[i]), self.device[i], heard)

    def subset(self, mask: np.ndarray) -> LabelledSamples:
        """The samples where ``mask`` (bool, shape (n,)) is true."""
        idx = np.flatnonzero(mask)
        return LabelledSamples(
            self.antennas,
            self.t[idx],
            tuple(self.device[i] for i in idx),
            self.rss[idx],
            self.xy[idx],
        )

    @staticmethod
    def concat(parts: Sequence[LabelledSamples]) -> LabelledSamples:
        """Samples of several sessions in one container (the antennas must agree)."""
        if not parts:
            raise InputError("parts: expected at least one LabelledSamples")
        ant = parts[0].antennas
        for p in parts:
            if p.antennas != ant:
                raise InputError(f"antennas: expected {ant}, got {p.antennas}")
        return LabelledSamples(
            ant,
            np.concatenate([p.t for p in parts]),
            tuple(d for p in parts for d in p.device),
            np.concatenate([p.rss for p in parts]),
            np.concatenate([p.xy for p in parts]),
        )


class SampleCollector:
    """Accumulates ``(sample, true position)`` pairs into :class:`LabelledSamples`.

    This is what self-calibration feeds, offline from a recording and live from the moments
    when RGB sees exactly one person while one device is heard.
    """

    def __init__(self, site: Site) -> None:
        self.antennas = site.antenna_ids
        self.counters: Counter[str] = Counter()
        self._samples: list[RssSample] = []
        self._xy: list[tuple[float, float]] = []

    def add(self, sample: RssSample, xy: tuple[float, float]) -> bool:
        """Add a sample with its carrier's position; False when no reading was usable."""
        if not (np.isfinite(xy[0]) and np.isfinite(xy[1])):
            self.counters["sample: non-finite truth"] += 1
            return False
        kept = clean_sample(sample, self.antennas, self.counters)
        if kept is None:
            return False
        self._samples.append(kept)
        self._xy.append((float(xy[0]), float(xy[1])))
        return True

    def __len__(self) -> int:
        return len(self._samples)

    def samples(self) -> LabelledSamples:
        """Everything collected so far."""
        return LabelledSamples(
            self.antennas,
            np.array([s.t for s in self._samples], dtype=np.int64),
            tuple(s.device for s in self._samples),
            rss_matrix(self._samples, self.antennas),
            np.array(self._xy, dtype=float).reshape(-1, 2),
        )


def _tracks(recording: Recording) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each device's carrier track from truth.csv: device → (t (m,), xy (m, 2))."""
    rows: dict[str, list[tuple[int, float, float]]] = {}
    for r in recording.truth_rows():
        if r.device is not None:
            rows.setdefault(r.device, []).append((r.t, r.x, r.y))
    out = {}
    for dev, lst in rows.items():
        arr = np.array(lst, dtype=float)
        out[dev] = (arr[:, 0].astype(np.int64), arr[:, 1:3])
    return out


def interpolate_track(
    track_t: np.ndarray, track_xy: np.ndarray, t: int, max_gap_ms: int = MAX_TRUTH_GAP_MS
) -> tuple[float, float] | None:
    """Linear interpolation of a track (times (m,), positions (m, 2)) at ``t``; None outside
    the track or inside a gap longer than ``max_gap_ms``."""
    k = int(np.searchsorted(track_t, t, side="left"))
    if k < len(track_t) and track_t[k] == t:
        return float(track_xy[k, 0]), float(track_xy[k, 1])
    if k == 0 or k == len(track_t):
        return None
    t0, t1 = int(track_t[k - 1]), int(track_t[k])
    if t1 - t0 > max_gap_ms:
        return None
    w = (t - t0) / (t1 - t0)
    p = (1.0 - w) * track_xy[k - 1] + w * track_xy[k]
    return float(p[0]), float(p[1])


def labelled_samples(
    recording: Recording, *, counters: Counter[str] | None = None
) -> LabelledSamples:
    """Every RSS sample of a recording labelled with its carrier's interpolated position.

    Samples of devices nobody carries in truth.csv, or at times outside the carrier's track,
    are left out and counted (``sample: no truth``).
    """
    collector = SampleCollector(recording.site)
    tracks = _tracks(recording)
    for _, _, msg in recording.messages():
        if not isinstance(msg, RssSample):
            continue
        tr = tracks.get(msg.device)
        xy = None if tr is None else interpolate_track(tr[0], tr[1], msg.t)
        if xy is None:
            collector.counters["sample: no truth"] += 1
            continue
        collector.add(msg, xy)
    if counters is not None:
        counters.update(collector.counters)
    return collector.samples()


def device_sequences(
    samples: LabelledSamples,
) -> Iterable[tuple[str, np.ndarray]]:
    """Indices of each device's samples in time order: yields ``(device, idx (m,))``."""
    by_dev: dict[str, list[int]] = {}
    for i, d in enumerate(samples.device):
        by_dev.setdefault(d, []).append(i)
    for d, idx in by_dev.items():
        arr = np.asarray(idx, dtype=np.int64)
        yield d, arr[np.argsort(samples.t[arr], kind="stable")]


def area_coverage(
    samples: LabelledSamples, ground: Ground, *, cell_m: float = 1.0
) -> tuple[int, int]:
    """How much of the ground area the labelled positions cover: (cells of side ``cell_m``
    holding at least one sample's position, cells in the area). A walk that covers little of
    the area gives a model, and a W-only position radius, for that part only."""
    nx = max(int(np.ceil((ground.x_max - ground.x_min) / cell_m - 1e-9)), 1)
    ny = max(int(np.ceil((ground.y_max - ground.y_min) / cell_m - 1e-9)), 1)
    xy = samples.xy.reshape(-1, 2)
    inside = (
        (xy[:, 0] >= ground.x_min)
        & (xy[:, 0] < ground.x_max)
        & (xy[:, 1] >= ground.y_min)
        & (xy[:, 1] < ground.y_max)
    )
    ix = np.minimum(((xy[inside, 0] - ground.x_min) // cell_m).astype(int), nx - 1)
    iy = np.minimum(((xy[inside, 1] - ground.y_min) // cell_m).astype(int), ny - 1)
    return len(set(zip(ix.tolist(), iy.tolist(), strict=True))), nx * ny
