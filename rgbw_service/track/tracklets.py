"""Tracklet segmentation at "sensitive" moments (paper §5).

A *tracklet* is a stretch of one track during which its detections were never ambiguous. Two
confirmed tracks are *in conflict* at a frame when one detection lies inside both their gates,
or one track's gate holds two or more detections (the paper's "≥ 2 candidate targets"); the
conflict graph's connected components are the frame's ambiguity groups. A track's tracklet
ends, and a new one starts, whenever its group changes (an ambiguity begins, changes or ends).
Track births and deaths start and end tracklets too.

Each new tracklet carries *links* to the tracklets it may continue:

- ``continue``: the same track's previous tracklet (the tracker's own choice);
- ``switch``: the previous tracklets of the other tracks in its old or new group (the tracker
  may have swapped identities inside the ambiguity);
- ``rebirth``: for a newly confirmed track, tracklets whose track died in the last
  ``relink_ms`` (a person leaving and re-entering, lost in an occlusion, or a track broken by
  the localizer's misses) and that the newcomer can have reached: with Δt the time since the
  dead tracklet's last detection at p and x the newcomer's position,

      ‖x − p‖ ≤ rebirth_margin + rebirth_speed · Δt.

Tracks are then chains of tracklets; the identity model (:mod:`.identity.temporal`) chooses, per
device, the best chain through these links.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components

from rgbw_service.errors import InputError
from rgbw_service.track.base import Association, Track

LinkKind = Literal["continue", "switch", "rebirth"]


@dataclass(frozen=True)
class Link:
    """A possible predecessor ``tracklet`` of a new tracklet and the kind of the step."""

    tracklet: int
    kind: LinkKind


@dataclass
class Tracklet:
    """A high-confidence piece of one track.

    Attributes
    ----------
    id : unique id, increasing
    track : the track it belongs to
    start, end : UNIX ms of its first and last frame (``end`` is None while it is open)
    links : possible predecessors
    last_xy, last_t : position (metres) and UNIX ms of the track's last detection in it
    """

    id: int
    track: int
    start: int
    links: tuple[Link, ...] = ()
    end: int | None = None
    last_xy: tuple[float, float] | None = None
    last_t: int | None = None


@dataclass(frozen=True)
class TrackletEvents:
    """What changed at one frame: tracklets ``started``, the ids of those ``ended`` (cut or
    died) and of those that ``died`` (their track ended)."""

    started: tuple[Tracklet, ...] = ()
    ended: tuple[int, ...] = ()
    died: tuple[int, ...] = ()


UNION_FIND_UP_TO = 64
"""Up to this many tracks the groups come from a union-find in Python (≈ 30 µs at 12 tracks);
above it from scipy's ``connected_components`` on the graph of tracks and detections (≈ 0.25
ms; 3 ms at 300 tracks in one group, where the union-find took 10–12 ms, growing with the
square of a dense crowd)."""


def _components(g: np.ndarray) -> list[int]:
    """A component label per row of ``g`` (n_tracks, n_detections): rows that share a column,
    directly or through others, get the same label."""
    n = g.shape[0]
    if n > UNION_FIND_UP_TO:
        # the bipartite graph tracks + detections with an edge per gated pair: O(nnz)
        rows, cols = np.nonzero(g)
        m = g.shape[1]
        a = sparse.coo_matrix((np.ones(rows.size, dtype=np.int8), (rows, n + cols)), (n + m, n + m))
        _, lab = connected_components(a, directed=False)
        return [int(v) for v in lab[:n]]
    labels = list(range(n))

    def root(i: int) -> int:
        while labels[i] != i:
            labels[i] = labels[labels[i]]
            i = labels[i]
        return i

    for col in np.nonzero(g.sum(axis=0) >= 2)[0]:
        rows = np.nonzero(g[:, col])[0]
        r0 = root(int(rows[0]))
        for r in rows[1:]:
            labels[root(int(r))] = r0
    return [root(i) for i in range(n)]


def conflict_groups(track_ids: list[int], gated: np.ndarray) -> dict[int, frozenset[int]]:
    """Ambiguity group of every track (a singleton for an unambiguous track).

    Parameters
    ----------
    track_ids : the ids of the gated matrix's rows
    gated : bool ndarray of shape (n_tracks, n_detections)
    """
    n = len(track_ids)
    if gated.shape[0] != n:
        raise InputError(f"gated: expected {n} rows, got {gated.shape[0]}")
    if n == 0:
        return {}
    g = np.asarray(gated, dtype=bool)
    labels = _components(g)
    crowded = g.sum(axis=1) >= 2
    members: dict[int, list[int]] = {}
    for i, lab in enumerate(labels):
        members.setdefault(lab, []).append(track_ids[i])
    shared = {lab: frozenset(m) for lab, m in members.items()}  # one set per group, not per track
    groups: dict[int, frozenset[int]] = {}
    for i, lab in enumerate(labels):
        if len(members[lab]) == 1 and crowded[i]:
            # ≥ 2 candidates but no other track: still a sensitive moment (a newcomer may be
            # the one the track follows), marked by a group of itself and a sentinel
            groups[track_ids[i]] = frozenset((track_ids[i], -1))
        else:
            groups[track_ids[i]] = shared[lab]
    return groups


@dataclass
class TrackletSegmenter:
    """Cuts confirmed tracks into tracklets and links them.

    Parameters
    ----------
    relink_ms : a newly confirmed track may continue a tracklet that ended this recently, ms
    rebirth_speed, rebirth_margin : the reach of a rebirth link (m/s and m, see above;
        ``rebirth_speed=inf`` links every recently dead tracklet)
    """

    relink_ms: int = 30_000
    rebirth_speed: float = 2.0
    rebirth_margin: float = 1.0
    _next: int = 0
    _open: dict[int, Tracklet] = field(default_factory=dict)  # track id → open tracklet
    _group: dict[int, frozenset[int]] = field(default_factory=dict)
    _ended: list[Tracklet] = field(default_factory=list)

    def _new(self, track: int, t: int, links: Iterable[Link]) -> Tracklet:
        tl = Tracklet(id=self._next, track=track, start=t, links=tuple(links))
        self._next += 1
        self._open[track] = tl
        return tl

    def _reachable(self, e: Tracklet, xy: np.ndarray, t: int) -> bool:
        """Whether a track confirmed at ``xy`` at ``t`` may continue the dead tracklet e."""
        if e.last_xy is None or e.last_t is None or not np.isfinite(self.rebirth_speed):
            return True
        reach = self.rebirth_margin + self.rebirth_speed * max(t - e.last_t, 0) / 1000.0
        return bool(np.hypot(xy[0] - e.last_xy[0], xy[1] - e.last_xy[1]) <= reach)

    def relinkable(self) -> set[int]:
        """Ids of the ended tracklets a new track may still continue."""
        return {e.id for e in self._ended}

    def current(self, track: int) -> int | None:
        """Id of the open tracklet of ``track`` (None for a tentative or unknown track)."""
        tl = self._open.get(track)
        return None if tl is None else tl.id

    def step(
        self, t: int, tracks: list[Track], association: Association, deleted: Iterable[int]
    ) -> TrackletEvents:
        """Update the tracklets after the tracker's frame at ``t``.

        Parameters
        ----------
        tracks : the tracks the association was computed for (same order as its rows)
        association : that frame's association
        deleted : ids of the tracks the deleter ended at this frame
        """
        ended: list[int] = []
        died: list[int] = []
        for i, _ in association.pairs:  # the open tracklets' last detected positions
            tl = self._open.get(tracks[i].id)
            if tl is not None:
                xy = tracks[i].state.mean
                tl.last_xy, tl.last_t = (float(xy[0]), float(xy[1])), t
        for tid in deleted:
            tl = self._open.pop(tid, None)
            self._group.pop(tid, None)
            if tl is not None:
                tl.end = t
                self._ended.append(tl)
                ended.append(tl.id)
                died.append(tl.id)
        self._ended = [e for e in self._ended if e.end is not None and t - e.end <= self.relink_ms]
        dead = set(deleted)
        rows = [i for i, tr in enumerate(tracks) if tr.confirmed and tr.id not in dead]
        ids = [tracks[i].id for i in rows]
        gated = np.asarray(association.gated, dtype=bool)[rows]
        groups = conflict_groups(ids, gated)
        previous = {tid: tl.id for tid, tl in self._open.items()}
        # Links are immutable: one object per (tracklet, kind) and frame, shared by all the
        # new tracklets that name it (a crowd re-segments ~100 tracks × ~100 links at once;
        # allocating each would cost time and, worse, trigger garbage-collector passes)
        switch = {tid: Link(k, "switch") for tid, k in previous.items()}
        rebirth: dict[int, Link] = {}
        started: list[Tracklet] = []
        by_id = {tracks[i].id: tracks[i] for i in rows}
        for tid in ids:
            new_group = groups[tid]
            if tid not in self._open:  # newly confirmed
                xy = by_id[tid].state.mean[:2]
                links = []
                for e in self._ended:
                    if self._reachable(e, xy, t):
                        if e.id not in rebirth:
                            rebirth[e.id] = Link(e.id, "rebirth")
                        links.append(rebirth[e.id])
                started.append(self._new(tid, t, links))
                self._group[tid] = new_group
                continue
            old_group = self._group.get(tid, frozenset((tid,)))
            if new_group == old_group:
                continue
            others = (old_group | new_group) - {tid, -1}
            links = [Link(previous[tid], "continue")]
            links += [switch[o] for o in sorted(others) if o in switch]
            old = self._open[tid]
            old.end = t
            ended.append(old.id)
            new = self._new(tid, t, links)
            new.last_xy, new.last_t = old.last_xy, old.last_t
            started.append(new)
            self._group[tid] = new_group
        return TrackletEvents(started=tuple(started), ended=tuple(ended), died=tuple(died))
