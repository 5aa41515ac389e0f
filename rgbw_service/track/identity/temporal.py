r"""Temporal identity association: a per-device posterior over track chains (beyond the paper).

The paper assigns devices at each anchor point from one W-only position. Its corrected radii
are biased in ways a single anchor cannot undo: per phone (transmit power, antenna gain, the
carrier's body) and per antenna (a fitted correction regresses towards the mean radius). Here
every ring observation of a device is scored under every track by how well the *dynamics* of
its radii follow the track's distances to the antennas, evidence is accumulated over each
tracklet's life and carried across tracklets along the segmenter's links, and the devices are
assigned jointly with exclusivity.

Ring response
    Each ring's log mid-radius follows the log of the track's distance to its antenna, with
    θ per (device, antenna) integrated out by a Kalman filter: see :mod:`.ring_filter`, whose
    predictive log-likelihood log p(o | j) is the score of observation o under track j.

Evidence
    Observation o of device i adds to the open tracklet of each confirmed track j

    .. math:: \ell_{ij} = \gamma \left[\log p(o \mid j) - \log \tfrac1J \textstyle\sum_{j'}
              p(o \mid j')\right]

    (relative to "the carrier is one of the tracked people"), so 0 means "no evidence" and
    chains of different ages compare; γ < 1 tempers time-correlated readings.
    Scores decay as S ← S e^{−Δt/τ} so that a device recovers from an old mistake.

Chains
    A new tracklet k inherits, per device, the best predecessor (score and filter state):
    S_{ik} = max_{p → k} (S_{ip} − c_{p→k}) with c = 0 for ``continue``, c_sw for ``switch``
    and c_rb for ``rebirth`` links (the latter competing with a fresh start at 0).

Where the device is now (``position_weight`` β > 0)
    The chain score is what a device *did*; with a real localizer's broken, mixed tracks it
    is short and impure. The device's latest W-only position wᵢ (centre of mass of its rings,
    at most ``position_ms`` old) adds the paper's anchor evidence, on the same relative scale
    (:mod:`.position`):

    .. math:: M_{ij} = S_{ij} + \beta \left[\log \mathcal N(t_j; w_i, \sigma_w^2 I)
              - \log \tfrac1J \textstyle\sum_{j'} \mathcal N(t_{j'}; w_i, \sigma_w^2 I)\right]

Assignment (on M; M = S when β = 0)
    P(j | i) ∝ (1 − π₀)/J · e^{M_ij / T} and P(∅ | i) ∝ π₀ (carrier not tracked), the reported
    confidence; T calibrates it (1 for clean tracks, fitted for a localizer's). With
    ``confidence_calibration`` (w₀, w₁, w₂) an assigned answer reports
    σ(w₀ + w₁ logit P(j | i) + w₂ ln J) instead (Platt scaling on the number of tracks J too,
    fitted for a localizer's answers, docs/tracking.md "Calibrated confidence"). The joint answer
    maximises Σ M_ij over assignments where a track takes at most two devices (the second pays
    c₂: one person may carry two phones) and a device may stay unassigned at a reward of m₀;
    ``linear_sum_assignment`` solves it exactly.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.special import expit, logit

from rgbw_service.errors import InputError
from rgbw_service.radio.rings import Ring
from rgbw_service.site.model import Site
from rgbw_service.track import checks
from rgbw_service.track.identity.base import (
    DeviceAssignment,
    WObservation,
    track_positions,
    w_position,
)
from rgbw_service.track.identity.chain_arrays import ChainArrays
from rgbw_service.track.identity.numeric import logsumexp as logsumexp
from rgbw_service.track.identity.params import TemporalParams as TemporalParams
from rgbw_service.track.identity.position import position_evidence
from rgbw_service.track.identity.ring_filter import _LOG2PI as _LOG2PI
from rgbw_service.track.identity.ring_filter import filter_step, regressor, ring_readings
from rgbw_service.track.tracker import TrackState
from rgbw_service.track.tracklets import Tracklet, TrackletEvents

_BIG = 1e9


class TemporalIdentity(ChainArrays):
    """Accumulates ring evidence per (device, tracklet) and assigns devices to tracks.

    Parameters
    ----------
    antennas : antenna id → (x, y), metres
    half_diagonal : L = log(half_diagonal), metres (the site's half diagonal)
    params : model parameters

    Call, per frame and in this order: :meth:`on_tracklets` with the tracker's events,
    :meth:`observe` with the devices that have a new RSS sample, :meth:`assign`. Frame times
    must not go back; tracks must have distinct ids and finite positions, rings must be of the
    site's antenna ids, and W positions finite (InputError otherwise, before any state changes).

    The chain states live in arrays with one row per device and one column per tracklet
    (:mod:`.chain_arrays`: rows and columns are reused, and the arrays shrink when most of them
    are free). Each step works on whole rows or columns, so its cost grows with devices ×
    tracklets as array operations, not as Python loops.
    """

    def __init__(
        self,
        antennas: dict[str, tuple[float, float]],
        half_diagonal: float,
        params: TemporalParams | None = None,
    ) -> None:
        if not antennas or not all(np.all(np.isfinite(xy)) for xy in antennas.values()):
            raise InputError(
                f"antennas: expected at least one antenna at a finite (x, y), got {antennas}"
            )
        checks.positive("half_diagonal", half_diagonal, unit=" (m)")
        self.params = p = params or TemporalParams()
        self._ant = {a: i for i, a in enumerate(sorted(antennas))}
        self._axy = np.array([antennas[a] for a in sorted(antennas)], dtype=float)  # (A, 2)
        self._L = float(np.log(half_diagonal))
        n = len(self._ant)
        self._m0 = np.tile([self._L, p.prior_slope], (n, 1))
        self._P0 = np.tile(np.diag([p.prior_offset_sd**2, p.prior_slope_sd**2]), (n, 1, 1))
        super().__init__(self._m0, self._P0)
        self._swept = 0  # when forgotten devices were last looked for, UNIX ms
        self._last: dict[str, int] = {}
        self._first: dict[str, int] = {}
        self._died: dict[int, int] = {}  # tracklet → UNIX ms it died
        self._now = 0
        self._pos: dict[str, tuple[int, tuple[float, float]]] = {}  # device → (t, wᵢ)

    @classmethod
    def for_site(cls, site: Site, params: TemporalParams | None = None) -> TemporalIdentity:
        g = site.ground
        half = 0.5 * float(np.hypot(g.x_max - g.x_min, g.y_max - g.y_min))
        return cls({a.id: (a.x, a.y) for a in site.antennas}, half, params)

    # -- devices -------------------------------------------------------------------------------
    def _forget_devices(self, t: int) -> None:
        """Give back the rows of the devices not heard for ``forget_ms`` (every 10 s at most)."""
        if t - self._swept < 10_000:
            return
        self._swept = t
        for dev in [d for d, last in self._last.items() if t - last > self.params.forget_ms]:
            self._release_row(dev)
            del self._last[dev]
            self._first.pop(dev, None)
            self._pos.pop(dev, None)
        self._shrink_rows()

    # -- chains ----------------------------------------------------------------------------------
    def on_tracklets(self, events: TrackletEvents) -> None:
        """Start the states of new tracklets from their predecessors (see *Chains*)."""
        if self._row and events.started:
            self._start(events.started)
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
            self._shrink_cols()

    def _start(self, started: Sequence[Tracklet]) -> None:
        """Every device's state on the new tracklets: the best of each one's candidates.

        Candidates, in order: a fresh start (when there are no links, or a rebirth first),
        then the links; the first best one wins, a later one only when strictly better. All
        tracklets are started at once unless one links to another started in the same frame
        (then one after the other, as that link must see its predecessor's new state).
        """
        ids = {tl.id for tl in started}
        if any(link.tracklet in ids for tl in started for link in tl.links):
            for tl in started:
                self._start_batch([tl])
        else:
            self._start_batch(list(started))

    def _start_batch(self, started: Sequence[Tracklet]) -> None:
        p = self.params
        cost = {"continue": 0.0, "switch": p.switch_penalty, "rebirth": p.rebirth_penalty}
        D, T = self._rows, len(started)
        fresh_first = [not tl.links or tl.links[0].kind == "rebirth" for tl in started]
        C = max(len(tl.links) + f for tl, f in zip(started, fresh_first, strict=True))
        # candidate columns (0: no state, a fresh one) and penalties (+inf: no candidate)
        col_of, inf = self._col.get, float("inf")
        cols_l: list[list[int]] = []
        pen_l: list[list[float]] = []
        for tl, f in zip(started, fresh_first, strict=True):
            pad = C - len(tl.links) - f
            cols_l.append([0] * f + [col_of(ln.tracklet, 0) for ln in tl.links] + [0] * pad)
            pen_l.append([0.0] * f + [cost[ln.kind] for ln in tl.links] + [inf] * pad)
        cols, pen = np.array(cols_l, dtype=np.intp), np.array(pen_l)  # (T, C)
        # S_ik = max_{p → k} (S_ip − c_{p→k}); no state on p: a fresh one (S is 0 there).
        # S is stored column-major: a tracklet's scores are one contiguous row of S.T.
        cand = self._score.T[cols][..., :D] - pen[..., None]  # (T, C, D)
        best = np.argmax(cand, axis=1)  # (T, D)
        score = np.take_along_axis(cand, best[:, None, :], axis=1)[:, 0, :]
        src = cols[np.arange(T)[:, None], best]  # (T, D)
        # no state on the winner: a fresh one, copied from column 0 (the prior, m₀ and P₀)
        src = np.where(self._has[np.arange(D)[None, :], src], src, 0).T  # (D, T)
        new = np.array([self._tracklet_col(tl.id) for tl in started], dtype=np.intp)
        R, N = np.arange(D)[:, None], new[None, :]
        self._score[:D, new] = score.T
        self._m[R, N], self._P[R, N] = self._m[R, src], self._P[R, src]
        self._t[R, N] = np.where(src > 0, self._t[R, src], self._last_t[:D, None])
        self._has[:D, new] = True

    # -- evidence -------------------------------------------------------------------------------
    def observe(
        self, t: int, observations: Sequence[WObservation], tracks: Sequence[TrackState]
    ) -> None:
        """Add the evidence of new W observations at frame time ``t`` (UNIX ms, not before
        the previous call's)."""
        p = self.params
        t = checks.integer("t", t, minimum=0, unit=" (the frame time in UNIX ms)")
        if t < self._now:
            raise InputError(
                f"t={t} is before the previous observation's t={self._now} (time order)"
            )
        xy = track_positions(tracks)
        positions = [w_position(o) for o in observations]
        for o in observations:
            unknown = sorted({r.antenna for r in o.rings} - self._ant.keys())
            if unknown:
                raise InputError(
                    f"device {o.device}: rings of antennas {unknown}, expected antennas of "
                    f"the site ({', '.join(self._ant)})"
                )
        self._now = t
        self._forget_devices(self._now)
        batch: list[tuple[int, list[Ring]]] = []
        for o, pos in zip(observations, positions, strict=True):
            self._first.setdefault(o.device, t)
            row = self._device_row(o.device)
            last = self._last.get(o.device, t)
            if t > last:
                # S ← S e^{−Δt/τ}
                self._score[row] *= float(np.exp(-(t - last) / 1000.0 / p.memory_s))
            self._last[o.device] = t
            if pos is not None:
                self._pos[o.device] = (t, pos)
            self._last_t[row] = t
            if o.rings:
                batch.append((row, list(o.rings)))
        if batch and tracks:
            self._observe_batch(t, batch, tracks, xy)

    def _observe_batch(
        self,
        t: int,
        batch: Sequence[tuple[int, Sequence[Ring]]],
        tracks: Sequence[TrackState],
        xy: np.ndarray,
    ) -> None:
        """The filter step of every (observation, track) pair at once (n obs × J tracks at
        ``xy``, shape (J, 2))."""
        p = self.params
        n, J = len(batch), len(tracks)
        y, s2, mask = ring_readings([rings for _, rings in batch], self._ant, p.noise_sd)
        cols = np.array([self._tracklet_col(tr.tracklet) for tr in tracks], dtype=np.intp)
        R = np.array([row for row, _ in batch], dtype=np.intp)[:, None]  # (n, 1)
        C = cols[None, :]  # (1, J)
        new = ~self._has[R, C]
        if new.any():  # a fresh state for each pair without one
            fr, fc = np.broadcast_to(R, new.shape)[new], np.broadcast_to(C, new.shape)[new]
            self._score[fr, fc], self._m[fr, fc], self._P[fr, fc] = 0.0, self._m0, self._P0
            self._t[fr, fc], self._has[fr, fc] = t, True
        h1 = regressor(xy, self._axy, self._L, n)  # h = (1, log d − L), (n, J, A)
        dt = (np.maximum(t - self._t[R, C], 0) / 1000.0)[..., None]  # (n, J, 1)
        # the θ filter of every (observation, track, antenna) and log p(o | j), (n, J)
        m, P, ll = filter_step(p, self._m[R, C], self._P[R, C], dt, h1, y, s2, mask)
        # ℓ = γ [log p(o | j) − log mean_j' p(o | j')]
        ell = p.evidence_weight * (ll - (logsumexp(ll, axis=1, keepdims=True) - np.log(J)))
        Rb, Cb = np.broadcast_to(R, (n, J)), np.broadcast_to(C, (n, J))
        # a device observed twice: the later filter step wins, both add their evidence
        self._m[Rb, Cb], self._P[Rb, Cb], self._t[Rb, Cb] = m, P, t
        np.add.at(self._score, (Rb, Cb), ell)

    # -- answers --------------------------------------------------------------------------------
    def first_heard(self, device: str) -> int | None:
        return self._first.get(device)

    def active(self, t: int) -> list[str]:
        """Devices heard within ``active_ms`` of ``t``, sorted."""
        return sorted(d for d, last in self._last.items() if t - last <= self.params.active_ms)

    def scores(self, devices: Sequence[str], tracks: Sequence[TrackState]) -> np.ndarray:
        """S_ij: ndarray of shape (len(devices), len(tracks)), nats (0: no evidence)."""
        rows = np.array([self._row.get(d, -1) for d in devices], dtype=np.intp)
        cols = np.array([self._col.get(tr.tracklet, -1) for tr in tracks], dtype=np.intp)
        R, C = np.maximum(rows, 0)[:, None], np.maximum(cols, 0)[None, :]
        ok = (rows >= 0)[:, None] & (cols >= 0)[None, :]
        ok = ok & self._has[R, C] if ok.size else ok
        return np.where(ok, self._score[R, C], 0.0).reshape(len(devices), len(tracks))

    def _posterior(self, M: np.ndarray) -> np.ndarray:
        """P(j | i) ∝ (1 − π₀)/J · e^{M_ij / T}, P(∅ | i) ∝ π₀; (D, J + 1)."""
        p0 = self.params.null_prior
        J = max(M.shape[1], 1)
        M = M / self.params.confidence_temperature
        logits = np.hstack([M + np.log((1 - p0) / J), np.full((M.shape[0], 1), np.log(p0))])
        return np.asarray(np.exp(logits - logsumexp(logits, axis=1, keepdims=True)))

    def _calibrated(self, p: float, J: int) -> float:
        """An assigned answer's confidence: P(j | i), or σ(w₀ + w₁ logit P + w₂ ln J) with
        ``confidence_calibration``."""
        cal = self.params.confidence_calibration
        if cal is None:
            return float(p)
        q = min(max(float(p), 1e-9), 1.0 - 1e-9)
        return float(expit(cal[0] + cal[1] * logit(q) + cal[2] * np.log(max(J, 1))))

    def posterior(self, device: str, tracks: Sequence[TrackState]) -> dict[int | None, float]:
        """P(j | device) over the tracks' ids and None ("not tracked")."""
        track_positions(tracks)
        M = self.scores([device], tracks) + self._position_evidence(self._now, [device], tracks)
        post = self._posterior(M)[0]
        out: dict[int | None, float] = {tr.track: float(post[j]) for j, tr in enumerate(tracks)}
        out[None] = float(post[-1])
        return out

    def _position_evidence(
        self, t: int, devices: Sequence[str], tracks: Sequence[TrackState]
    ) -> np.ndarray | float:
        """The β term of M (:func:`.position.position_evidence`), (D, J); 0 when β = 0."""
        return position_evidence(self.params, self._pos, t, devices, tracks)

    def assign(self, t: int, tracks: Sequence[TrackState]) -> dict[str, DeviceAssignment]:
        """The joint assignment of the active devices (see *Assignment*)."""
        track_positions(tracks)
        devices = self.active(t)
        if not devices:
            return {}
        p = self.params
        M = self.scores(devices, tracks) + self._position_evidence(t, devices, tracks)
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
                out[dev] = DeviceAssignment(tracks[j].track, self._calibrated(post[i, j], J))
            else:
                out[dev] = DeviceAssignment(None, float(post[i, J]))
        return out
