"""How much an association with a look-ahead could keep identities: a research measurement,
not a tracker of the product (docs/tracking.md, "A look-ahead, measured").

The tracker's frame-by-frame assignment decides each pass between two people on the frame
of the pass. Here a beam of ``B`` global hypotheses decides it later: at every frame each
hypothesis spawns one child with the tracker's own assignment and one per pairwise swap of
two confirmed tracks' detections that both gates allow (and that costs at most ``D_MAX`` more);
a hypothesis scores Σ (d² + ln |S|) over its assigned pairs, plus ``C_MISS`` per confirmed
track missed and ``C_BIRTH`` per detection left to start a track (the Gaussian negative log
likelihood, ×2); the ``B`` cheapest survive. The best hypothesis at the *last* frame is
replayed into the identity pipeline: a hindsight smoother, the upper bound of any fixed-lag
version. ``B = 1`` is the tracker itself.

    python bench/lookahead_beam.py B DETECTOR WORKDIR PEOPLE SEED...

``WORKDIR`` holds the scenes and models of ``rgbw experiment table3 --workdir`` (tuning seeds
need ``--allow-tuning-seeds`` there); detections are cached in ``WORKDIR/detections``.
Environment: ``C_MISS`` (default 2), ``C_BIRTH`` (9), ``D_MAX`` (6).
"""

from __future__ import annotations

import copy
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from rgbw_service.evaluation.identity import assignment_accuracy
from rgbw_service.recording.reader import Recording
from rgbw_service.track.base import Association
from rgbw_service.track.evaluate import run_recording, tracking_for
from rgbw_service.track.metrics import mot_scores
from rgbw_service.track.summaries import same_track_runs, same_track_summary
from rgbw_service.track.tracklets import TrackletEvents

C_MISS = float(os.environ.get("C_MISS", 2))
C_BIRTH = float(os.environ.get("C_BIRTH", 9))
D_MAX = float(os.environ.get("D_MAX", 6))


class Probe:
    """The tracker's associator, recording what a hypothesis needs (or replaying a forced
    association)."""

    def __init__(self, base: Any) -> None:
        self.base = base
        self.forced: Association | None = None
        self.info: tuple[Association, np.ndarray, np.ndarray, np.ndarray] | None = None

    def associate(self, tracks: list[Any], det: np.ndarray) -> Association:
        if self.forced is not None:
            a, self.forced = self.forced, None
            return a
        a: Association = self.base.associate(tracks, det)
        d2, _ = self.base.distances(tracks, det)
        ld = np.zeros(0)
        if tracks:
            _, s = self.base.updater.innovation_many([tr.state for tr in tracks])
            ld = np.log(np.linalg.det(s))
        conf = np.array([tr.confirmed for tr in tracks], dtype=bool)
        self.info = (a, d2, ld, conf)
        return a


def cost_of(a: Association, d2: np.ndarray, ld: np.ndarray, conf: np.ndarray) -> float:
    c = sum(d2[i, j] + ld[i] for i, j in a.pairs)
    c += C_MISS * sum(1 for i in a.unassigned_tracks if conf[i])
    return float(c + C_BIRTH * len(a.unassigned_detections))


def swaps(a: Association, d2: np.ndarray, ld: np.ndarray, conf: np.ndarray) -> list[Association]:
    """The pairwise swaps of two confirmed tracks' detections that both gates allow."""
    out, pairs, g = [], list(a.pairs), a.gated
    base = cost_of(a, d2, ld, conf)
    for x in range(len(pairs)):
        for y in range(x + 1, len(pairs)):
            (i, di), (k, dk) = pairs[x], pairs[y]
            if not (conf[i] and conf[k] and g[i, dk] and g[k, di]):
                continue
            new = pairs.copy()
            new[x], new[y] = (i, dk), (k, di)
            b = Association(
                pairs=tuple(sorted(new)),
                unassigned_tracks=a.unassigned_tracks,
                unassigned_detections=a.unassigned_detections,
                gated=g,
            )
            if cost_of(b, d2, ld, conf) - base <= D_MAX:
                out.append(b)
    return out


