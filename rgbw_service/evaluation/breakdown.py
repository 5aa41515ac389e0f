"""Where a localizer fails: its recall and error by distance from the camera and by occlusion.

``rgbw eval RECORDING --method NAME --breakdown`` adds two tables to the scores, for a venue
operator placing a camera or a researcher looking for what to fix. Both reuse the per-frame
matching of :mod:`.localization` (same threshold), and both need only the site and the truth,
so they work on a real recording too.

By range (1 m bins of the person's ground distance ρ to the camera centre's ground point c)
    recall, and for the matched pairs the error e = z − x of detection z against truth x split
    into its *radial* part e·u (along the camera's line of sight u = (x − c)/‖x − c‖; positive:
    placed too far) and its *lateral* part e·u⊥: mean and sd of each. A single camera sees
    depth only through where the feet (or the head) fall in the image, so the radial error is
    the larger one, and grows with ρ.

By visibility (the share of the person's model rectangle, :func:`site.camera.person_rects`,
    that the rectangles of the people nearer to the camera leave uncovered)
    recall per bin: how much of the loss occlusion explains. The rectangle model, not the real
    silhouettes, so "fully visible" is approximate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rgbw_service.evaluation.localization import PAPER_THRESHOLD_M, as_points, match_frame
from rgbw_service.site.camera import camera_center, person_rects
from rgbw_service.site.model import Site

VISIBILITY_EDGES = (0.0, 0.25, 0.5, 0.75, 1.0)
"""Bins of the visible share: [0, .25), [.25, .5), [.5, .75), [.75, 1) and "fully visible"."""


def visible_shares(rects: np.ndarray, visible: np.ndarray, rho: np.ndarray) -> np.ndarray:
    """Per person, the share of its rectangle not covered by nearer people's rectangles.

    Parameters
    ----------
    rects : ndarray (n, 4) int, ``u0, v0, u1, v1`` (``person_rects``)
    visible : ndarray (n,) bool, whether the rectangle is in the image
    rho : ndarray (n,), ground distance to the camera (smaller is nearer)

    Returns ndarray (n,) in [0, 1]; 0 where not visible.
    """
    out = np.zeros(len(rects))
    for i in np.flatnonzero(visible):
        u0, v0, u1, v1 = (int(v) for v in rects[i])
        free = np.ones((v1 - v0, u1 - u0), dtype=bool)
        for j in np.flatnonzero(visible & (rho < rho[i])):
            a0, b0, a1, b1 = (int(v) for v in rects[j])
            free[max(b0 - v0, 0) : max(b1 - v0, 0), max(a0 - u0, 0) : max(a1 - u0, 0)] = False
        out[i] = float(free.mean()) if free.size else 0.0
    return out


def _visibility_bin(share: float) -> int:
    """0–3 for [0, .25), [.25, .5), [.5, .75), [.75, 1); 4 for fully visible."""
    if share >= 1.0:
        return 4
    return min(int(np.searchsorted(VISIBILITY_EDGES, share, side="right")) - 1, 3)


@dataclass
class _Bin:
    people: int = 0
    hits: int = 0
    radial: list[float] = field(default_factory=list)
    lateral: list[float] = field(default_factory=list)


class Breakdown:
    """Accumulates frames: ``add(detections, people)`` per frame, then :meth:`as_dict`.

    Parameters
    ----------
    site : the site (its first camera and person model)
    threshold : true-positive distance, m (the scores' own)
    """

    def __init__(self, site: Site, *, threshold: float = PAPER_THRESHOLD_M) -> None:
        cam = site.camera()
        self._camera = cam
        self._person = site.person
        self._c = camera_center(cam.matrix)[:2]
        self.threshold = float(threshold)
        self._range: dict[int, _Bin] = {}
        self._vis: dict[int, _Bin] = {}

    def add(self, detections: np.ndarray, people: np.ndarray) -> None:
        """One frame: detections (k, 2) and the people in view (n, 2), metres (InputError
        naming the argument for another shape or a non-finite coordinate)."""
        people = as_points(people, "people")
        det = as_points(detections, "detections")
        if len(people) == 0:
            return
        m = match_frame(det, people, self.threshold)
        hit = np.zeros(len(people), dtype=bool)
        err = np.zeros((len(people), 2))
        if len(m.pairs):
            hit[m.pairs[:, 1]] = True
            err[m.pairs[:, 1]] = det[m.pairs[:, 0]] - people[m.pairs[:, 1]]
        d = people - self._c
        rho = np.linalg.norm(d, axis=1)
        u = d / np.maximum(rho, 1e-9)[:, None]
        radial = np.einsum("ij,ij->i", err, u)
        lateral = err[:, 1] * u[:, 0] - err[:, 0] * u[:, 1]  # e · u⊥, u⊥ = (−u_y, u_x)
        rects, vis = person_rects(self._camera, self._person, people)
        share = visible_shares(rects, vis, rho)
        for i in range(len(people)):
            k = int(rho[i])  # the 1 m bin [k, k + 1)
            v = _visibility_bin(float(share[i]))
            for b in (self._range.setdefault(k, _Bin()), self._vis.setdefault(v, _Bin())):
                b.people += 1
                b.hits += int(hit[i])
            if hit[i]:
                self._range[k].radial.append(float(radial[i]))
                self._range[k].lateral.append(float(lateral[i]))

    def as_dict(self) -> dict[str, list[dict[str, Any]]]:
        """``{"by_range": [...], "by_visibility": [...]}`` over the non-empty bins."""
        nan = float("nan")

        def stats(v: list[float]) -> tuple[float, float]:
            return (float(np.mean(v)), float(np.std(v))) if v else (nan, nan)

        by_range = []
        for k in sorted(self._range):
            b = self._range[k]
            rb, rs = stats(b.radial)
            lb, ls = stats(b.lateral)
            row: dict[str, Any] = {"from_m": float(k), "to_m": float(k + 1), "people": b.people}
            row.update(recall=b.hits / b.people, radial_mean_m=rb, radial_sd_m=rs)
            row.update(lateral_mean_m=lb, lateral_sd_m=ls)
            by_range.append(row)
        by_vis = []
        for v in sorted(self._vis):
            b = self._vis[v]
            lo = VISIBILITY_EDGES[v] if v < 4 else 1.0
            hi = VISIBILITY_EDGES[v + 1] if v < 4 else 1.0
            recall = b.hits / b.people if b.people else math.nan
            by_vis.append({"visible_from": lo, "visible_to": hi, "people": b.people})
            by_vis[-1]["recall"] = recall
        return {"by_range": by_range, "by_visibility": by_vis}
