"""Device assignment at anchor points (paper §5.1, Table 3): ``hungarian`` and ``greedy``.

At an anchor point (a frame with W data), device i has the W-only position wᵢ, the centre of
mass of its intersecting rings, and the confirmed tracks j are at tⱼ. The bipartite graph
devices × tracks has edge costs

    dᵢⱼ = ‖wᵢ − tⱼ‖₂

``hungarian`` is the minimum-weight matching (the paper cites Hopcroft–Karp; we use scipy's
``linear_sum_assignment``, which solves the weighted rectangular problem exactly). ``greedy``
repeatedly takes the globally cheapest remaining pair. With more devices than tracks, the
devices left over are unassigned; a device without wᵢ (fewer than two clean rings) is too.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
from scipy.optimize import linear_sum_assignment

from rgbw_service.errors import InputError
from rgbw_service.track.identity.base import (
    DeviceAssignment,
    WObservation,
    track_positions,
    w_position,
)
from rgbw_service.track.tracker import TrackState

AnchorMethod = Literal["hungarian", "greedy"]


def cost_matrix(w: np.ndarray, t: np.ndarray) -> np.ndarray:
    """dᵢⱼ = ‖wᵢ − tⱼ‖₂ for w of shape (m, 2) and t of shape (n, 2): ndarray (m, n)."""
    w = np.asarray(w, dtype=float).reshape(-1, 2)
    t = np.asarray(t, dtype=float).reshape(-1, 2)
    return np.asarray(np.linalg.norm(w[:, None, :] - t[None, :, :], axis=2))


def hungarian_match(cost: np.ndarray) -> list[int | None]:
    """Minimum-weight matching; for each row its column or None (cost of shape (m, n))."""
    m, n = cost.shape
    out: list[int | None] = [None] * m
    if m and n:
        rows, cols = linear_sum_assignment(cost)
        for i, j in zip(rows, cols, strict=True):
            out[int(i)] = int(j)
    return out


def greedy_match(cost: np.ndarray) -> list[int | None]:
    """Greedy matching: take the cheapest remaining pair until rows or columns run out."""
    m, n = cost.shape
    out: list[int | None] = [None] * m
    if not (m and n):
        return out
    order = np.argsort(cost, axis=None, kind="stable")
    used_r: set[int] = set()
    used_c: set[int] = set()
    for flat in order:
        i, j = divmod(int(flat), n)
        if i in used_r or j in used_c:
            continue
        out[i] = j
        used_r.add(i)
        used_c.add(j)
        if len(used_r) == m or len(used_c) == n:
            break
    return out


class AnchorAssigner:
    """Assigns devices to tracks at every anchor point from the W-only positions alone.

    Parameters
    ----------
    method : ``"hungarian"`` (the paper's model) or ``"greedy"`` (its baseline)
    """

    def __init__(self, method: AnchorMethod = "hungarian") -> None:
        if method not in ("hungarian", "greedy"):
            raise InputError(f"method: expected 'hungarian' or 'greedy', got {method!r}")
        self.method: AnchorMethod = method

    def assign(
        self, observations: Sequence[WObservation], tracks: Sequence[TrackState]
    ) -> dict[str, DeviceAssignment]:
        """The assignment of every observed device (device → its track or None)."""
        t = track_positions(tracks)
        placed = [o for o in observations if w_position(o) is not None]
        out = {o.device: DeviceAssignment(None, 0.0) for o in observations}
        if not placed or not tracks:
            return out
        w = np.array([o.position for o in placed], dtype=float)
        cost = cost_matrix(w, t)
        match = hungarian_match(cost) if self.method == "hungarian" else greedy_match(cost)
        for o, j in zip(placed, match, strict=True):
            if j is not None:
                out[o.device] = DeviceAssignment(tracks[j].track, 1.0)
        return out
