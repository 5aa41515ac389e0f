"""Phones heard from outside the area: people in the corridor or the next room.

A site's receivers hear every phone in range, not only those in the camera's area: BLE and
wifi go through walls. The paper's scenes had none (Algorithm 1 takes the number of mac IDs
heard for the number of people), and the default scene has none; ``SimConfig.outsiders`` adds
that many, each carrying a phone, none of them in the truth (they are never in the ground area).

Each outsider stands or walks in a band around the ground area, ``near_m`` to ``far_m``
beyond its edge (so outside the crowd's world, which reaches 1 m beyond it), at ``speed_min``
to ``speed_max`` m/s (a persistent random walk, turning at ``turn_rate`` rad/√s, reflected
at the band's limits); a share ``standing`` of them does not move. Their RSS comes from the same
true channel as everyone's (:class:`.radio.RadioChannel`: path loss, antenna pattern, phone
offset, shadowing, fading, bursts, dropouts) plus a wall loss ``wall_db`` on every link, and
the crowd's bodies block their lines of sight too.

Random draws come from the seed's stream 7 (``SeedSequence(seed, spawn_key=(7,))``), which the
recording's streams 0–5 and the video's 6 never use: with ``outsiders=0`` nothing is drawn and
the recording is byte-identical to one made without this module.
"""

from __future__ import annotations

import math

import numpy as np

from rgbw_service.sim.config import OutsiderParams
from rgbw_service.sim.ids import DeviceIds
from rgbw_service.sim.radio import Bodies, RadioChannel
from rgbw_service.site.model import Ground, Site
from rgbw_service.wire.codec import RssSample

STREAM = 7
ID_BASE = 1_000_000_000
"""Outsiders' person ids (only the radio sees them): ``ID_BASE + k``."""


def _outside(ground: Ground, xy: np.ndarray) -> np.ndarray:
    """Distance of each point (n, 2) beyond the ground rectangle (≤ 0 inside), metres."""
    dx = np.maximum(ground.x_min - xy[:, 0], xy[:, 0] - ground.x_max)
    dy = np.maximum(ground.y_min - xy[:, 1], xy[:, 1] - ground.y_max)
    return np.asarray(np.maximum(dx, dy))


class Outsiders:
    """``count`` outsiders with phones, advanced with :meth:`step`, heard with :meth:`samples`.

    ``channel`` is the scene's radio: the outsiders' own channel (``radio``) shares its true law
    (the antennas' rss0, β and pattern) and its parameters, with its own random stream.
    """

    def __init__(
        self,
        site: Site,
        channel: RadioChannel,
        params: OutsiderParams,
        count: int,
        seed: int,
        now_ms: float,
    ) -> None:
        ss = np.random.SeedSequence(seed, spawn_key=(STREAM,))
        s_pos, s_ids, s_radio = ss.spawn(3)
        self.p = params
        self.ground = site.ground
        self.rng = np.random.default_rng(s_pos)
        self.radio = RadioChannel(site, channel.p, np.random.default_rng(s_radio), law_of=channel)
        self.radio.extra_loss_db = params.wall_db
        ids = DeviceIds(np.random.default_rng(s_ids))
        self.ids = ID_BASE + np.arange(count, dtype=np.int64)
        self.xy = np.array([self._place() for _ in range(count)]).reshape(count, 2)
        self.heading = self.rng.uniform(-np.pi, np.pi, count)
        moving = self.rng.random(count) >= params.standing
        self.speed = np.where(
            moving, self.rng.uniform(params.speed_min, params.speed_max, count), 0.0
        )
        self.devices = [ids.new() for _ in range(count)]
        for k, dev in enumerate(self.devices):
            self.radio.add_phone(dev, int(self.ids[k]), now_ms)

    def _place(self) -> np.ndarray:
        """A uniform point of the band (rejection sampling in its bounding box)."""
        g, p = self.ground, self.p
        while True:
            xy = np.array(
                [
                    self.rng.uniform(g.x_min - p.far_m, g.x_max + p.far_m),
                    self.rng.uniform(g.y_min - p.far_m, g.y_max + p.far_m),
                ]
            )
            d = float(_outside(g, xy[None, :])[0])
            if p.near_m <= d <= p.far_m:
                return xy

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds: walk on, turning at random; back off at the band's limits."""
        if not len(self.ids):
            return
        p = self.p
        self.heading += p.turn_rate * math.sqrt(dt) * self.rng.normal(size=len(self.ids))
        v = self.speed[:, None] * np.stack([np.cos(self.heading), np.sin(self.heading)], axis=1)
        new = self.xy + dt * v
        d = _outside(self.ground, new)
        bad = (d < p.near_m) | (d > p.far_m)
        self.heading[bad] += np.pi  # turn back, stay put this step
        self.xy = np.where(bad[:, None], self.xy, new)

    def bodies(self, crowd: Bodies) -> Bodies:
        """The crowd's bodies and the outsiders' (who block each other's links too)."""
        n = len(self.ids)
        return Bodies(
            ids=np.concatenate([crowd.ids, self.ids]),
            xy=np.concatenate([crowd.xy, self.xy]).reshape(-1, 2),
            heading=np.concatenate([crowd.heading, self.heading]),
            radius=np.concatenate([crowd.radius, np.full(n, 0.22)]),
            height=np.concatenate([crowd.height, np.full(n, 1.70)]),
        )

    def samples(self, t0: int, t1: int, before: Bodies, after: Bodies) -> list[RssSample]:
        """The outsiders' RSS samples with ``t0 ≤ t < t1``; ``before`` / ``after``: the
        crowd's and the outsiders' bodies at ``t0`` and ``t1`` (:meth:`bodies`)."""
        return self.radio.samples(t0, t1, before, after)
