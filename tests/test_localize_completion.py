"""``rgbw-complete`` (RGB first, then one unit per unresolved device) on synthetic frames.

Pure unit tests on a small site with exact rings (the module's steps 1–4), then the method
behind :class:`SparseLocalizer` on frames of the shipped golden scene, with the bad inputs of
issue #4: a mask of the wrong size, an empty frame, no devices, devices without clean antennas.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from rgbw_service.errors import InputError
from rgbw_service.evaluation import iter_frames
from rgbw_service.localize.baselines import o_lasso
from rgbw_service.localize.completion import gram_diagonal, rgbw_complete
from rgbw_service.localize.detect import extract_detections
from rgbw_service.localize.dictionary import Dictionary
from rgbw_service.localize.foreground import build_foreground_atoms
from rgbw_service.localize.localizer import SparseLocalizer
from rgbw_service.localize.observation import make_observation
from rgbw_service.localize.rings import FixedWidthBounds, RingTables
from rgbw_service.radio.model import load_model
from rgbw_service.recording.reader import Recording
from rgbw_service.site.default import default_site
from rgbw_service.site.grid import GroundGrid

GOLDEN = Path(__file__).parent / "data" / "golden_scene"


@pytest.fixture(scope="module")
def small() -> Dictionary:
    site = default_site(step=0.25)
    grid = GroundGrid(site.ground)
    fg = build_foreground_atoms(site.cameras[0], site.person, grid)
    ants = np.array([[a.x, a.y] for a in site.antennas])
    rt = RingTables(grid, ants, [a.id for a in site.antennas], fg.xy, FixedWidthBounds(0.5))
    return Dictionary(fg, rt, ring_weight=1.0, fill=1.0)


def _point(d: Dictionary, xy: np.ndarray) -> int:
    return int(np.argmin(np.hypot(*(d.foreground.xy - xy).T)))


def _hidden_pair(d: Dictionary) -> tuple[np.ndarray, np.ndarray]:
    """A visible person A and a person B behind A whose rectangle A's covers most of."""
    fg = d.foreground
    best: tuple[float, int, int] = (0.0, -1, -1)
    a = _point(d, np.array([4.0, 4.0]))
    img = fg.paint(np.ones(1), np.array([a])) > 0
    share = fg.correlate(img) / np.maximum(fg.area, 1)
    far = np.hypot(*(fg.xy - fg.xy[a]).T) > 1.5
    for b in np.flatnonzero(far & (share >= 0.6) & (share < 0.95)):
        if share[b] > best[0]:
            best = (float(share[b]), a, int(b))
    assert best[1] >= 0, "no occluded position on this site"
    return fg.xy[best[1]], fg.xy[best[2]]


def _scene(d: Dictionary, people: np.ndarray, with_w: int, positions=None):  # type: ignore[no-untyped-def]
    """Mask and per-device rings of ``people``; ``positions``: the devices' W-only positions
    (default: none known, so every remaining device gets a dictionary unit)."""
    fg, rt = d.foreground, d.rings
    assert rt is not None
    pos = np.array([_point(d, p) for p in people])
    F = fg.paint(np.ones(len(pos)), pos) > 0
    imgs = [rt.images(int(p)).sum(axis=0).reshape(rt.grid.shape).astype(float) for p in pos]
    W = np.sum(imgs[:with_w], axis=0) if with_w else None
    ants = [rt.antenna_ids] * with_w
    return make_observation(
        d,
        F,
        W,
        ants,
        device_images=imgs[:with_w] if with_w else None,
        device_positions=positions,
    )


def _near(det: np.ndarray, p: np.ndarray, tol: float = 0.5) -> bool:
    return bool(len(det)) and float(np.hypot(*(det - p).T).min()) < tol


def test_without_devices_it_is_o_lasso(small: Dictionary) -> None:
    people = np.array([[2.0, 5.0], [5.0, 2.5], [5.6, 5.6]])
    obs = _scene(small, people, 0)
    res = rgbw_complete(small, obs, noise=0.05)
    x = o_lasso(small, obs, noise=0.05)
    np.testing.assert_allclose(res.detections, extract_detections(small.foreground.xy, x))
    assert len(res.units) == 0 and len(res.detections) == 3


