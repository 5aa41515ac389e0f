r"""Temporal identity association: a per-device posterior over track chains (beyond the paper).

The paper assigns devices at each anchor point from one W-only position. Its corrected radii
are biased in ways a single anchor cannot undo: per phone (transmit power, antenna gain, the
carrier's body) and per antenna (a fitted correction regresses towards the mean radius). Here
every ring observation of a device is scored under every track by how well the *dynamics* of
its radii follow the track's distances to the antennas, evidence is accumulated over each
tracklet's life and carried across tracklets along the segmenter's links, and the devices are
assigned jointly with exclusivity.

Ring response (per device, chain and antenna a)
    With r̂ the ring's mid-radius (B_l + B_h)/2 and d the track's ground distance to the
    antenna,

    .. math:: \log \hat r_t = \theta_0 + \theta_1 (\log d_t - L) + e_t, \qquad
              e_t \sim \mathcal N(0, \sigma_0^2 + (h_t / \hat r_t)^2)

    where h = (B_h − B_l)/2 is the ring's half-width (its error bound, Eq. 5) and L the log of
    the site's half diagonal. θ = (θ₀, θ₁) is unknown per (device, antenna): a Gaussian prior
    N(μ_θ, Σ_θ), a random walk of θ₀ with variance q per second (slow shadowing), updated by a
    Kalman filter along the chain. The score is the filter's predictive log-likelihood, i.e.
    the marginal likelihood of the radii given the trajectory with θ integrated out:

    .. math:: \log p(\hat r_t \mid \text{past}, d_t) = \sum_a \log\left[(1-\varepsilon)
              \mathcal N(\log\hat r_{t,a}; h_{t,a}^\top m_a, h_{t,a}^\top P_a h_{t,a} + s^2)
              + \varepsilon / W\right]

    with an outlier floor ε / W (W = width of the log-radius range) for readings the noise
    classifier let pass; the filter update is weighted by the inlier posterior.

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
    at most ``position_ms`` old) adds the paper's anchor evidence, on the same relative scale:

    .. math:: M_{ij} = S_{ij} + \beta \left[\log \mathcal N(t_j; w_i, \sigma_w^2 I)
              - \log \tfrac1J \textstyle\sum_{j'} \mathcal N(t_{j'}; w_i, \sigma_w^2 I)\right]

Assignment (on M; M = S when β = 0)
    P(j | i) ∝ (1 − π₀)/J · e^{M_ij / T} and P(∅ | i) ∝ π₀ (carrier not tracked), the reported
    confidence; T calibrates it (1 for clean tracks, fitted for a localizer's). The joint answer
    maximises Σ M_ij over assignments where a track takes at most two devices (the second pays
    c₂: one person may carry two phones) and a device may stay unassigned at a reward of m₀;
    ``linear_sum_assignment`` solves it exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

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
from rgbw_service.track.tracker import TrackState
from rgbw_service.track.tracklets import Tracklet, TrackletEvents

_BIG = 1e9
_LOG2PI = float(np.log(2.0 * np.pi))


def logsumexp(a: np.ndarray, axis: int | None = None, keepdims: bool = False) -> np.ndarray:
    """log Σ exp(a) along ``axis``, stable (scipy's version costs ~0.1 ms a call)."""
    a = np.asarray(a, dtype=float)
    m = np.max(a, axis=axis, keepdims=True)
    out: np.ndarray = np.log(np.sum(np.exp(a - m), axis=axis, keepdims=True)) + m
    if keepdims:
        return out
    return np.squeeze(out, axis=axis) if axis is not None else out.reshape(())


@dataclass(frozen=True)
class TemporalParams:
    """Parameters of the temporal model (defaults chosen on the tuning seeds only, see
    ``docs/tracking.md``).

    Attributes
    ----------
    prior_offset_sd : sd of θ₀ around L (log radius at the half diagonal)
    prior_slope, prior_slope_sd : mean and sd of θ₁ (1 for an unbiased radius)
    offset_walk : q, variance growth of θ₀ per second
    noise_sd : σ₀, log-radius noise beyond the ring's own half-width
    outlier : ε, share of outlying readings
    evidence_weight : γ
    memory_s : τ, s
    switch_penalty, rebirth_penalty, second_device_penalty : c_sw, c_rb, c₂ in nats
    min_score : m₀, nats
    null_prior : π₀
    active_ms : a device not heard for this long is dropped from the assignment, ms
    relink_ms : evidence on a tracklet that died is kept this long (for rebirth links), ms
    position_weight, position_sd, position_ms : β, σ_w (m) and the oldest usable wᵢ (ms)
    confidence_temperature : T, the reported confidence is the posterior of M / T (T > 1
        flattens it; the assignment itself uses M): a calibration of the confidence
    forget_ms : a device not heard for this long is forgotten (its row is reused), ms: its
        scores have decayed by e^(−forget_ms/τ) by then; bounds the state when phones change
        their addresses
    """

    prior_offset_sd: float = 0.25
    prior_slope: float = 0.75
    prior_slope_sd: float = 0.35
    offset_walk: float = 0.002
    noise_sd: float = 0.25
    outlier: float = 0.05
    evidence_weight: float = 0.5
    memory_s: float = 20.0
    switch_penalty: float = 2.0
    rebirth_penalty: float = 1.0
    second_device_penalty: float = 3.0
    min_score: float = 0.0
    null_prior: float = 0.1
    active_ms: int = 5000
    relink_ms: int = 30_000
    position_weight: float = 0.0
    position_sd: float = 1.0
    position_ms: int = 1500
    confidence_temperature: float = 1.0
    forget_ms: int = 600_000

    def __post_init__(self) -> None:
        """Refuse impossible values (InputError naming the field); NaN never passes. τ and
        the link penalties may be +inf (no decay; a link never taken)."""
        for name in ("prior_offset_sd", "prior_slope_sd", "noise_sd", "evidence_weight"):
            checks.positive(name, getattr(self, name))
        for name in ("position_sd", "confidence_temperature"):
            checks.positive(name, getattr(self, name))
        checks.positive("memory_s", self.memory_s, finite=False, unit=" (s)")
        for name in ("offset_walk", "second_device_penalty", "position_weight"):
            checks.non_negative(name, getattr(self, name))
        for name in ("switch_penalty", "rebirth_penalty"):
            checks.non_negative(name, getattr(self, name), finite=False, unit=" (nats)")
        checks.finite("prior_slope", self.prior_slope)
        checks.finite("min_score", self.min_score, unit=" (nats)")
        for name in ("outlier", "null_prior"):
            value = getattr(self, name)
            if not (checks.is_real(value) and 0 < value < 1):  # NaN fails
                raise InputError(f"{name}: expected a value in (0, 1), got {value}")
        for name in ("active_ms", "relink_ms", "position_ms", "forget_ms"):
            checks.integer(name, getattr(self, name), minimum=0, unit=" (ms)")
        if self.forget_ms < self.active_ms:
            raise InputError(
                f"forget_ms: expected ≥ active_ms ({self.active_ms}), got {self.forget_ms}"
            )


class TemporalIdentity:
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
    (a column is reused once its tracklet is forgotten): the score S (D, K), the filter's
    mean m (D, K, A, 2) and covariance P (D, K, A, 2, 2), the last update time (D, K) and
    whether the state exists (D, K). S is 0 where there is no state; column 0 never holds
    one and keeps the prior (m₀, P₀) that fresh states are copied from. Each step works on
    whole rows or columns, so its cost grows with devices × tracklets as array operations,
    not as Python loops.
    """

    _score: np.ndarray
    _m: np.ndarray
    _P: np.ndarray
    _t: np.ndarray
    _has: np.ndarray
    _last_t: np.ndarray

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
        self._row: dict[str, int] = {}  # device → row
        self._rows = 0  # rows ever used (the forgotten ones are in _free_rows)
        self._free_rows: list[int] = []
        self._swept = 0  # when forgotten devices were last looked for, UNIX ms
        self._col: dict[int, int] = {}  # tracklet → column
        self._free: list[int] = []  # columns of forgotten tracklets
        self._alloc(8, 16)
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

    # -- state arrays ----------------------------------------------------------------------------
    def _alloc(self, rows: int, cols: int) -> None:
        """(Re)allocate the state arrays for ``rows`` devices × ``cols`` tracklets, keeping
        what they hold."""
        A = len(self._ant)
        old: np.ndarray | None = getattr(self, "_has", None)
        score = np.zeros((rows, cols), order="F")  # see _start_batch
        m = np.zeros((rows, cols, A, 2))
        P = np.zeros((rows, cols, A, 2, 2))
        t = np.zeros((rows, cols), dtype=np.int64)
        has = np.zeros((rows, cols), dtype=bool)
        last = np.zeros(rows, dtype=np.int64)
        if old is not None:
            r, c = old.shape
            score[:r, :c], m[:r, :c], P[:r, :c] = self._score, self._m, self._P
            t[:r, :c], has[:r, :c], last[:r] = self._t, self._has, self._last_t
        m[:, 0], P[:, 0] = self._m0, self._P0  # column 0: no state, the prior of a fresh one
        self._score, self._m, self._P, self._t, self._has = score, m, P, t, has
        self._last_t = last  # row → last time heard (the ``t`` of a fresh chain)

    def _device_row(self, device: str) -> int:
        row = self._row.get(device)
        if row is None:
            if self._free_rows:
                row = self._free_rows.pop()
            else:
                row, self._rows = self._rows, self._rows + 1
                if row >= self._has.shape[0]:
                    self._alloc(2 * self._has.shape[0], self._has.shape[1])
            self._row[device] = row
            self._has[row], self._score[row] = False, 0.0  # states a sweep may have left
        return row

    def _forget_devices(self, t: int) -> None:
        """Give back the rows of the devices not heard for ``forget_ms`` (every 10 s at most)."""
        if t - self._swept < 10_000:
            return
        self._swept = t
        for dev in [d for d, last in self._last.items() if t - last > self.params.forget_ms]:
            row = self._row.pop(dev, None)
            if row is not None:
                self._has[row], self._score[row] = False, 0.0
                self._free_rows.append(row)
            del self._last[dev]
            self._first.pop(dev, None)
            self._pos.pop(dev, None)

    def _tracklet_col(self, tracklet: int) -> int:
        col = self._col.get(tracklet)
        if col is None:
            if self._free:
                col = self._free.pop()
            else:
                col = len(self._col) + 1  # column 0 stays empty (no state, score 0)
                if col >= self._has.shape[1]:
                    self._alloc(self._has.shape[0], 2 * self._has.shape[1])
            self._col[tracklet] = col
        return col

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

    def forget_ids(self, ids: Sequence[int]) -> None:
        """Drop every device's state on the tracklets ``ids``."""
        for k in ids:
            col = self._col.pop(k, None)
            if col is not None:
                self._has[:, col] = False
                self._score[:, col] = 0.0
                self._free.append(col)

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
        n, J, A = len(batch), len(tracks), len(self._ant)
        y = np.zeros((n, A))
        s2 = np.ones((n, A))
        mask = np.zeros((n, A), dtype=bool)
        for i, (_, rings) in enumerate(batch):
            for ring in rings:
                a = self._ant[ring.antenna]
                mid = max(0.5 * (ring.lo + ring.hi), 0.1)
                y[i, a] = np.log(mid)
                s2[i, a] = p.noise_sd**2 + (0.5 * (ring.hi - ring.lo) / mid) ** 2
                mask[i, a] = True
        cols = np.array([self._tracklet_col(tr.tracklet) for tr in tracks], dtype=np.intp)
        R = np.array([row for row, _ in batch], dtype=np.intp)[:, None]  # (n, 1)
        C = cols[None, :]  # (1, J)
        new = ~self._has[R, C]
        if new.any():  # a fresh state for each pair without one
            fr, fc = np.broadcast_to(R, new.shape)[new], np.broadcast_to(C, new.shape)[new]
            self._score[fr, fc], self._m[fr, fc], self._P[fr, fc] = 0.0, self._m0, self._P0
            self._t[fr, fc], self._has[fr, fc] = t, True
        d = np.maximum(np.linalg.norm(xy[:, None, :] - self._axy[None, :, :], axis=2), 0.3)
        h1 = np.broadcast_to(np.log(d) - self._L, (n, J, A))  # h = (1, log d − L)
        m = self._m[R, C]  # (n, J, A, 2)
        P = self._P[R, C]  # (n, J, A, 2, 2)
        dt = (np.maximum(t - self._t[R, C], 0) / 1000.0)[..., None]  # (n, J, 1)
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
        """β [log N(t_j; w_i, σ_w²) − log mean_j′ N(t_j′; w_i, σ_w²)], (D, J); 0 when β = 0."""
        p = self.params
        if p.position_weight <= 0 or not tracks:
            return 0.0
        txy = track_positions(tracks)  # (J, 2)
        out = np.zeros((len(devices), len(tracks)))
        rows, w = [], []
        for i, dev in enumerate(devices):
            tw = self._pos.get(dev)
            if tw is not None and t - tw[0] <= p.position_ms:
                rows.append(i)
                w.append(tw[1])
        if rows:
            # log N(t_j; w_i, σ_w² I) up to a constant, (n, J)
            d2 = np.sum((txy[None, :, :] - np.asarray(w)[:, None, :]) ** 2, axis=2)
            ll = -0.5 * d2 / p.position_sd**2
            norm = logsumexp(ll, axis=1, keepdims=True) - np.log(len(tracks))
            out[rows] = p.position_weight * (ll - norm)
        return out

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
                out[dev] = DeviceAssignment(tracks[j].track, float(post[i, j]))
            else:
                out[dev] = DeviceAssignment(None, float(post[i, J]))
        return out
