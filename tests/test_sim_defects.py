"""QA of the simulator's code: the video's room on other sites, the Fig. 2 tool's errors, and the
crowd defect of simulator version 1 (people removed inside the ground area)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rgbw_service.recording.reader import TruthRow
from rgbw_service.sim import SimConfig, generate, simulate
from rgbw_service.sim.config import CrowdParams
from rgbw_service.sim.crowd import MARGIN_M, MAX_SUBSTEP_S, Crowd
from rgbw_service.sim.stats import main as stats_main
from rgbw_service.sim.video_draw import _room
from rgbw_service.site.default import default_site
from rgbw_service.site.model import Site

SHIFT_M = 32.0  # 64 floor tiles: the tiles' pattern and per-tile variation repeat


def _shifted(site: Site, dx: float, dy: float) -> Site:
    """``site`` moved by (dx, dy) metres: ground, camera and antennas together."""
    g = site.ground
    cam = site.cameras[0]
    # P' X = P (X − (dx, dy, 0)): the camera sees the same thing from its new place
    T = np.eye(4)
    T[0, 3], T[1, 3] = -dx, -dy
    data = site.model_dump(mode="json", by_alias=True)
    data["ground"] = {
        **data["ground"],
        "x_min": g.x_min + dx,
        "x_max": g.x_max + dx,
        "y_min": g.y_min + dy,
        "y_max": g.y_max + dy,
    }
    data["cameras"] = [{**data["cameras"][0], "P": (cam.matrix @ T).tolist()}]
    data["antennas"] = [{**a, "x": a["x"] + dx, "y": a["y"] + dy} for a in data["antennas"]]
    return Site.model_validate(data)


def test_the_video_room_surrounds_a_site_that_is_not_at_the_origin() -> None:
    # The walls used to stand at x = y = 9.6 m whatever the site: for a ground beyond them the
    # camera's rays "hit" walls behind it and the people stood on a wall.
    site = default_site()
    moved = _shifted(site, SHIFT_M, SHIFT_M)
    a = _room(site.cameras[0], site.ground, np.random.default_rng(1))
    b = _room(moved.cameras[0], moved.ground, np.random.default_rng(1))
    diff = np.abs(a - b)
    assert float((diff > 1.0).mean()) < 0.002, "the moved site sees another room"


def test_the_video_room_walls_face_a_camera_on_the_far_side() -> None:
    # A camera beyond the ground's far corner, looking back, used to see no wall at all (they
    # stood behind it): an endless floor. It now sees the walls as the default camera does.
    site = default_site()
    data = site.model_dump(mode="json", by_alias=True)
    # mirror the world through the ground's centre (x, y → 8 − x, 8 − y)
    M = np.diag([-1.0, -1.0, 1.0, 1.0])
    M[0, 3] = M[1, 3] = 8.0
    data["cameras"] = [{**data["cameras"][0], "P": (site.cameras[0].matrix @ M).tolist()}]
    mirrored = Site.model_validate(data)
    a = _room(site.cameras[0], site.ground, np.random.default_rng(1))
    b = _room(mirrored.cameras[0], mirrored.ground, np.random.default_rng(1))
    # the top rows show the pale walls (about 154 grey levels), not the far floor (about 99)
    assert abs(float(b[:10].mean()) - float(a[:10].mean())) < 10.0, "the camera sees no walls"


def test_fig2_tool_reports_a_bad_recording_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert stats_main([str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err and "missing" in err
    assert "Traceback" not in err
    rec = simulate(SimConfig(people=1, w_fraction=0.0, seconds=0.2), tmp_path / "silent")
    assert stats_main([str(rec)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "need at least 30 RSS readings" in err and "silent" in err


def test_nobody_vanishes_inside_the_ground_area_default_seed() -> None:
    # Simulator version 1 removed person 0 of the default recording (seed 0) at (3.37, 5.12),
    # t = 16.867 s: their stay ended while they paused within 0.3 m of their goal, and the
    # removal test used the distance to that goal, not to the exit they had just turned to.
    cfg = SimConfig(seconds=17.2, fps=5.0, seed=0)  # 5 fps: the same crowd as at 15 fps
    last: dict[int, TruthRow] = {}
    times: set[int] = set()
    for item in generate(cfg):
        if isinstance(item, TruthRow):
            last[item.person] = item
            times.add(item.t)
    g = default_site().ground
    inside = {
        pid: (row.x, row.y)
        for pid, row in last.items()
        if row.t != max(times)
        and min(row.x - g.x_min, g.x_max - row.x, row.y - g.y_min, g.y_max - row.y) >= 0.35
    }
    assert not inside, f"vanished inside the ground area: {inside}"


@pytest.mark.parametrize("people", [10, 30])
@pytest.mark.parametrize("seed", range(6))
def test_people_leave_only_across_the_worlds_border(seed: int, people: int) -> None:
    # The scenes that lost one to five people inside the ground area in version 1 (8 of these
    # 12): everyone who leaves is removed outside it, at the world's border (MARGIN_M beyond).
    g = default_site().ground
    crowd = Crowd(g, CrowdParams(), people, np.random.default_rng(seed))
    last = {int(i): xy.copy() for i, xy in zip(crowd.ids, crowd.xy, strict=True)}
    left = 0
    for _ in range(int(60.0 / MAX_SUBSTEP_S)):
        crowd.step(MAX_SUBSTEP_S)
        now = {int(i): xy.copy() for i, xy in zip(crowd.ids, crowd.xy, strict=True)}
        for pid in set(last) - set(now):
            x, y = last[pid]
            outside = max(g.x_min - x, x - g.x_max, g.y_min - y, y - g.y_max)
            # removed within 0.3 m of an exit point on the world's border, one sub-step on
            assert outside >= MARGIN_M - 0.3 - 2.5 * MAX_SUBSTEP_S, (
                f"person {pid} vanished at ({x:.2f}, {y:.2f})"
            )
            left += 1
        last = now
    assert left > 0  # the test saw people leave
