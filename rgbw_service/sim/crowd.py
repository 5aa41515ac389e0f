"""Pedestrian motion: goal-directed walkers with social-force avoidance and hard non-overlap.

Each person walks towards a goal at a desired speed in [``speed_min``, ``speed_max``]
(Helbing & Molnár's social-force model: relaxation to the desired velocity plus an exponential,
anisotropic repulsion from the others), pauses at the goal for a few seconds or picks the next
one, and after an exponential stay walks out across the border of the ground area, while
newcomers walk in. Bodies are discs of radius ``body_radius_*`` that never overlap: after every
integration step overlaps are projected apart and, should that fail, the people involved keep
their previous positions (which did not overlap). Speeds are capped, so no one jumps.

Everyone lives in the *world*, the ground area grown by :data:`MARGIN_M`: people are spawned
on, and removed at, the world's border, outside the ground area, so inside the ground area
nobody appears or vanishes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rgbw_service.sim.config import CrowdParams
from rgbw_service.site.model import Ground

MARGIN_M = 1.0
"""How far outside the ground area people are spawned and removed, metres."""

MAX_SUBSTEP_S = 1.0 / 15.0
_WALK, _PAUSE, _LEAVE, _ENTER = 0, 1, 2, 3


@dataclass(frozen=True)
class Zone:
    """An axis-aligned rectangle of the ground plane, metres."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Whether points of shape (n, 2) are inside; bool of shape (n,)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.asarray(
            (xy[:, 0] >= self.x0)
            & (xy[:, 0] < self.x1)
            & (xy[:, 1] >= self.y0)
            & (xy[:, 1] < self.y1)
        )

    def sample(self, rng: np.random.Generator, n: int = 1) -> np.ndarray:
        """Uniform points inside, ndarray of shape (n, 2)."""
        u = rng.random((n, 2))
        return np.column_stack(
            [self.x0 + u[:, 0] * (self.x1 - self.x0), self.y0 + u[:, 1] * (self.y1 - self.y0)]
        )


def ground_zone(ground: Ground, inset: float = 0.0) -> Zone:
    """The ground area shrunk by ``inset`` metres on every side."""
    return Zone(
        ground.x_min + inset, ground.y_min + inset, ground.x_max - inset, ground.y_max - inset
    )


def crowded_zone(ground: Ground, people: int, density: float) -> Zone:
    """The crowded part of the scene: a square of ``people / density`` m² at the ground's centre.

    It is clipped to the ground area less 0.5 m on each side; when clipped, the density in it
    is higher than asked for.
    """
    cx, cy = (ground.x_min + ground.x_max) / 2.0, (ground.y_min + ground.y_max) / 2.0
    half = math.sqrt(people / density) / 2.0
    inner = ground_zone(ground, 0.5)
    return Zone(
        max(cx - half, inner.x0),
        max(cy - half, inner.y0),
        min(cx + half, inner.x1),
        min(cy + half, inner.y1),
    )


@dataclass(frozen=True)
class CrowdState:
    """A snapshot of everyone in the world.

    Attributes
    ----------
    ids : ndarray of shape (n,), int64 person ids (never reused)
    xy : ndarray of shape (n, 2), ground positions, metres
    heading : ndarray of shape (n,), walking direction, radians from +x
    speed : ndarray of shape (n,), m/s
    phase : ndarray of shape (n,), gait phase, radians
    radius : ndarray of shape (n,), body radius, metres
    """

    ids: np.ndarray
    xy: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    phase: np.ndarray
    radius: np.ndarray


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.asarray((a + np.pi) % (2.0 * np.pi) - np.pi)