def test_a_hidden_person_with_a_device_is_recovered(small: Dictionary) -> None:
    a, b = _hidden_pair(small)
    obs = _scene(small, np.array([a, b]), 2)
    rgb = extract_detections(small.foreground.xy, o_lasso(small, obs, noise=0.05))
    assert _near(rgb, a) and not _near(rgb, b)  # the camera alone misses B
    res = rgbw_complete(small, obs, noise=0.05)
    assert _near(res.detections, a) and _near(res.detections, b)
    assert len(res.detections) == 2
    # B's device took the unit; A's device was matched to A's visible detection
    assert res.kept.all() and res.device_of_unit.tolist() == [1]
    assert res.device_of_visible.tolist() == [0]


def test_a_hidden_person_is_found_at_the_device_w_position(small: Dictionary) -> None:
    a, b = _hidden_pair(small)
    w_b = (float(b[0]) + 0.3, float(b[1]) - 0.2)  # W-only positions are rough
    obs = _scene(small, np.array([a, b]), 2, positions=[(float(a[0]), float(a[1])), w_b])
    res = rgbw_complete(small, obs, noise=0.05)
    assert res.device_of_visible.tolist() == [0] and res.device_of_w_unit.tolist() == [1]
    np.testing.assert_allclose(res.w_units, [w_b])
    assert len(res.units) == 0  # no dictionary unit was needed
    assert len(res.detections) == 2 and _near(res.detections, np.array(w_b), 1e-9)
    # "fit" ignores the positions: the unit comes from the dictionary, near B
    fit = rgbw_complete(small, obs, noise=0.05, unit_at="fit")
    assert len(fit.w_units) == 0 and len(fit.units) == 1 and _near(fit.detections, b)


def test_w_merge_drops_a_w_unit_on_a_visible_person(small: Dictionary) -> None:
    a, b = _hidden_pair(small)
    on_a = (float(a[0]) + 0.1, float(a[1]))
    obs = _scene(small, np.array([a, b]), 2, positions=[(float(a[0]), float(a[1])), on_a])
    assert len(rgbw_complete(small, obs, noise=0.05).w_units) == 1
    merged = rgbw_complete(small, obs, noise=0.05, w_merge=0.4)
    assert len(merged.w_units) == 0 and len(merged.detections) == 1


def test_a_w_unit_where_the_camera_sees_nobody_is_dropped(small: Dictionary) -> None:
    """A phone whose rings put it where the camera sees no foreground at all (a phone outside
    the area, heard through a wall) is no person: dropped at the default 0.3 m, kept when off."""
    a, b = _hidden_pair(small)
    obs0 = _scene(small, np.array([a, b]), 2)
    cand = small.foreground.xy[small.supported(obs0.F.astype(float), 0.15)]
    pts = small.foreground.xy
    gap = np.array([np.hypot(*(cand - q).T).min() for q in pts])
    far = (float(pts[gap.argmax()][0]), float(pts[gap.argmax()][1]))
    assert gap.max() > 1.0  # nobody in view near it (nor hidden there)
    obs = _scene(small, np.array([a, b]), 2, positions=[(float(a[0]), float(a[1])), far])
    res = rgbw_complete(small, obs, noise=0.05)
    assert len(res.w_units) == 0 and not _near(res.detections, np.array(far), 0.5)
    off = rgbw_complete(small, obs, noise=0.05, w_near_foreground=np.inf)
    assert off.device_of_w_unit.tolist() == [1] and _near(off.detections, np.array(far), 1e-9)
    # the hidden person's own W position, next to foreground, is kept either way
    w_b = (float(b[0]) + 0.3, float(b[1]) - 0.2)
    obs_b = _scene(small, np.array([a, b]), 2, positions=[(float(a[0]), float(a[1])), w_b])
    assert rgbw_complete(small, obs_b, noise=0.05).device_of_w_unit.tolist() == [1]


def test_a_device_without_w_position_gets_a_dictionary_unit(small: Dictionary) -> None:
    a, b = _hidden_pair(small)
    obs = _scene(small, np.array([a, b]), 2, positions=[(float(a[0]), float(a[1])), None])
    res = rgbw_complete(small, obs, noise=0.05)
    assert len(res.w_units) == 0 and res.device_of_unit.tolist() == [1]
    assert _near(res.detections, b)


