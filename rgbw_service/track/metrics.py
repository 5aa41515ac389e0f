"""Tracking quality, MOTA and IDF1, computed by py-motmetrics (CLEAR-MOT and identity scores).

A track and a truth person match when they are at most ``max_distance`` metres apart (the
paper's 1 m true-positive distance); motmetrics takes squared distances, so the threshold is
passed squared. A person listed once per device they carry (``truth.csv``) is one object. MOTP
is the mean distance of the matched pairs, metres (motmetrics' own is that of the squared ones).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from rgbw_service.recording.reader import TruthFrame
from rgbw_service.track.output import PersonRecord


def mot_scores(
    frames: Iterable[tuple[TruthFrame, Sequence[PersonRecord]]], *, max_distance: float = 1.0
) -> dict[str, float]:
    """MOTA, IDF1, identity switches and counts over (truth, records) frames."""
    import motmetrics as mm  # type: ignore[import-untyped]  # here: pandas imports slowly

    acc = mm.MOTAccumulator(auto_id=True)
    for tf, recs in frames:
        hyp = np.array([[r.x, r.y] for r in recs], dtype=float).reshape(-1, 2)
        _, first = np.unique(tf.person, return_index=True)
        first = np.sort(first)  # one object per person, in the frame's order (= people_xy)
        dist = mm.distances.norm2squared_matrix(tf.xy[first], hyp, max_d2=max_distance**2)
        acc.update(tf.person[first].tolist(), [r.track for r in recs], dist)
    mh = mm.metrics.create()
    names = ["mota", "motp", "idf1", "num_switches", "num_frames", "num_unique_objects"]
    summary: Any = mh.compute(acc, metrics=names, name="run")
    row = summary.loc["run"]
    out = {k: float(row[k]) for k in names}
    events = acc.mot_events
    d2 = events.loc[events["Type"].isin(["MATCH", "SWITCH"]), "D"].to_numpy(dtype=float)
    out["motp"] = float(np.sqrt(d2).mean()) if len(d2) else float("nan")
    return out
