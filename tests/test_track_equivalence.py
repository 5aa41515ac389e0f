"""The array-backed temporal identity model against the dict-of-states one it replaced.

``ReferenceTemporalIdentity`` is ``TemporalIdentity`` as of commit 4f7b805, verbatim apart from
its name. Both follow the same tracker on crowded scenes with false alarms (births, deaths and
rebirth links), occlusions, devices that go silent or are carried by nobody, and a device
observed twice in one frame; every frame's assignments, posteriors and score matrices must be
identical.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from track_fakes import ANTENNAS, FPS, Walkers, noisy_detections, observation

from rgbw_service.errors import InputError
from rgbw_service.radio.rings import Ring
from rgbw_service.site.model import Site
from rgbw_service.track import Tracker
from rgbw_service.track.identity.base import DeviceAssignment, Observation, WObservation
from rgbw_service.track.identity.temporal import (
    _BIG,
    _LOG2PI,
    TemporalIdentity,
    TemporalParams,
    logsumexp,
)
from rgbw_service.track.tracker import TrackState
from rgbw_service.track.tracklets import Link, Tracklet, TrackletEvents


@pytest.mark.parametrize(
    ("people", "devices", "seed", "params"),
    [
        (6, 9, 0, None),
        (12, 30, 1, None),
        (8, 12, 2, TemporalParams(memory_s=3.0, relink_ms=4000, active_ms=1500)),
    ],
)
def test_array_model_equals_dict_model(
    people: int, devices: int, seed: int, params: TemporalParams | None
) -> None:
    walkers = Walkers(people, seed=seed)
    rng = np.random.default_rng(seed + 50)
    carrier = rng.integers(-1, people, devices)  # -1: carried by nobody in view
    tracker = Tracker()
    new = TemporalIdentity(ANTENNAS, 5.66, params)
    ref = ReferenceTemporalIdentity(ANTENNAS, 5.66, params)
    started = rebirths = assigned = 0
    for k in range(int(40 * FPS)):
        xy = walkers.step()
        t = round(k * 1000 / FPS)
        # person 0 is occluded for a while (death, then rebirth); false alarms come and go
        show = np.ones(people, dtype=bool)
        if 150 <= k < 200:
            show[0] = False
        tracks = tracker.update(t, noisy_detections(xy[show], rng, false_alarms=0.3))
        ev = tracker.events
        started += len(ev.started)
        rebirths += sum(1 for tl in ev.started for ln in tl.links if ln.kind == "rebirth")
        new.on_tracklets(ev)
        ref.on_tracklets(ev)
        obs: list[Observation] = []
        for i in range(devices):
            silent = i % 7 == 3 and 240 <= k < 420
            if silent or rng.random() >= 3.5 / FPS:
                continue
            where = xy[carrier[i]] if carrier[i] >= 0 else rng.uniform(0.0, 8.0, 2)
            obs.append(observation(f"d{i}", where, rng))
        if k % 97 == 5 and obs:
            obs.append(obs[0])  # the same device twice in one frame
        if k % 53 == 7:
            obs.append(Observation("ringless", ()))
        new.observe(t, obs, tracks)
        ref.observe(t, obs, tracks)
        a, b = new.assign(t, tracks), ref.assign(t, tracks)
        assert a == b, k
        assigned += sum(1 for x in a.values() if x.track is not None)
        devs = sorted({*new.active(t), "unknown"})
        assert np.array_equal(new.scores(devs, tracks), ref.scores(devs, tracks))
        if tracks and k % 11 == 0:
            assert new.posterior(devs[0], tracks) == ref.posterior(devs[0], tracks)
    assert started > 30 and rebirths > 0 and assigned > 0


def test_column_compaction_equals_dict_model() -> None:
    """A burst of tracks (40 people, then 4): the columns of the forgotten tracklets are given
    back, and every answer is the same as the dict model's."""
    walkers = Walkers(40, seed=4)
    rng = np.random.default_rng(4)
    tracker = Tracker()
    params = TemporalParams(relink_ms=2000, active_ms=1500)
    new, ref = (
        TemporalIdentity(ANTENNAS, 5.66, params),
        ReferenceTemporalIdentity(ANTENNAS, 5.66, params),
    )
    widest = 0
    for k in range(int(20 * FPS)):
        xy = walkers.step()
        t = round(k * 1000 / FPS)
        show = xy if k < 8 * FPS else xy[:4]
        tracks = tracker.update(t, noisy_detections(show, rng, false_alarms=0.2))
        for m in (new, ref):
            m.on_tracklets(tracker.events)
        obs = [observation(f"d{i}", xy[i], rng) for i in range(10) if rng.random() < 0.3]
        for m in (new, ref):
            m.observe(t, obs, tracks)
        assert new.assign(t, tracks) == ref.assign(t, tracks), k
        devs = sorted(new.active(t))
        assert np.array_equal(new.scores(devs, tracks), ref.scores(devs, tracks))
        widest = max(widest, new._has.shape[1])
    assert widest >= 64 and new._has.shape[1] <= 32