def test_bad_positions_and_options_are_clear_errors(small: Dictionary) -> None:
    with pytest.raises(InputError, match="device_positions: expected one position"):
        _scene(small, np.array([[3.0, 3.0]]), 1, positions=[None, None])
    with pytest.raises(InputError, match="finite"):
        _scene(small, np.array([[3.0, 3.0]]), 1, positions=[(np.nan, 1.0)])
    obs = _scene(small, np.array([[3.0, 3.0]]), 1)
    with pytest.raises(ValueError, match="unit_at"):
        rgbw_complete(small, obs, unit_at="nowhere")  # type: ignore[arg-type]
    for bad in (-0.1, float("nan")):
        with pytest.raises(InputError, match=r"w_near_foreground: expected a distance ≥ 0"):
            rgbw_complete(small, obs, w_near_foreground=bad)


def test_a_unit_that_explains_nothing_is_dropped(small: Dictionary) -> None:
    """Two devices, one visible person, no second person anywhere: the rings of the second
    device are those of a point where the mask is empty, so no unit is allowed there, and
    a unit elsewhere explains little."""
    a = np.array([4.0, 4.0])
    obs1 = _scene(small, np.array([a]), 1)
    ghost = _scene(small, np.array([a, [1.0, 7.0]]), 2)
    obs = make_observation(
        small,
        obs1.F,
        ghost.W,
        [small.rings.antenna_ids] * 2,  # type: ignore[union-attr]
        device_images=ghost.device_images,
    )
    res = rgbw_complete(small, obs, noise=0.05)
    assert len(res.detections) == 1 and _near(res.detections, a)
    assert not _near(res.detections, np.array([1.0, 7.0]), 1.0)


def test_empty_frame_with_devices_gives_nothing(small: Dictionary) -> None:
    full = _scene(small, np.array([[3.0, 3.0]]), 1)
    obs = make_observation(
        small,
        np.zeros(small.foreground.shape, bool),
        full.W,
        [small.rings.antenna_ids],  # type: ignore[union-attr]
        device_images=full.device_images,
    )
    res = rgbw_complete(small, obs)
    assert res.detections.shape == (0, 2) and not res.occupancy.any()


def test_gram_diagonal_matches_the_columns(small: Dictionary) -> None:
    obs = _scene(small, np.array([[3.0, 3.0], [5.0, 5.0]]), 2)
    prob = small.problem(obs.F.astype(float), obs.W, obs.kinds, device_images=obs.device_images)
    atoms = np.array([0, 5, small.n_points + 7, 2 * small.n_points - 1])
    cols = prob.columns(atoms)
    np.testing.assert_allclose(gram_diagonal(prob)[atoms], cols[atoms, range(4)] + prob.ridge)


# -- behind SparseLocalizer, on the golden scene ------------------------------------------------


@pytest.fixture(scope="module")
def golden() -> tuple[SparseLocalizer, list]:  # type: ignore[type-arg]
    rec = Recording(GOLDEN / "recording")
    loc = SparseLocalizer(rec.site, "rgbw-complete", load_model(GOLDEN / "model.json", rec.site))
    frames = list(iter_frames(rec))[:12]
    return loc, frames


def test_wrong_mask_size_is_a_clear_error(golden) -> None:  # type: ignore[no-untyped-def]
    loc, frames = golden
    bad = dataclasses.replace(frames[-1], mask=np.zeros((10, 10), bool))
    with pytest.raises(InputError, match="mask: expected shape"):
        loc.localize(bad)


def test_empty_frame_no_devices_and_silent_devices(golden) -> None:  # type: ignore[no-untyped-def]
    loc, frames = golden
    for fb in frames[:-1]:
        loc.localize(fb)  # the radio pipeline's window fills
    last = frames[-1]
    assert last.rss, "the golden scene's frames carry RSS"
    empty = dataclasses.replace(last, mask=np.zeros_like(last.mask))
    assert loc.localize(empty).shape == (0, 2)
    no_dev = dataclasses.replace(last, t=last.t + 10_000, rss=())
    det = loc.localize(no_dev)
    ref = SparseLocalizer(loc.site, "o-lasso").localize(no_dev)
    np.testing.assert_allclose(det, ref)
    # devices heard with no usable antenna reading: no clean ring, so no unit; o-lasso's answer
    mute = tuple(
        dataclasses.replace(s, t=last.t + 20_000 - i, rss={}) for i, s in enumerate(last.rss[:3])
    )
    odd = dataclasses.replace(last, t=last.t + 20_000, rss=mute)
    np.testing.assert_allclose(loc.localize(odd), ref)
