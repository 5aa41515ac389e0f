"""Crowd: density, no overlap, no teleport, entering and leaving, the calibration walk."""

from __future__ import annotations

import itertools
from collections import defaultdict

import numpy as np
import pytest

from rgbw_service.recording.reader import TruthRow
from rgbw_service.sim import SimConfig, generate
from rgbw_service.sim.config import CrowdParams
from rgbw_service.sim.crowd import Crowd, crowded_zone
from rgbw_service.site.default import default_site

SITE = default_site()


def _truth(config: SimConfig) -> dict[int, list[TruthRow]]:
    frames: dict[int, list[TruthRow]] = defaultdict(list)
    for item in generate(config):
        if isinstance(item, TruthRow):
            frames[item.t].append(item)
    return dict(frames)


@pytest.fixture(scope="module")
def long_scene() -> dict[int, list[TruthRow]]:
    """60 s of the default crowd (at 5 fps: motion is integrated at 15 Hz regardless)."""
    return _truth(SimConfig(seconds=60.0, fps=5.0, seed=1))


@pytest.mark.parametrize("people", [10, 30])
def test_density_in_the_crowded_zone_is_about_one_per_m2(people: int) -> None:
    frames = _truth(SimConfig(people=people, seconds=15.0, fps=5.0, seed=2))
    zone = crowded_zone(SITE.ground, people, 1.0)
    assert zone.area == pytest.approx(people, rel=0.01)
    dens = [
        zone.contains(np.array([[r.x, r.y] for r in rows])).sum() / zone.area
        for rows in frames.values()
    ]
    assert 0.75 <= float(np.mean(dens)) <= 1.25
    counts = [len(rows) for rows in frames.values()]
    assert people - 3 <= np.mean(counts) <= people + 1


def test_bodies_never_overlap_and_speeds_are_capped() -> None:
    rng = np.random.default_rng(5)
    params = CrowdParams()
    crowd = Crowd(SITE.ground, params, 30, rng)
    dt = 1.0 / 15.0
    for _ in range(150):
        before = dict(zip(crowd.ids.tolist(), crowd.xy.copy(), strict=True))
        crowd.step(dt)
        xy, r = crowd.xy, crowd.radius
        d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        assert np.all(d >= r[:, None] + r[None, :]), "two bodies overlap"
        for pid, p in zip(crowd.ids.tolist(), xy, strict=True):
            if pid in before:
                assert np.hypot(*(p - before[pid])) <= 1.25 * params.max_speed * dt + 1e-9
    assert np.all((r >= 0.2) & (r <= 0.25))


def test_nobody_teleports_and_people_walk(long_scene: dict[int, list[TruthRow]]) -> None:
    times = sorted(long_scene)
    dt = (times[1] - times[0]) / 1000.0
    speeds = []
    for t0, t1 in itertools.pairwise(times):
        a = {r.person: (r.x, r.y) for r in long_scene[t0]}
        for r in long_scene[t1]:
            if r.person in a:
                step = float(np.hypot(r.x - a[r.person][0], r.y - a[r.person][1]))
                assert step <= 2.5 * dt + 1e-3, f"person {r.person} jumped {step:.2f} m"
                speeds.append(step / dt)
    sp = np.array(speeds)
    moving = sp[sp > 0.3]
    # a dense crowd walks slower than its desired 1–1.5 m/s, but it walks, and nobody runs
    assert 0.6 <= float(np.median(moving)) <= 1.5
    assert float(np.percentile(sp, 99)) <= 2.0
    assert 0.05 <= float((sp < 0.1).mean()) <= 0.5, "people pause, but not all the time"


def test_people_enter_and_leave_across_the_border(long_scene: dict[int, list[TruthRow]]) -> None:
    times = sorted(long_scene)
    first: dict[int, tuple[int, float, float]] = {}
    last: dict[int, tuple[int, float, float]] = {}
    devices: dict[int, str | None] = {}
    for t in times:
        for r in long_scene[t]:
            first.setdefault(r.person, (t, r.x, r.y))
            last[r.person] = (t, r.x, r.y)
            devices.setdefault(r.person, r.device)
            assert devices[r.person] == r.device, "a person's device id changed"
    g = SITE.ground

    def border_dist(x: float, y: float) -> float:
        return min(x - g.x_min, g.x_max - x, y - g.y_min, g.y_max - y)

    entered = [p for p, (t, x, y) in first.items() if t != times[0]]
    left = [p for p, (t, x, y) in last.items() if t != times[-1]]
    assert len(entered) >= 2 and len(left) >= 2
    for p in entered:
        assert border_dist(*first[p][1:]) < 0.35, f"person {p} appeared inside the area"
    for p in left:
        assert border_dist(*last[p][1:]) < 0.35, f"person {p} vanished inside the area"
    ids = [d for d in devices.values() if d]
    assert len(ids) == len(set(ids)), "newcomers get new device ids"


def test_calibration_walk_covers_the_area() -> None:
    frames = _truth(SimConfig(calibration=True, seconds=60.0, fps=5.0, people=10, w_fraction=0.0))
    rows = [r for t in sorted(frames) for r in frames[t]]
    assert len({r.person for r in rows}) == 1
    assert all(r.device for r in rows), "the calibration walker carries a phone"
    xy = np.array([[r.x, r.y] for r in rows])
    cells = {(int(x // 2.0), int(y // 2.0)) for x, y in xy}
    assert len(cells) == 16, f"visited {len(cells)} of the 16 2-m cells"
    assert len(frames) == SimConfig(seconds=60.0, fps=5.0).n_frames, "always in the area"