def test_forget_ids_equals_dict_model() -> None:
    walkers = Walkers(4, seed=3)
    rng = np.random.default_rng(3)
    tracker = Tracker()
    new, ref = TemporalIdentity(ANTENNAS, 5.66), ReferenceTemporalIdentity(ANTENNAS, 5.66)
    for k in range(200):
        xy = walkers.step()
        t = round(k * 1000 / FPS)
        tracks = tracker.update(t, noisy_detections(xy, rng, false_alarms=0))
        for m in (new, ref):
            m.on_tracklets(tracker.events)
        obs = [observation(f"d{i}", xy[i], rng) for i in range(4) if rng.random() < 0.3]
        for m in (new, ref):
            m.observe(t, obs, tracks)
        if k % 40 == 39:
            for m in (new, ref):
                m.forget_ids([s.tracklet for s in tracks[:2]])
        assert new.assign(t, tracks) == ref.assign(t, tracks)


def test_hand_made_events_equal_dict_model() -> None:
    """Links to a tracklet started in the same frame, to unknown ones, rebirths first."""
    rng = np.random.default_rng(7)
    new, ref = TemporalIdentity(ANTENNAS, 5.66), ReferenceTemporalIdentity(ANTENNAS, 5.66)
    tracks = [
        TrackState(0, 0, 0, np.array([2.0, 2.0]), np.zeros(2), np.eye(2), True, 1.0, 0.5),
        TrackState(0, 1, 1, np.array([6.0, 5.0]), np.zeros(2), np.eye(2), True, 1.0, 0.5),
    ]
    first = TrackletEvents(started=(Tracklet(0, 0, 0), Tracklet(1, 1, 0)))
    for m in (new, ref):
        m.on_tracklets(first)
    for k in range(1, 30):
        t = 100 * k
        obs = [observation(f"d{i}", tracks[i % 2].xy, rng) for i in range(5)]
        for m in (new, ref):
            m.observe(t, obs, tracks)
    events = TrackletEvents(
        started=(
            Tracklet(2, 0, 3000, (Link(0, "continue"), Link(1, "switch"), Link(77, "switch"))),
            Tracklet(3, 1, 3000, (Link(2, "continue"), Link(0, "switch"))),
            Tracklet(4, 2, 3000, (Link(1, "rebirth"), Link(3, "rebirth"))),
            Tracklet(5, 3, 3000),
        ),
        ended=(0, 1),
    )
    for m in (new, ref):
        m.on_tracklets(events)
    moved = [
        TrackState(3000, j, tl, np.array(xy), np.zeros(2), np.eye(2), True, 1.0, 0.5)
        for j, (tl, xy) in enumerate([(2, [2.0, 2.0]), (3, [6.0, 5.0]), (4, [4.0, 1.0])])
    ]
    devs = [f"d{i}" for i in range(5)]
    assert np.array_equal(new.scores(devs, moved), ref.scores(devs, moved))
    for k in range(31, 40):
        obs = [observation(f"d{i}", moved[i % 3].xy, rng) for i in range(5)]
        for m in (new, ref):
            m.observe(100 * k, obs, moved)
        assert new.assign(100 * k, moved) == ref.assign(100 * k, moved)
    assert np.array_equal(new.scores(devs, moved), ref.scores(devs, moved))