def beam(frames: list[tuple[int, np.ndarray]], tracker: Any, width: int) -> list[Any]:
    """The best final hypothesis' (tracks, tracklet events) per frame."""
    tracker.associator = Probe(tracker.associator)
    hyps: list[tuple[float, Any, Any]] = [(0.0, tracker, None)]  # score, tracker, history
    for t, det in frames:
        kids = []
        for score, tr0, hist in hyps:
            c = copy.deepcopy(tr0)
            out = c.update(t, det)
            assert c.associator.info is not None
            a, d2, ld, conf = c.associator.info
            kids.append((score + cost_of(a, d2, ld, conf), c, (hist, out, c.events)))
            for alt in swaps(a, d2, ld, conf) if width > 1 else []:
                c2 = copy.deepcopy(tr0)
                c2.associator.forced = alt
                out2 = c2.update(t, det)
                kids.append((score + cost_of(alt, d2, ld, conf), c2, (hist, out2, c2.events)))
        kids.sort(key=lambda k: k[0])
        hyps = kids[:width]
    seq, node = [], hyps[0][2]
    while node is not None:
        node, out, ev = node
        seq.append((out, ev))
    return seq[::-1]


class _Record:
    """Pass 1: keeps each frame's detections, tracks nothing."""

    def __init__(self) -> None:
        self.frames: list[tuple[int, np.ndarray]] = []
        self.events = TrackletEvents()

    def update(self, t: int, det: np.ndarray) -> list[Any]:
        self.frames.append((t, np.asarray(det, dtype=float).reshape(-1, 2)))
        return []


class _Replay:
    """Pass 2: the beam's tracks, frame by frame."""

    def __init__(self, seq: list[Any]) -> None:
        self.seq, self.k, self.events = seq, 0, TrackletEvents()

    def update(self, t: int, det: np.ndarray) -> list[Any]:
        out, self.events = self.seq[self.k]
        self.k += 1
        return list(out)


class _Config:
    def __init__(self, tracker: Any) -> None:
        self.tracker = tracker

    def build(self) -> Any:
        return self.tracker


def main(argv: list[str]) -> None:
    width, det, work, people = int(argv[0]), argv[1], Path(argv[2]), int(argv[3])
    seeds = [int(s) for s in argv[4:]]
    right = pairs = 0.0
    idf1, same = [], []
    for seed in seeds:
        rec = Recording(work / f"scene-indoor-{people}-{seed}-40s")
        model = work / f"model-indoor-{50000 + seed}.json"
        kw: dict[str, Any] = dict(model=model, detector=det, methods=("temporal",), seed=seed)
        kw["cache_dir"] = work / "detections"
        rec1 = _Record()
        run_recording(rec, tracking=_Config(rec1), **kw)
        t0 = time.perf_counter()
        seq = beam(rec1.frames, tracking_for(det).build(), width)
        took = time.perf_counter() - t0
        run = run_recording(rec, tracking=_Config(_Replay(seq)), **kw)
        acc, n = assignment_accuracy(
            run.anchors["temporal"], run.carrier, first_heard=run.first_heard, after_ms=10_000
        )
        right, pairs = right + acc * n, pairs + n
        idf1.append(mot_scores((tf, r["temporal"]) for tf, r in run.frames)["idf1"])
        same.append(same_track_summary(same_track_runs(run))["same_track_weighted_s"])
        print(f"  seed {seed}: temporal after 10 s {acc:.3f}, IDF1 {idf1[-1]:.3f} ({took:.0f} s)")
    print(
        f"B={width} {det} {people} people: temporal after 10 s {right / pairs:.3f}, "
        f"IDF1 {np.mean(idf1):.3f}, same track {np.mean(same):.2f} s (weighted)"
    )


if __name__ == "__main__":
    main(sys.argv[1:])
