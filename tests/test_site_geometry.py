"""Camera geometry: P from a pinhole, projection, person rectangles, the ground grid."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rgbw_service.errors import InputError
from rgbw_service.site import (
    Camera,
    Ground,
    GroundGrid,
    Person,
    camera_center,
    ground_coverage,
    person_rect,
    person_rects,
    pinhole_P,
    project,
)
from rgbw_service.site.camera import box_corners
from rgbw_service.site.default import default_site


def test_pinhole_against_hand_computed_points() -> None:
    # Camera at (0, 0, 2) looking along +x, horizontal, 90° FOV on a 100×80 image: f = 50.
    P = pinhole_P(x=0, y=0, z=2, yaw_deg=0, tilt_deg=0, hfov_deg=90, width=100, height=80)
    uv, depth = project(P, np.array([[5.0, 0.0, 2.0], [5.0, -5.0, 2.0], [4.0, 0.0, 0.0]]))
    # On the axis: the principal point (50, 40), depth 5.
    assert np.allclose(uv[0], [50, 40]) and math.isclose(depth[0], 5.0)
    # 45° to the right (−y is right when looking along +x): the right image edge.
    assert np.allclose(uv[1], [100, 40])
    # 2 m below the axis at 4 m: v = 40 + 50 · 2/4 = 65.
    assert np.allclose(uv[2], [50, 65]) and math.isclose(depth[2], 4.0)


def test_pinhole_tilt_and_yaw() -> None:
    # Looking along +y, 45° down, from (0, 0, 3): the ground point (0, 3, 0) is on the axis.
    P = pinhole_P(x=0, y=0, z=3, yaw_deg=90, tilt_deg=45, hfov_deg=60, width=160, height=120)
    uv, depth = project(P, np.array([[0.0, 3.0, 0.0]]))
    assert np.allclose(uv[0], [80, 60], atol=1e-9)
    assert math.isclose(depth[0], 3 * math.sqrt(2))
    assert np.allclose(camera_center(P), [0, 0, 3])
    # Scaling P by any non-zero factor (even negative) changes nothing.
    uv2, depth2 = project(-3.7 * P, np.array([[0.0, 3.0, 0.0]]))
    assert np.allclose(uv2, uv) and np.allclose(depth2, depth)


@pytest.mark.parametrize(
    "kwargs",
    [{"hfov_deg": 0.0}, {"hfov_deg": 180.0}, {"tilt_deg": 95.0}, {"width": 0}],
)
def test_pinhole_rejects_bad_parameters(kwargs: dict[str, float]) -> None:
    base = dict(x=0, y=0, z=2, yaw_deg=0, tilt_deg=10, hfov_deg=90, width=160, height=120)
    base.update(kwargs)
    with pytest.raises(InputError):
        pinhole_P(**base)  # type: ignore[arg-type]


def _brute_force_rect(cam: Camera, person: Person, x: float, y: float) -> tuple[int, ...] | None:
    """Project a dense sampling of the camera-facing person rectangle; take its pixel bbox."""
    c = camera_center(cam.matrix)
    d = np.array([x - c[0], y - c[1]])
    d /= np.linalg.norm(d)
    side = np.array([-d[1], d[0]])
    pts = [
        [x + a * side[0], y + a * side[1], zz]
        for a in np.linspace(-person.width / 2, person.width / 2, 21)
        for zz in np.linspace(0, person.height, 25)
    ]
    uv, depth = project(cam.matrix, np.array(pts))
    if np.any(depth <= 1e-3):
        return None
    u0 = int(np.clip(np.floor(uv[:, 0].min()), 0, cam.width))
    u1 = int(np.clip(np.ceil(uv[:, 0].max()), 0, cam.width))
    v0 = int(np.clip(np.floor(uv[:, 1].min()), 0, cam.height))
    v1 = int(np.clip(np.ceil(uv[:, 1].max()), 0, cam.height))
    if u1 <= u0 or v1 <= v0:
        return None
    return u0, v0, u1, v1


def test_person_model_faces_the_camera_and_has_its_width() -> None:
    site = default_site()
    cam, person = site.cameras[0], site.person
    corners = box_corners(np.array([[4.0, 4.0]]), person, camera_center(cam.matrix)[:2])[0]
    # Width on the ground equals person.width, perpendicular to the camera's line of sight.
    assert np.isclose(np.linalg.norm(corners[1, :2] - corners[0, :2]), person.width)
    view = np.array([4.0, 4.0]) - camera_center(cam.matrix)[:2]
    assert abs(np.dot(corners[1, :2] - corners[0, :2], view)) < 1e-9
    assert set(corners[:, 2]) == {0.0, person.height}


@settings(max_examples=60, deadline=None)
@given(x=st.floats(0.0, 8.0), y=st.floats(0.0, 8.0))
def test_person_rect_matches_brute_force_projection(x: float, y: float) -> None:
    site = default_site()
    cam, person = site.cameras[0], site.person
    assert person_rect(cam, person, x, y) == _brute_force_rect(cam, person, x, y)


def test_person_rects_clipped_and_invisible() -> None:
    site = default_site()
    cam, person = site.cameras[0], site.person
    # Behind the camera (which sits at (−1, −1) looking towards +x+y): not visible.
    rects, vis = person_rects(cam, person, np.array([[-5.0, -5.0], [4.0, 4.0], [-1.5, -1.5]]))
    assert not vis[0] and vis[1] and not vis[2]
    assert (rects[0] == 0).all()
    u0, v0, u1, v1 = rects[1]
    assert 0 <= u0 < u1 <= cam.width and 0 <= v0 < v1 <= cam.height
    # Nearer people look taller.
    near = person_rect(cam, person, 1.0, 1.0)
    far = person_rect(cam, person, 7.0, 7.0)
    assert near is not None and far is not None
    assert near[3] - near[1] > far[3] - far[1]


def test_default_camera_sees_the_whole_ground() -> None:
    site = default_site()
    assert ground_coverage(site.cameras[0], site.ground) == 1.0


def test_ground_grid_indexing() -> None:
    g = GroundGrid(Ground(x_min=-1.0, x_max=3.0, y_min=0.0, y_max=2.0, step=0.5))
    assert (g.nx, g.ny, g.size, g.shape) == (8, 4, 32, (4, 8))
    assert np.allclose(g.points[0], [-0.75, 0.25])
    assert np.allclose(g.points[9], [-0.25, 0.75])  # iy = 1, ix = 1
    idx = g.index_of(np.array([[-0.75, 0.25], [-0.3, 0.7], [3.0, 1.0], [-1.01, 1.0]]))
    assert idx.tolist() == [0, 9, -1, -1]
    assert np.allclose(g.xy_of(idx[:2]), g.points[[0, 9]])
    assert g.contains(np.array([[0, 0], [3, 0]])).tolist() == [True, False]
    img = np.arange(g.size).reshape(g.shape)
    assert img.ravel()[g.index_of(np.array([[2.8, 1.9]]))[0]] == img[3, 7]