# -- the reference: TemporalIdentity as of commit 4f7b805 ------------------------------------
@dataclass
class ChainState:
    """A device's evidence on one tracklet: ``score`` (nats), and the per-antenna filter of θ:
    ``m`` of shape (n_antennas, 2), ``P`` of shape (n_antennas, 2, 2), last update ``t``."""

    score: float
    m: np.ndarray
    P: np.ndarray
    t: int

    def copy(self, score: float) -> ChainState:
        """A successor's state; the arrays are shared (they are replaced, never written)."""
        return ChainState(score, self.m, self.P, self.t)


class ReferenceTemporalIdentity:
    """TemporalIdentity as of commit 4f7b805: dicts of per-(device, tracklet) states."""

    def __init__(
        self,
        antennas: dict[str, tuple[float, float]],
        half_diagonal: float,
        params: TemporalParams | None = None,
    ) -> None:
        if not antennas or half_diagonal <= 0:
            raise InputError("antennas must not be empty and half_diagonal must be positive")
        self.params = p = params or TemporalParams()
        self._ant = {a: i for i, a in enumerate(sorted(antennas))}
        self._axy = np.array([antennas[a] for a in sorted(antennas)], dtype=float)  # (A, 2)
        self._L = float(np.log(half_diagonal))
        n = len(self._ant)
        self._m0 = np.tile([self._L, p.prior_slope], (n, 1))
        self._P0 = np.tile(np.diag([p.prior_offset_sd**2, p.prior_slope_sd**2]), (n, 1, 1))
        self._S: dict[str, dict[int, ChainState]] = {}  # device → tracklet → state
        self._last: dict[str, int] = {}
        self._first: dict[str, int] = {}
        self._died: dict[int, int] = {}  # tracklet → UNIX ms it died
        self._now = 0

    @classmethod
    def for_site(
        cls, site: Site, params: TemporalParams | None = None
    ) -> ReferenceTemporalIdentity:
        g = site.ground
        half = 0.5 * float(np.hypot(g.x_max - g.x_min, g.y_max - g.y_min))
        return cls({a.id: (a.x, a.y) for a in site.antennas}, half, params)

    def _fresh(self, t: int) -> ChainState:
        return ChainState(0.0, self._m0.copy(), self._P0.copy(), t)

    # -- chains ----------------------------------------------------------------------------------
    def on_tracklets(self, events: TrackletEvents) -> None:
        """Start the states of new tracklets from their predecessors (see *Chains*)."""
        p = self.params
        cost = {"continue": 0.0, "switch": p.switch_penalty, "rebirth": p.rebirth_penalty}
        for dev, chains in self._S.items():
            for tl in events.started:
                best: ChainState | None = None
                if not tl.links or tl.links[0].kind == "rebirth":
                    best = self._fresh(self._last[dev])
                for link in tl.links:
                    prev = chains.get(link.tracklet)
                    if prev is None:
                        prev = self._fresh(self._last[dev])
                    score = prev.score - cost[link.kind]
                    if best is None or score > best.score:
                        best = prev.copy(score)
                chains[tl.id] = best if best is not None else self._fresh(self._last[dev])
        # a tracklet cut at a sensitive moment is needed only by the successors just started;
        # one that died is kept while a newcomer may still continue it (rebirth)
        died = set(events.died)
        cut = [k for k in events.ended if k not in died]
        for k in died:
            self._died[k] = self._now
        horizon = self._now - self.params.relink_ms
        cut += [k for k, t in self._died.items() if t < horizon]
        for k in cut:
            self._died.pop(k, None)
        if cut:
            self.forget_ids(cut)

    def forget_ids(self, ids: Sequence[int]) -> None:
        """Drop every device's state on the tracklets ``ids``."""
        for chains in self._S.values():
            for k in ids:
                chains.pop(k, None)

    # -- evidence -------------------------------------------------------------------------------
    def observe(
        self, t: int, observations: Sequence[WObservation], tracks: Sequence[TrackState]
    ) -> None:
        """Add the evidence of new W observations at frame time ``t`` (UNIX ms)."""
        p = self.params
        self._now = max(self._now, t)
        batch: list[tuple[str, list[Ring]]] = []
        for o in observations:
            self._first.setdefault(o.device, t)
            chains = self._S.setdefault(o.device, {})
            last = self._last.get(o.device, t)
            if t > last:
                # S ← S e^{−Δt/τ}
                f = float(np.exp(-(t - last) / 1000.0 / p.memory_s))
                for c in chains.values():
                    c.score *= f
            self._last[o.device] = t
            rings = [r for r in o.rings if r.antenna in self._ant]
            if rings:
                batch.append((o.device, rings))
        if batch and tracks:
            self._observe_batch(t, batch, tracks)

    def _observe_batch(
        self, t: int, batch: Sequence[tuple[str, Sequence[Ring]]], tracks: Sequence[TrackState]
    ) -> None:
        """The filter step of every (observation, track) pair at once (n obs × J tracks)."""
        p = self.params
        n, J, A = len(batch), len(tracks), len(self._ant)
        y = np.zeros((n, A))
        s2 = np.ones((n, A))
        mask = np.zeros((n, A), dtype=bool)
        for i, (_, rings) in enumerate(batch):
            for r in rings:
                a = self._ant[r.antenna]
                mid = max(0.5 * (r.lo + r.hi), 0.1)
                y[i, a] = np.log(mid)
                s2[i, a] = p.noise_sd**2 + (0.5 * (r.hi - r.lo) / mid) ** 2
                mask[i, a] = True
        states: list[ChainState] = []
        for dev, _ in batch:
            chains = self._S[dev]
            for tr in tracks:
                c = chains.get(tr.tracklet)
                if c is None:
                    c = chains[tr.tracklet] = self._fresh(t)
                states.append(c)
        xy = np.array([tr.xy for tr in tracks])  # (J, 2)
        d = np.maximum(np.linalg.norm(xy[:, None, :] - self._axy[None, :, :], axis=2), 0.3)
        h1 = np.broadcast_to(np.log(d) - self._L, (n, J, A))  # h = (1, log d − L)
        m = np.stack([c.m for c in states]).reshape(n, J, A, 2)
        P = np.stack([c.P for c in states]).reshape(n, J, A, 2, 2)
        dt = np.array([max(t - c.t, 0) / 1000.0 for c in states]).reshape(n, J, 1)
        p00 = P[..., 0, 0] + p.offset_walk * dt
        p01, p11 = P[..., 0, 1], P[..., 1, 1]
        mu = m[..., 0] + h1 * m[..., 1]  # hᵀm
        Ph0, Ph1 = p00 + p01 * h1, p01 + p11 * h1  # P h
        S = Ph0 + h1 * Ph1 + s2[:, None, :]  # hᵀPh + s²
        r = y[:, None, :] - mu
        # log N(y; hᵀm, hᵀPh + s²)
        log_n = -0.5 * (r**2 / S + np.log(S) + _LOG2PI)
        log_out = np.log(p.outlier / 4.0)  # uniform over a log-radius range of width 4
        log_in = np.log1p(-p.outlier) + log_n
        ll_a = np.logaddexp(log_in, log_out)  # (n, J, A)
        # inlier posterior, 0 on the antennas without a ring (no update there)
        w = np.where(mask[:, None, :], np.exp(log_in - ll_a), 0.0)
        # Kalman update weighted by the inlier posterior: m += w K r, P −= w K (P h)ᵀ
        K0, K1 = Ph0 / S, Ph1 / S
        m = m + np.stack([w * r * K0, w * r * K1], axis=-1)
        P = np.stack(
            [
                np.stack([p00 - w * K0 * Ph0, p01 - w * K0 * Ph1], axis=-1),
                np.stack([p01 - w * K1 * Ph0, p11 - w * K1 * Ph1], axis=-1),
            ],
            axis=-2,
        )
        ll = np.where(mask[:, None, :], ll_a, 0.0).sum(axis=2)  # (n, J)
        # ℓ = γ [log p(o | j) − log mean_j' p(o | j')]
        ell = p.evidence_weight * (ll - (logsumexp(ll, axis=1, keepdims=True) - np.log(J)))
        m = m.reshape(n * J, A, 2)
        P = P.reshape(n * J, A, 2, 2)
        ell = ell.reshape(-1)
        for k, c in enumerate(states):
            c.m, c.P, c.t = m[k], P[k], t
            c.score += float(ell[k])

    # -- answers --------------------------------------------------------------------------------
    def first_heard(self, device: str) -> int | None:
        return self._first.get(device)

    def active(self, t: int) -> list[str]:
        """Devices heard within ``active_ms`` of ``t``, sorted."""
        return sorted(d for d, last in self._last.items() if t - last <= self.params.active_ms)

    def scores(self, devices: Sequence[str], tracks: Sequence[TrackState]) -> np.ndarray:
        """S_ij: ndarray of shape (len(devices), len(tracks)), nats (0: no evidence)."""
        M = np.zeros((len(devices), len(tracks)))
        for i, d in enumerate(devices):
            chains = self._S.get(d, {})
            for j, tr in enumerate(tracks):
                c = chains.get(tr.tracklet)
                M[i, j] = 0.0 if c is None else c.score
        return M

    def _posterior(self, M: np.ndarray) -> np.ndarray:
        p0 = self.params.null_prior
        J = max(M.shape[1], 1)
        logits = np.hstack([M + np.log((1 - p0) / J), np.full((M.shape[0], 1), np.log(p0))])
        return np.asarray(np.exp(logits - logsumexp(logits, axis=1, keepdims=True)))

    def posterior(self, device: str, tracks: Sequence[TrackState]) -> dict[int | None, float]:
        """P(j | device) over the tracks' ids and None ("not tracked")."""
        post = self._posterior(self.scores([device], tracks))[0]
        out: dict[int | None, float] = {tr.track: float(post[j]) for j, tr in enumerate(tracks)}
        out[None] = float(post[-1])
        return out

    def assign(self, t: int, tracks: Sequence[TrackState]) -> dict[str, DeviceAssignment]:
        """The joint assignment of the active devices (see *Assignment*)."""
        devices = self.active(t)
        if not devices:
            return {}
        p = self.params
        M = self.scores(devices, tracks)
        D, J = M.shape
        null = np.full((D, D), _BIG)
        np.fill_diagonal(null, -p.min_score)
        cost = np.hstack([-M, -M + p.second_device_penalty, null])
        rows, cols = linear_sum_assignment(cost)
        post = self._posterior(M)
        out: dict[str, DeviceAssignment] = {}
        for i, c in zip(rows, cols, strict=True):
            dev = devices[int(i)]
            if c < 2 * J:
                j = int(c) % J
                out[dev] = DeviceAssignment(tracks[j].track, float(post[i, j]))
            else:
                out[dev] = DeviceAssignment(None, float(post[i, J]))
        return out
