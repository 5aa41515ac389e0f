"""Algorithm 1 end to end on a small synthetic site: both solver paths, bad inputs."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pytest

from rgbw_service.errors import InputError
from rgbw_service.localize.baselines import asp, o_lasso, rgbw_asp, scoop
from rgbw_service.localize.cascade import CascadeLocalizer, cascade
from rgbw_service.localize.detect import extract_detections
from rgbw_service.localize.dictionary import Dictionary
from rgbw_service.localize.foreground import build_foreground_atoms
from rgbw_service.localize.observation import make_observation
from rgbw_service.localize.rings import FixedWidthBounds, RingTables
from rgbw_service.site.default import default_site
from rgbw_service.site.grid import GroundGrid

PEOPLE = np.array([[2.0, 5.0], [5.0, 2.5], [5.6, 5.6]])


@pytest.fixture(scope="module")
def small() -> Dictionary:
    site = default_site(step=0.5)  # 16 × 16 points
    grid = GroundGrid(site.ground)
    fg = build_foreground_atoms(site.cameras[0], site.person, grid)
    ants = np.array([[a.x, a.y] for a in site.antennas])
    rt = RingTables(grid, ants, [a.id for a in site.antennas], fg.xy, FixedWidthBounds(1.0))
    return Dictionary(fg, rt, ring_weight=0.2, fill=1.0)


def _scene(d: Dictionary, with_w: int) -> tuple[np.ndarray, np.ndarray, list[tuple[str, ...]]]:
    """Mask of rectangles of PEOPLE, rings of the first ``with_w`` of them."""
    fg, rt = d.foreground, d.rings
    assert rt is not None
    pos = [int(np.argmin(np.hypot(*(fg.xy - p).T))) for p in PEOPLE]
    F = fg.paint(np.ones(len(pos)), np.array(pos)) > 0
    W = np.zeros(rt.grid.shape)
    ants: list[tuple[str, ...]] = []
    for p in pos[:with_w]:
        W += rt.images(p).sum(axis=0).reshape(rt.grid.shape)
        ants.append(rt.antenna_ids)
    return F, W, ants


@pytest.mark.parametrize("with_w", [0, 1, 3])
def test_fast_and_reference_cascades_agree(small: Dictionary, with_w: int) -> None:
    F, W, ants = _scene(small, with_w)
    obs = make_observation(small, F, W, ants)
    a = cascade(small, obs, noise=0.05, solver="fast")
    b = cascade(small, obs, noise=0.05, solver="reference")
    np.testing.assert_allclose(a.occupancy, b.occupancy, atol=1e-3)
    if with_w:
        assert a.x_rgbw.sum() == pytest.approx(with_w, rel=1e-9)


def test_cascade_finds_the_people(small: Dictionary) -> None:
    F, W, ants = _scene(small, 2)
    est = CascadeLocalizer(noise=0.01).fit(small, make_observation(small, F, W, ants))
    det = extract_detections(small.foreground.xy, est.coef_)
    assert len(det) == len(PEOPLE)
    d = np.hypot(det[:, None, 0] - PEOPLE[None, :, 0], det[:, None, 1] - PEOPLE[None, :, 1])
    assert d.min(axis=0).max() < 0.5


@pytest.mark.parametrize("method", [asp, o_lasso, scoop, rgbw_asp])
def test_baselines_find_separate_people(small: Dictionary, method: object) -> None:
    F, W, ants = _scene(small, 3)
    obs = make_observation(small, F, W, ants)
    x = method(small, obs)  # type: ignore[operator]
    det = extract_detections(small.foreground.xy, x, threshold=0.3)
    assert 1 <= len(det) <= 2 * len(PEOPLE)


def test_empty_frame_gives_no_detection(small: Dictionary) -> None:
    obs = make_observation(small, np.zeros(small.foreground.shape, bool))
    res = cascade(small, obs)
    assert not res.occupancy.any()
    assert extract_detections(small.foreground.xy, res.occupancy).shape == (0, 2)


def test_devices_without_clean_antennas_go_to_step_3(small: Dictionary) -> None:
    F, _, _ = _scene(small, 0)
    obs = make_observation(small, F, None, [(), ()], n_heard=2)
    assert obs.n_w == 0 and obs.n_heard == 2
    res = cascade(small, obs, noise=0.05)
    assert not res.x_rgbw.any() and res.x_rgb.sum() > 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mask": np.zeros((5, 5), bool)}, "expected shape"),
        ({"mask": np.full((120, 160), 2)}, "binary"),
        ({"W": np.zeros((3, 3))}, "W: expected shape"),
        ({"W": np.full((16, 16), np.nan)}, "finite"),
        ({"device_antennas": [("A9",)]}, "not one of the site's antennas"),
    ],
)
def test_bad_inputs_raise_clear_errors(small: Dictionary, kwargs: dict, match: str) -> None:  # type: ignore[type-arg]
    args: dict[str, Any] = {"mask": np.zeros((120, 160), bool), "W": None, "device_antennas": ()}
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        make_observation(small, args["mask"], args["W"], args["device_antennas"])


def test_estimator_warns_when_epsilon_is_out_of_reach(small: Dictionary) -> None:
    F, _, _ = _scene(small, 0)
    obs = make_observation(small, F)
    with pytest.warns(UserWarning, match="stayed above"):
        CascadeLocalizer(noise=0.0).fit(small, obs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        CascadeLocalizer(noise=0.3).fit(small, obs)


def _device_images(d: Dictionary) -> list[np.ndarray]:
    fg, rt = d.foreground, d.rings
    assert rt is not None
    pos = [int(np.argmin(np.hypot(*(fg.xy - p).T))) for p in PEOPLE]
    return [rt.images(p).sum(axis=0).reshape(rt.grid.shape).astype(float) for p in pos]


@pytest.mark.parametrize("with_w", [1, 3])
def test_per_device_fast_and_reference_agree(small: Dictionary, with_w: int) -> None:
    F, W, ants = _scene(small, with_w)
    obs = make_observation(small, F, W, ants, device_images=_device_images(small)[:with_w])
    a = cascade(small, obs, noise=0.05, solver="fast", rings="device")
    b = cascade(small, obs, noise=0.05, solver="reference", rings="device")
    np.testing.assert_allclose(a.occupancy, b.occupancy, atol=1e-3)
    assert a.x_rgbw.shape[0] == with_w
    assert a.x_rgbw.sum() == pytest.approx(with_w, rel=1e-9)


def test_per_device_blocks_put_one_unit_per_device(small: Dictionary) -> None:
    F, W, ants = _scene(small, 3)
    obs = make_observation(small, F, W, ants, device_images=_device_images(small))
    res = cascade(small, obs, noise=0.05, rings="device")
    np.testing.assert_allclose(res.x_rgbw.sum(axis=1), 1.0, atol=0.15)
    xy = small.foreground.xy
    for i, person in enumerate(PEOPLE):  # each device's mass sits at its own person
        centre = res.x_rgbw[i] @ xy / res.x_rgbw[i].sum()
        assert np.hypot(*(centre - person)) < 0.5


def test_per_device_needs_the_device_images(small: Dictionary) -> None:
    F, W, ants = _scene(small, 2)
    with pytest.raises(InputError, match="per-device ring images"):
        cascade(small, make_observation(small, F, W, ants), rings="device")
    with pytest.raises(InputError, match="one ring image per"):
        make_observation(small, F, W, ants, device_images=[W])


def test_detected_mass_keeps_the_clusters_a_detection_takes() -> None:
    from rgbw_service.localize.detect import detected_mass

    xy = np.array([[0.0, 0.0], [0.2, 0.0], [3.0, 0.0], [3.1, 0.0], [6.0, 0.0]])
    x = np.array([0.4, 0.3, 0.2, 0.2, 0.0])  # 0.7 at the left (kept), 0.4 at the right (not)
    kept = detected_mass(xy, x, threshold=0.5, radius=0.4)
    np.testing.assert_array_equal(kept, [0.4, 0.3, 0.0, 0.0, 0.0])
    det = extract_detections(xy, x, threshold=0.5, radius=0.4)
    np.testing.assert_allclose(det, [[(0.4 * 0.0 + 0.3 * 0.2) / 0.7, 0.0]])
    assert not detected_mass(xy, x, threshold=0.8, radius=0.4).any()


def test_step_2_on_detected_mass_finds_the_same_people_when_step_1_places_units(
    small: Dictionary,
) -> None:
    F, W, ants = _scene(small, 2)
    obs = make_observation(small, F, W, ants)
    a = extract_detections(small.foreground.xy, cascade(small, obs, noise=0.01).occupancy)
    b = cascade(small, obs, noise=0.01, subtract="detected")
    assert b.x_rgbw.sum() > 1.5  # the two units are kept (only stray mass is dropped)
    d = extract_detections(small.foreground.xy, b.occupancy)
    assert len(d) == len(a) == len(PEOPLE)
    assert np.hypot(*(d[:, None] - a[None]).transpose(2, 0, 1)).min(axis=1).max() < 0.15


def test_step_2_on_detected_mass_leaves_spread_units_to_the_camera(small: Dictionary) -> None:
    """One person, and the rings of a device 3.5 m away: step 1 spreads its unit over points
    whose rectangles partly cover the person. With ``subtract="detected"`` none of that mass
    is subtracted, and step 3 explains the person with a whole unit of its own."""
    fg, rt = small.foreground, small.rings
    assert rt is not None
    at = [int(np.argmin(np.hypot(*(fg.xy - p).T))) for p in PEOPLE]
    F = fg.paint(np.ones(1), np.array([at[0]])) > 0
    W = rt.images(at[2]).sum(axis=0).reshape(rt.grid.shape)  # no one stands there
    obs = make_observation(small, F, W, [rt.antenna_ids])
    near = np.hypot(*(fg.xy - fg.xy[at[0]]).T) <= 0.4
    spread = cascade(small, obs, noise=0.05)
    x1 = spread.x_rgbw.sum(axis=0)
    assert (x1 > 1e-6).sum() >= 5 and x1.max() < 0.5  # no cluster a detection would take
    kept = cascade(small, obs, noise=0.05, subtract="detected")
    assert not kept.x_rgbw.any()
    assert kept.x_rgb[near].sum() > spread.x_rgb[near].sum() + 0.1
    det = extract_detections(fg.xy, kept.occupancy)
    assert len(det) == 1 and np.hypot(*(det[0] - PEOPLE[0])) < 0.5
    with pytest.raises(InputError, match="subtract"):
        cascade(small, obs, subtract="some")  # type: ignore[arg-type]