class Crowd:
    """The walkers of one scene, advanced with :meth:`step`.

    Parameters
    ----------
    ground : the site's ground area
    params : motion parameters
    people : how many people the scene keeps (about ``people`` m² of crowded zone)
    rng : the crowd's own random stream
    calibration : one person walking the whole area (goals in its least-visited parts), who
        never leaves
    """

    def __init__(
        self,
        ground: Ground,
        params: CrowdParams,
        people: int,
        rng: np.random.Generator,
        *,
        calibration: bool = False,
    ) -> None:
        self.p = params
        self.rng = rng
        self.calibration = calibration
        self.target = 1 if calibration else people
        self.ground = ground_zone(ground)
        self.world = ground_zone(ground, -MARGIN_M)
        self.zone = (
            ground_zone(ground, 0.3)
            if calibration
            else crowded_zone(ground, people, params.density)
        )
        # goals keep clear of the zone's edges so that bodies stay inside it
        inset = min(0.35, (self.zone.x1 - self.zone.x0) / 6.0, (self.zone.y1 - self.zone.y0) / 6.0)
        z = self.zone
        self._goal_area = Zone(z.x0 + inset, z.y0 + inset, z.x1 - inset, z.y1 - inset)
        self.time = 0.0
        self._next_id = 0
        self._spawn_at: list[float] = []
        # coverage grid of the calibration walk: cells of about 1.5 m
        w, h = self.zone.x1 - self.zone.x0, self.zone.y1 - self.zone.y0
        self._cells = (max(1, round(w / 1.5)), max(1, round(h / 1.5)))
        self._visits = np.zeros(self._cells, dtype=np.int64)
        n = 0
        self.ids = np.zeros(n, dtype=np.int64)
        self.xy = np.zeros((n, 2))
        self.vel = np.zeros((n, 2))
        self.goal = np.zeros((n, 2))
        self.v0 = np.zeros(n)
        self.radius = np.zeros(n)
        self.mode = np.zeros(n, dtype=np.int64)
        self.until = np.zeros(n)  # end of a pause, or the deadline to reach the goal
        self.will_pause = np.zeros(n, dtype=bool)  # pause at the current goal
        self.leave_at = np.zeros(n)
        self.heading = np.zeros(n)
        self.phase = np.zeros(n)
        self._populate()

    # -- people -----------------------------------------------------------------------------
    def _add(self, xy: np.ndarray, radius: float, mode: int) -> None:
        rng, p = self.rng, self.p
        self.ids = np.append(self.ids, self._next_id)
        self._next_id += 1
        self.xy = np.vstack([self.xy, xy[None, :]])
        self.vel = np.vstack([self.vel, np.zeros((1, 2))])
        self.goal = np.vstack([self.goal, xy[None, :]])
        self.v0 = np.append(self.v0, rng.uniform(p.speed_min, p.speed_max))
        self.radius = np.append(self.radius, radius)
        self.mode = np.append(self.mode, mode)
        self.until = np.append(self.until, self.time)
        self.will_pause = np.append(self.will_pause, False)
        stay = math.inf if self.calibration else float(rng.exponential(p.stay_mean_s))
        self.leave_at = np.append(self.leave_at, self.time + stay)
        self.heading = np.append(self.heading, rng.uniform(-np.pi, np.pi))
        self.phase = np.append(self.phase, rng.uniform(0.0, 2.0 * np.pi))
        self._new_goal(len(self.ids) - 1)

    def _remove(self, keep: np.ndarray) -> None:
        for name in (
            "ids",
            "xy",
            "vel",
            "goal",
            "v0",
            "radius",
            "mode",
            "until",
            "will_pause",
            "leave_at",
            "heading",
            "phase",
        ):
            setattr(self, name, getattr(self, name)[keep])

    def _free(self, xy: np.ndarray, radius: float) -> bool:
        if len(self.ids) == 0:
            return True
        d = np.hypot(*(self.xy - xy[None, :]).T)
        return bool(np.all(d > self.radius + radius + 0.05))

    def _draw_radius(self) -> float:
        return float(self.rng.uniform(self.p.body_radius_min, self.p.body_radius_max))

    def _populate(self) -> None:
        """Place everyone in the crowded zone (rejection sampling), then walk for a while."""
        for _ in range(self.target):
            r = self._draw_radius()
            for _attempt in range(2000):
                xy = self.zone.sample(self.rng)[0]
                if self._free(xy, r):
                    self._add(xy, r, _WALK)
                    break
            else:
                self._spawn_at.append(0.0)  # the zone is full: walk in from the border later
        # warm up so that velocities, headings and pauses are in their steady state
        for _ in range(45):
            self.step(MAX_SUBSTEP_S)
        self.time = 0.0
        self.leave_at -= 3.0
        self.until -= 3.0
        self._spawn_at = [t - 3.0 for t in self._spawn_at]

    def _border_point(self, near: np.ndarray | None) -> np.ndarray:
        """A point on the world's border: near the closest side to ``near``, else anywhere."""
        w = self.world
        side = int(self.rng.integers(4))
        if near is not None:
            side = int(np.argmin([near[0] - w.x0, w.x1 - near[0], near[1] - w.y0, w.y1 - near[1]]))
        lo, hi = (w.y0, w.y1) if side < 2 else (w.x0, w.x1)
        c = (
            float(near[1] if side < 2 else near[0])
            if near is not None
            else self.rng.uniform(lo, hi)
        )
        s = float(np.clip(c + self.rng.normal(0.0, 1.0), lo + 0.3, hi - 0.3))
        return np.array([(w.x0, w.x1)[side], s] if side < 2 else [s, (w.y0, w.y1)[side - 2]])

    def _new_goal(self, i: int) -> None:
        if self.mode[i] == _LEAVE:
            self.goal[i] = self._border_point(self.xy[i])
        elif self.calibration:
            cx, cy = self._cells
            flat = self._visits.ravel()
            cands = np.flatnonzero(flat == flat.min())
            c = int(self.rng.choice(cands))
            ix, iy = divmod(c, cy)
            z = self.zone
            wx, wy = (z.x1 - z.x0) / cx, (z.y1 - z.y0) / cy
            self.goal[i] = [
                z.x0 + (ix + self.rng.random()) * wx,
                z.y0 + (iy + self.rng.random()) * wy,
            ]
        else:
            # of a few candidates, one far and roughly ahead: people cross the zone in
            # smooth paths rather than shuffle back and forth
            cand = self._goal_area.sample(self.rng, 4)
            rel = cand - self.xy[i][None, :]
            dist = np.hypot(rel[:, 0], rel[:, 1])
            ahead = (rel @ [math.cos(self.heading[i]), math.sin(self.heading[i])]) / np.maximum(
                dist, 1e-9
            )
            self.goal[i] = cand[int(np.argmax(dist + 1.0 * ahead))]
        self.will_pause[i] = (
            not self.calibration and self.mode[i] == _WALK and self.rng.random() < self.p.pause_prob
        )
        dist = float(np.hypot(*(self.goal[i] - self.xy[i])))
        self.until[i] = self.time + 2.5 * dist / self.v0[i] + 3.0

    # -- dynamics ---------------------------------------------------------------------------
    def _forces(self) -> np.ndarray:
        """Accelerations of shape (n, 2): relaxation to the desired velocity + repulsion."""
        p = self.p
        to_goal = self.goal - self.xy
        dist = np.maximum(np.hypot(to_goal[:, 0], to_goal[:, 1]), 1e-9)
        e = to_goal / dist[:, None]
        walking = self.mode != _PAUSE
        # slow down when arriving at a goal where one will pause
        v_arrive = np.where(self.will_pause, np.minimum(self.v0, 3.0 * dist + 0.3), self.v0)
        v_des = np.where(walking, v_arrive, 0.0)
        acc = (v_des[:, None] * e - self.vel) / p.relax_s
        n = len(self.ids)
        if n > 1:
            diff = self.xy[:, None, :] - self.xy[None, :, :]  # (n, n, 2), i minus j
            d = np.hypot(diff[..., 0], diff[..., 1])
            np.fill_diagonal(d, np.inf)
            nij = diff / np.maximum(d, 1e-9)[..., None]
            rsum = self.radius[:, None] + self.radius[None, :]
            mag = p.repulse_a * np.exp((rsum - d) / p.repulse_b)
            # anisotropy: people in front (−n_ij · e_i > 0) matter more than those behind
            cos_phi = -np.einsum("ijk,ik->ij", nij, e)
            w = p.anisotropy + (1.0 - p.anisotropy) * (1.0 + cos_phi) / 2.0
            acc += np.einsum("ij,ijk->ik", mag * w, nij) * np.where(walking, 1.0, 0.5)[:, None]
        acc += self.rng.normal(0.0, 0.1, size=acc.shape)
        return np.asarray(acc)

    def _resolve(self, prev: np.ndarray) -> None:
        """Project overlapping bodies apart; revert the ones that cannot be separated."""
        n = len(self.ids)
        if n < 2:
            return
        iu, ju = np.triu_indices(n, 1)
        need = self.radius[iu] + self.radius[ju] + 1e-3
        for _ in range(20):
            diff = self.xy[iu] - self.xy[ju]
            d = np.hypot(diff[:, 0], diff[:, 1])
            over = need - d
            hit = over > 0.0
            if not hit.any():
                return
            nrm = diff[hit] / np.maximum(d[hit], 1e-9)[:, None]
            push = 0.5 * (over[hit] + 1e-4)[:, None] * nrm
            delta = np.zeros_like(self.xy)
            np.add.at(delta, iu[hit], push)
            np.add.at(delta, ju[hit], -push)
            self.xy += delta
        for _ in range(n + 1):
            d = np.hypot(*(self.xy[iu] - self.xy[ju]).T)
            hit = d < self.radius[iu] + self.radius[ju]
            if not hit.any():
                return
            bad = np.unique(np.concatenate([iu[hit], ju[hit]]))
            self.xy[bad] = prev[bad]
            self.vel[bad] = 0.0

    def _substep(self, dt: float) -> None:
        p = self.p
        prev = self.xy.copy()
        self.vel += self._forces() * dt
        speed = np.hypot(self.vel[:, 0], self.vel[:, 1])
        cap = np.minimum(1.0, p.max_speed / np.maximum(speed, 1e-9))
        self.vel *= cap[:, None]
        self.xy += self.vel * dt
        self._resolve(prev)
        # the projection may push a little: bound every displacement all the same
        disp = self.xy - prev
        dl = np.hypot(disp[:, 0], disp[:, 1])
        lim = 1.25 * p.max_speed * dt
        scale = np.minimum(1.0, lim / np.maximum(dl, 1e-12))
        self.xy = prev + disp * scale[:, None]
        self._resolve(prev)
        self.vel = (self.xy - prev) / dt
        speed = np.hypot(self.vel[:, 0], self.vel[:, 1])
        moving = speed > 0.3
        target = np.arctan2(self.vel[:, 1], self.vel[:, 0])
        turn = _wrap(target - self.heading) * min(1.0, dt / 0.3)
        self.heading = _wrap(self.heading + np.where(moving, turn, 0.0))
        # about 0.9 strides per second at 1.3 m/s
        self.phase = (self.phase + 2.0 * np.pi * 0.9 * dt * speed / 1.3) % (2.0 * np.pi)
        self.time += dt
        self._behave()

    def _behave(self) -> None:
        """Goals, pauses, leaving, entering."""
        p, rng, now = self.p, self.rng, self.time
        if self.calibration and len(self.ids):
            z, (cx, cy) = self.zone, self._cells
            ix = int(np.clip((self.xy[0, 0] - z.x0) / (z.x1 - z.x0) * cx, 0, cx - 1))
            iy = int(np.clip((self.xy[0, 1] - z.y0) / (z.y1 - z.y0) * cy, 0, cy - 1))
            self._visits[ix, iy] += 1
        dist = np.hypot(*(self.goal - self.xy).T) if len(self.ids) else np.zeros(0)
        reach = np.where(self.will_pause, 0.4, 0.8)  # walk-through goals need no stop
        for i in range(len(self.ids)):
            m = self.mode[i]
            if m in (_WALK, _PAUSE) and now >= self.leave_at[i]:
                self.mode[i] = _LEAVE
                self._new_goal(i)
            elif m == _WALK and (dist[i] < reach[i] or now >= self.until[i]):
                if dist[i] < reach[i] and self.will_pause[i]:
                    self.mode[i] = _PAUSE
                    self.until[i] = now + rng.uniform(p.pause_min_s, p.pause_max_s)
                else:
                    self._new_goal(i)
            elif (m == _PAUSE and now >= self.until[i]) or (
                m == _ENTER and self.zone.contains(self.xy[i])[0]
            ):
                self.mode[i] = _WALK
                self._new_goal(i)
            elif m == _ENTER and now >= self.until[i]:
                self._new_goal(i)
        # leave: reached the world's border. The distance to the goal is measured again: a
        # person who turned to leave above has a new goal on the border, and the distance to
        # the old one (where they may have been pausing) once removed them inside the ground
        # area (simulator version 1; docs/simulator.md, "Versions")
        if len(self.ids):
            w = self.world
            to_exit = np.hypot(*(self.goal - self.xy).T)
            out = (self.mode == _LEAVE) & (
                (to_exit < 0.3)
                | (self.xy[:, 0] <= w.x0)
                | (self.xy[:, 0] >= w.x1)
                | (self.xy[:, 1] <= w.y0)
                | (self.xy[:, 1] >= w.y1)
            )
            for _ in range(int(out.sum())):
                self._spawn_at.append(now + float(rng.uniform(0.0, 4.0)))
            if out.any():
                self._remove(~out)
        # enter: newcomers appear on the world's border once the spot is free
        due = [t for t in self._spawn_at if t <= now]
        if due and len(self.ids) < self.target:
            xy = self._border_point(None)
            r = self._draw_radius()
            if self._free(xy, r):
                self._spawn_at.remove(due[0])
                self._add(xy, r, _ENTER)
                i = len(self.ids) - 1
                self.heading[i] = math.atan2(*(self.goal[i] - xy)[::-1])

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds (in sub-steps of at most 1/15 s)."""
        k = max(1, math.ceil(dt / MAX_SUBSTEP_S - 1e-9))
        for _ in range(k):
            self._substep(dt / k)

    def state(self) -> CrowdState:
        """A copy of everyone's current state."""
        return CrowdState(
            ids=self.ids.copy(),
            xy=self.xy.copy(),
            heading=self.heading.copy(),
            speed=np.hypot(self.vel[:, 0], self.vel[:, 1]),
            phase=self.phase.copy(),
            radius=self.radius.copy(),
        )
