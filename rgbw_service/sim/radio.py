"""The RSS channel: what each antenna reports about each phone, and when.

For phone p and antenna j at time t the RSS, in dBm, is (``docs/simulator.md``)::

    RSS = RSS0*_j − 10 β*_j log10(d3 / r0)      true log-distance law (Eq. 2, true parameters)
        + G_j(φ)                                antenna pattern (anisotropy)
        + o_p                                   per-phone offset (radio, case, how it is held)
        − L_body(α)                             the carrier's own body, antenna behind them
        − L_crowd                               other people crossing the line of sight
        + X_pj(t)                               Gauss–Markov shadowing (seconds-long memory)
        + F_pj(t)                               small-scale Rician fading, i.i.d. per sample
        + M_pj(t)                               bursts of heavy-tailed multipath (Student t)

rounded to integer dBm like BLE scanners report it. ``RSS0*`` and ``β*`` differ from the
nominal ``rss0``/``beta`` of ``site.json``, so Eq. 3 with the nominal values is biased, as in
the paper (§3.1, Fig. 2). ``d3`` is the 3-D distance from the phone (pocket or hand height) to
the antenna. An antenna hears a sample only above the sensitivity floor and not dropped; the
drop probability rises near the floor. Each phone samples at its own rate in
[``rate_min_hz``, ``rate_max_hz``] with jittered intervals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rgbw_service.sim.config import RadioParams
from rgbw_service.site.model import Site
from rgbw_service.wire.codec import RssSample


@dataclass
class _Phone:
    device: str
    person: int
    rate_hz: float
    next_t: float  # ms
    offset_db: float
    z: float
    last_t: float  # ms of the previous sample (−inf before the first)
    shadow: np.ndarray  # (K,) Gauss–Markov state, dB
    burst_end: np.ndarray = field(repr=False)  # (K,) ms; ≤ now means no burst
    burst_db: np.ndarray = field(repr=False)  # (K,)


@dataclass(frozen=True)
class Bodies:
    """Everyone who can block a line of sight at one instant.

    ``ids`` (n,), ``xy`` (n, 2), ``heading`` (n,), ``radius`` (n,), ``height`` (n,).
    """

    ids: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    radius: np.ndarray
    height: np.ndarray


class RadioChannel:
    """The radio side of a scene: the true channel of every antenna, and every phone's state.

    Parameters
    ----------
    site : the site; its antennas' positions and nominal parameters
    params : channel parameters
    rng : the radio's own random stream
    law_of : a channel whose true law (the antennas' rss0, β and pattern) this one shares
        instead of drawing its own (the outsiders' phones of :mod:`.outsiders`)
    """

    def __init__(
        self,
        site: Site,
        params: RadioParams,
        rng: np.random.Generator,
        *,
        law_of: RadioChannel | None = None,
    ) -> None:
        self.p = params
        self.rng = rng
        ants = site.antennas
        self.antenna_ids = tuple(a.id for a in ants)
        k = len(ants)
        self.xyz = np.array([[a.x, a.y, a.z] for a in ants], dtype=float).reshape(k, 3)
        self.rss0: np.ndarray
        self.beta: np.ndarray
        self.aniso_amp: np.ndarray
        self.aniso_phase: np.ndarray
        if law_of is not None:
            self.rss0, self.beta = law_of.rss0, law_of.beta
            self.aniso_amp, self.aniso_phase = law_of.aniso_amp, law_of.aniso_phase
        else:
            nominal_rss0 = np.array([a.rss0 for a in ants], dtype=float)
            # the true law of each antenna, unknown to anyone reading the recording
            self.rss0 = nominal_rss0 + params.rss0_bias + rng.normal(0.0, params.rss0_spread, k)
            self.beta = params.beta_true + rng.uniform(-params.beta_spread, params.beta_spread, k)
            # antenna pattern: first and second azimuthal harmonics with random phases
            c = rng.uniform(0.4, 1.0, (k, 2))
            c /= c.sum(axis=1, keepdims=True)
            self.aniso_amp = params.aniso_db * c
            self.aniso_phase = rng.uniform(-np.pi, np.pi, (k, 2))
        self.phones: list[_Phone] = []
        self.extra_loss_db = 0.0  # on every link (a wall: sim/outsiders.py)

    def true_law(self, d3: np.ndarray) -> np.ndarray:
        """Mean RSS of the true law at 3-D distances of shape (..., K), dBm (Eq. 2)."""
        d = np.maximum(np.asarray(d3, dtype=float), 0.1)
        return np.asarray(self.rss0 - 10.0 * self.beta * np.log10(d))

    def add_phone(self, device: str, person: int, now_ms: float) -> None:
        """A phone carried by ``person`` starts advertising at a random moment after now."""
        p, rng = self.p, self.rng
        rate = float(rng.uniform(p.rate_min_hz, p.rate_max_hz))
        k = len(self.antenna_ids)
        self.phones.append(
            _Phone(
                device=device,
                person=person,
                rate_hz=rate,
                next_t=now_ms + float(rng.uniform(0.0, 1000.0 / rate)),
                offset_db=float(rng.normal(0.0, p.phone_sd)),
                z=float(rng.uniform(p.phone_z_min, p.phone_z_max)),
                last_t=-math.inf,
                shadow=rng.normal(0.0, p.shadow_sd, k),
                burst_end=np.full(k, -math.inf),
                burst_db=np.zeros(k),
            )
        )

    def _crowd_loss(self, ph: _Phone, xy: np.ndarray, bodies: Bodies) -> np.ndarray:
        """Loss (dB, shape (K,)) from other people standing in each line of sight."""
        p = self.p
        others = bodies.ids != ph.person
        if p.person_db <= 0.0 or not others.any():
            return np.zeros(len(self.antenna_ids))
        q, r, h = bodies.xy[others], bodies.radius[others], bodies.height[others]
        seg = self.xyz[:, :2] - xy[None, :]  # (K, 2)
        L2 = np.maximum((seg**2).sum(axis=1), 1e-9)
        rel = q[None, :, :] - xy[None, None, :]  # (1, m, 2)
        s = np.clip((rel * seg[:, None, :]).sum(axis=2) / L2[:, None], 0.0, 1.0)  # (K, m)
        foot = xy[None, None, :] + s[..., None] * seg[:, None, :]
        dist = np.hypot(*(q[None, :, :] - foot).transpose(2, 0, 1))
        z_los = ph.z + s * (self.xyz[:, 2:3] - ph.z)  # height of the line of sight there
        w = np.clip((r[None, :] + 0.05 - dist) / 0.15, 0.0, 1.0)
        w *= (z_los < h[None, :] - 0.05) & (s > 0.0) & (s < 1.0)
        return np.asarray(np.minimum(p.person_db * w.sum(axis=1), p.crowd_max_db))

    def _reading(
        self, ph: _Phone, t: float, xy: np.ndarray, heading: float, bodies: Bodies
    ) -> np.ndarray:
        """RSS (dBm, float, shape (K,)) of one sample before quantisation and dropouts."""
        p, rng = self.p, self.rng
        k = len(self.antenna_ids)
        d = self.xyz[:, :2] - xy[None, :]
        d2 = np.hypot(d[:, 0], d[:, 1])
        d3 = np.hypot(d2, self.xyz[:, 2] - ph.z)
        rss = self.true_law(d3)
        # anisotropy: azimuth of the phone seen from the antenna
        phi = np.arctan2(-d[:, 1], -d[:, 0])
        harm = np.array([1.0, 2.0])
        rss += (self.aniso_amp * np.cos(harm * (phi[:, None] - self.aniso_phase))).sum(axis=1)
        rss += ph.offset_db
        # the carrier's body: phone held in front, worst when the antenna is behind them
        to_ant = np.arctan2(d[:, 1], d[:, 0])
        behind = (1.0 - np.cos(to_ant - heading)) / 2.0
        rss -= p.body_db * behind**1.5
        rss -= self._crowd_loss(ph, xy, bodies)
        if self.extra_loss_db:
            rss -= self.extra_loss_db
        # Gauss–Markov shadowing: X ← ρ X + √(1 − ρ²) σ ε, ρ = exp(−Δt / τ)
        dt_s = (t - ph.last_t) / 1000.0
        rho = math.exp(-dt_s / p.shadow_tau_s) if math.isfinite(dt_s) else 0.0
        ph.shadow = rho * ph.shadow + math.sqrt(1.0 - rho * rho) * p.shadow_sd * rng.normal(size=k)
        rss += ph.shadow
        # small-scale Rician fading, 10 log10 |h|² with E|h|² = 1
        kf = 10.0 ** (p.rician_k_db / 10.0)
        hh = math.sqrt(kf / (kf + 1.0)) + math.sqrt(0.5 / (kf + 1.0)) * (
            rng.normal(size=k) + 1j * rng.normal(size=k)
        )
        rss += 10.0 * np.log10(np.maximum(np.abs(hh) ** 2, 1e-6))
        # multipath bursts: a link enters one at burst_rate per second, for an exponential
        # duration, with a heavy-tailed Student-t level (mostly destructive)
        idle = ph.burst_end <= t
        if math.isfinite(dt_s):
            start = idle & (rng.random(k) < 1.0 - math.exp(-p.burst_rate * dt_s))
        else:
            start = idle & (rng.random(k) < p.burst_rate * p.burst_mean_s)
        if start.any():
            n = int(start.sum())
            level = np.abs(rng.standard_t(p.burst_dof, n)) * p.burst_scale_db
            sign = np.where(rng.random(n) < p.burst_neg, -1.0, 1.0)
            ph.burst_db[start] = np.clip(sign * level, -35.0, 15.0)
            ph.burst_end[start] = t + rng.exponential(p.burst_mean_s * 1000.0, n)
        active = ph.burst_end > t
        rss += np.where(active, ph.burst_db + rng.normal(0.0, 2.0, k), 0.0)
        ph.last_t = t
        return np.asarray(rss)

    def samples(
        self,
        t0: int,
        t1: int,
        before: Bodies,
        after: Bodies,
    ) -> list[RssSample]:
        """Every RSS sample with ``t0 ≤ t < t1`` (ms), in time order.

        ``before`` and ``after`` are the bodies at ``t0`` and ``t1``; the carrier's position
        is interpolated between them. A phone whose carrier is not in both is silent (it
        has not arrived yet or has left).
        """
        p, rng = self.p, self.rng
        out: list[tuple[int, int, RssSample]] = []
        idx_b = {int(i): n for n, i in enumerate(before.ids)}
        idx_a = {int(i): n for n, i in enumerate(after.ids)}
        span = max(t1 - t0, 1)
        for order, ph in enumerate(self.phones):
            ib, ia = idx_b.get(ph.person), idx_a.get(ph.person)
            if ib is None or ia is None:
                while ph.next_t < t1:
                    ph.next_t += 1000.0 / ph.rate_hz
                continue
            while ph.next_t < t1:
                t = ph.next_t
                ph.next_t += 1000.0 / ph.rate_hz * max(0.3, 1.0 + p.jitter * rng.normal())
                if t < t0:
                    continue
                a = (t - t0) / span
                xy = (1.0 - a) * before.xy[ib] + a * after.xy[ia]
                rss = self._reading(ph, t, xy, float(before.heading[ib]), before)
                q = np.round(rss)
                # dropouts: at random, and more and more as the level nears the floor
                p_drop = p.drop_prob + (1.0 - p.drop_prob) / (
                    1.0 + np.exp((q - p.floor_dbm - 3.0) / 1.5)
                )
                heard = (q >= p.floor_dbm) & (rng.random(len(q)) >= p_drop)
                if not heard.any():
                    continue
                reading = {
                    a_id: float(min(v, -10.0))
                    for a_id, v, h in zip(self.antenna_ids, q, heard, strict=True)
                    if h
                }
                ti = int(t)
                out.append((ti, order, RssSample(t=ti, device=ph.device, rss=reading)))
        out.sort(key=lambda x: (x[0], x[1]))
        return [s for _, _, s in out]
