"""``evaluation.breakdown``: recall and error by range from the camera and by occlusion."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from test_evaluation import oracle_method

from rgbw_service.cli.main import main
from rgbw_service.evaluation.breakdown import Breakdown, visible_shares
from rgbw_service.site.camera import camera_center, person_rects
from rgbw_service.site.default import default_site


def _ray(site_c: np.ndarray, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """The point at ground distance ``rho`` on the diagonal through the room, and u."""
    u = np.array([1.0, 1.0]) / np.sqrt(2.0)
    return site_c + rho * u, u


def test_radial_and_lateral_errors_are_split_along_the_line_of_sight() -> None:
    site = default_site()
    c = camera_center(site.camera().matrix)[:2]
    x, u = _ray(c, 6.5)
    perp = np.array([-u[1], u[0]])
    bd = Breakdown(site)
    bd.add((x + 0.3 * u)[None], x[None])  # placed 0.3 m too far
    bd.add((x - 0.1 * perp)[None], x[None])  # 0.1 m to the right
    bd.add(np.zeros((0, 2)), x[None])  # missed
    (row,) = bd.as_dict()["by_range"]
    assert (row["from_m"], row["to_m"], row["people"]) == (6.0, 7.0, 3)
    assert row["recall"] == pytest.approx(2 / 3)
    assert row["radial_mean_m"] == pytest.approx(0.15)
    assert row["lateral_mean_m"] == pytest.approx(-0.05)
    assert row["radial_sd_m"] == pytest.approx(0.15)


def test_a_person_behind_another_is_partly_hidden() -> None:
    site = default_site()
    cam = site.camera()
    c = camera_center(cam.matrix)[:2]
    near, _ = _ray(c, 5.0)
    far, _ = _ray(c, 6.0)
    aside, _ = _ray(c, 6.0)
    aside = aside + np.array([2.5, -2.5])  # off the line of sight
    xy = np.array([near, far, aside])
    rects, vis = person_rects(cam, site.person, xy)
    rho = np.linalg.norm(xy - c, axis=1)
    share = visible_shares(rects, vis, rho)
    assert vis.all()
    assert share[0] == 1.0 and share[2] == 1.0
    assert 0.0 < share[1] < 0.6  # its head shows above the nearer person
    bd = Breakdown(site)
    bd.add(xy[[0, 2]], xy)  # the hidden one is missed
    vis_rows = {(r["visible_from"], r["visible_to"]): r for r in bd.as_dict()["by_visibility"]}
    assert vis_rows[(1.0, 1.0)]["people"] == 2 and vis_rows[(1.0, 1.0)]["recall"] == 1.0
    assert sum(r["people"] for r in vis_rows.values()) == 3
    hidden = [r for k, r in vis_rows.items() if k != (1.0, 1.0)]
    assert len(hidden) == 1 and hidden[0]["recall"] == 0.0


def test_eval_cli_breakdown(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    oracle_method(tmp_path, monkeypatch)
    assert main(["eval", str(tmp_path), "--method", "test-oracle", "--breakdown", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["recall"] == 1.0
    assert sum(r["people"] for r in out["by_range"]) == 6  # 0 + 1 + 2 + 0 + 1 + 2 people
    assert all(r["recall"] == 1.0 and r["radial_sd_m"] == 0.0 for r in out["by_range"])
    assert sum(r["people"] for r in out["by_visibility"]) == 6
    assert main(["eval", str(tmp_path), "--method", "test-oracle"]) == 0
    assert "by_range" not in capsys.readouterr().out  # only on request
