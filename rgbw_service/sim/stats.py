"""The paper's Fig. 2a/2b statistics of the closed-form radius, measured on any recording.

For every RSS reading (one antenna of one sample) whose device has a truth row within 100 ms,
the error is ``r_closed − r_true`` where ``r_closed`` is Eq. 3 with the site's *nominal*
``rss0``/``beta`` and ``r_true`` the horizontal distance from the carrier's ground point to the
antenna's (x, y) (ring images live on the ground plane). Only recorded data is used, so the
same numbers can be measured on a real recording.

Run ``python -m rgbw_service.sim DIR [DIR ...]`` on recordings.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from rgbw_service.errors import InputError, RgbwError, error_lines
from rgbw_service.radio.pathloss import closed_form_radius
from rgbw_service.recording.reader import Recording, TruthRow
from rgbw_service.site.model import Site
from rgbw_service.wire.codec import RssSample

MATCH_MS = 100
BIN_EDGES_M = (0.0, 2.0, 4.0, 6.0, 8.0, 12.0)


@dataclass(frozen=True)
class DistanceBin:
    """Errors of readings with ``lo ≤ r_true < hi`` (a box of Fig. 2b)."""

    lo: float
    hi: float
    n: int
    median: float
    q25: float
    q75: float


@dataclass(frozen=True)
class Fig2Stats:
    """Fig. 2a/2b statistics of the closed-form radius error ``r_closed − r_true`` (metres).

    ``share_gt_1_5m`` is the share with |error| > 1.5 m (the paper's noise label, §3.2);
    ``share_10db`` the share of readings more than 10 dB from a log-distance law fitted per
    antenna to (log10 r_true, RSS); ``near_*``/``far_*`` describe the nearest and farthest
    third of the readings by r_true.
    """

    n: int
    mean: float
    median: float
    std: float
    iqr: float
    share_gt_1_5m: float
    share_10db: float
    near_median: float
    far_median: float
    near_iqr: float
    far_iqr: float
    bins: tuple[DistanceBin, ...]

    def table(self) -> str:
        """A plain-text summary (the format of ``docs/simulator.md``)."""
        lines = [
            f"readings {self.n}",
            f"error mean {self.mean:+.2f} m, median {self.median:+.2f} m, sd {self.std:.2f} m, "
            f"IQR {self.iqr:.2f} m",
            f"|error| > 1.5 m: {100 * self.share_gt_1_5m:.0f}%   "
            f"|RSS − fitted law| > 10 dB: {100 * self.share_10db:.1f}%",
            f"nearest third: median {self.near_median:+.2f} m, IQR {self.near_iqr:.2f} m; "
            f"farthest third: median {self.far_median:+.2f} m, IQR {self.far_iqr:.2f} m",
            "r_true bin   n      q25     median  q75",
        ]
        for b in self.bins:
            lines.append(
                f"[{b.lo:4.1f},{b.hi:4.1f}) {b.n:6d} {b.q25:+7.2f} {b.median:+7.2f} {b.q75:+7.2f}"
            )
        return "\n".join(lines)


def radio_readings(
    site: Site, items: Iterable[object]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pair every RSS reading with its carrier's true position.

    Parameters
    ----------
    site : the site (antenna positions and nominal parameters)
    items : RssSample and TruthRow objects in any order (anything else is ignored)

    Returns
    -------
    r_true : ndarray of shape (n,), horizontal distance to the antenna, metres
    r_closed : ndarray of shape (n,), Eq. 3 with the nominal parameters, metres
    rss : ndarray of shape (n,), dBm
    antenna : ndarray of shape (n,), int index into ``site.antennas``
    """
    samples: list[RssSample] = []
    truth: dict[str, list[tuple[int, float, float]]] = {}
    for it in items:
        if isinstance(it, RssSample):
            samples.append(it)
        elif isinstance(it, TruthRow) and it.device:
            truth.setdefault(it.device, []).append((it.t, it.x, it.y))
    index = {a.id: k for k, a in enumerate(site.antennas)}
    tracks = {d: np.array(sorted(v), dtype=float) for d, v in truth.items()}
    xs: list[float] = []
    ys: list[float] = []
    rss: list[float] = []
    ant: list[int] = []
    for s in samples:
        tr = tracks.get(s.device)
        if tr is None:
            continue
        j = int(np.searchsorted(tr[:, 0], s.t))
        cand = [c for c in (j - 1, j) if 0 <= c < len(tr)]
        best = min(cand, key=lambda c: abs(tr[c, 0] - s.t))
        if abs(tr[best, 0] - s.t) > MATCH_MS:
            continue
        for a_id, v in s.rss.items():
            if a_id in index:
                xs.append(float(tr[best, 1]))
                ys.append(float(tr[best, 2]))
                rss.append(float(v))
                ant.append(index[a_id])
    a = np.asarray(ant, dtype=np.int64)
    axy = site.antenna_xy
    r_true = (
        np.hypot(np.asarray(xs) - axy[a, 0], np.asarray(ys) - axy[a, 1]) if len(a) else np.zeros(0)
    )
    rss0 = np.array([x.rss0 for x in site.antennas])[a]
    beta = np.array([x.beta for x in site.antennas])[a]
    r_closed = closed_form_radius(np.asarray(rss, dtype=float), rss0, beta)  # Eq. 3
    return np.asarray(r_true), r_closed, np.asarray(rss, dtype=float), a


def _share_10db(r_true: np.ndarray, rss: np.ndarray, antenna: np.ndarray) -> float:
    """Share of readings > 10 dB off a least-squares log-distance law fitted per antenna."""
    off = np.zeros(len(rss), dtype=bool)
    for k in np.unique(antenna):
        sel = antenna == k
        if sel.sum() < 3:
            continue
        x = np.log10(np.maximum(r_true[sel], 1.0))
        A = np.column_stack([np.ones_like(x), x])
        coef, *_ = np.linalg.lstsq(A, rss[sel], rcond=None)
        off[sel] = np.abs(rss[sel] - A @ coef) > 10.0
    return float(off.mean()) if len(off) else float("nan")


def _iqr(v: np.ndarray) -> float:
    q25, q75 = np.percentile(v, [25, 75])
    return float(q75 - q25)


def fig2_statistics(site: Site, items: Iterable[object]) -> Fig2Stats:
    """Fig. 2a/2b statistics of a recording's (or :func:`generate`'s) items.

    Raises
    ------
    InputError
        (a ``ValueError``) when fewer than 30 readings can be paired with truth.
    """
    r_true, r_closed, rss, antenna = radio_readings(site, items)
    if len(r_true) < 30:
        raise InputError(f"need at least 30 RSS readings paired with truth, got {len(r_true)}")
    err = r_closed - r_true
    order = np.argsort(r_true, kind="stable")
    third = len(order) // 3
    near, far = err[order[:third]], err[order[-third:]]
    bins = []
    for lo, hi in itertools.pairwise(BIN_EDGES_M):
        e = err[(r_true >= lo) & (r_true < hi)]
        if len(e):
            q25, med, q75 = (float(v) for v in np.percentile(e, [25, 50, 75]))
            bins.append(DistanceBin(lo, hi, len(e), med, q25, q75))
    return Fig2Stats(
        n=len(err),
        mean=float(err.mean()),
        median=float(np.median(err)),
        std=float(err.std()),
        iqr=_iqr(err),
        share_gt_1_5m=float((np.abs(err) > 1.5).mean()),
        share_10db=_share_10db(r_true, rss, antenna),
        near_median=float(np.median(near)),
        far_median=float(np.median(far)),
        near_iqr=_iqr(near),
        far_iqr=_iqr(far),
        bins=tuple(bins),
    )


def recording_statistics(directory: str) -> Fig2Stats:
    """:func:`fig2_statistics` of a recording directory (needs its ``truth.csv``)."""
    rec = Recording(directory)
    items: list[object] = [m for _, _, m in rec.messages()]
    items.extend(rec.truth_rows())
    try:
        return fig2_statistics(rec.site, items)
    except InputError as exc:
        raise InputError(f"{directory}: {exc}") from None


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m rgbw_service.sim",
        description="Fig. 2a/2b statistics of the closed-form radius (Eq. 3) of recordings.",
    )
    parser.add_argument("recordings", nargs="+", help="recording directories (with truth.csv)")
    args = parser.parse_args(argv)
    for d in args.recordings:
        try:
            stats = recording_statistics(d)
        except RgbwError as exc:  # a bad recording: one line, exit 2, as the rgbw commands do
            print(*error_lines(parser.prog, exc), sep="\n", file=sys.stderr)
            return 2
        print(f"== {d}")
        print(stats.table())
    return 0


if __name__ == "__main__":
    sys.exit(main())
