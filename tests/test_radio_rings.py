"""Ring rasterisation and the weighted centre of mass (Fig. 3, footnote 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rgbw_service.errors import InputError
from rgbw_service.radio.rings import Ring, RingRasterizer, center_of_mass, frame_ring_image
from rgbw_service.site.grid import GroundGrid
from rgbw_service.site.model import Ground


def _grid(step: float = 0.05, size: float = 8.0) -> GroundGrid:
    return GroundGrid(Ground(x_min=0.0, x_max=size, y_min=0.0, y_max=size, step=step))


@pytest.mark.parametrize(("lo", "hi"), [(1.0, 1.6), (2.0, 3.5), (0.0, 1.2)])
def test_ring_area_matches_the_annulus(lo: float, hi: float) -> None:
    grid = _grid(0.02)
    ras = RingRasterizer(grid)
    img = ras.ring(Ring("A", 4.0, 4.0, lo, hi))  # fully inside the 8 × 8 m area
    area = img.sum() * grid.step**2
    assert area == pytest.approx(math.pi * (hi**2 - lo**2), rel=0.02)


def test_ring_clipped_by_the_area_is_a_quarter() -> None:
    grid = _grid(0.02)
    img = RingRasterizer(grid).ring(Ring("A", 0.0, 0.0, 2.0, 3.0))  # antenna at a corner
    assert img.sum() * grid.step**2 == pytest.approx(math.pi * (9 - 4) / 4, rel=0.02)


def test_thin_ring_is_widened_to_the_grid_step() -> None:
    grid = _grid(0.1)
    img = RingRasterizer(grid).ring(Ring("A", 4.0, 4.0, 2.0, 2.001))
    assert img.sum() > 0


def test_three_exact_rings_meet_at_the_true_point() -> None:
    grid = _grid(0.05)
    ras = RingRasterizer(grid)
    p = np.array([3.2, 5.1])
    rings = []
    for ax, ay in ((0.0, 0.0), (8.0, 0.0), (0.0, 8.0)):
        r = float(np.hypot(p[0] - ax, p[1] - ay))
        rings.append(Ring(f"{ax},{ay}", ax, ay, r - 0.15, r + 0.15))
    img = ras.device_image(rings)
    assert img.max() == 3
    got = center_of_mass(grid, img)
    assert got is not None
    assert np.hypot(got[0] - p[0], got[1] - p[1]) < 0.1
    got2 = center_of_mass(grid, img, levels=2)
    assert got2 is not None and np.hypot(got2[0] - p[0], got2[1] - p[1]) < 0.5


def test_single_ring_has_no_position() -> None:
    grid = _grid(0.1)
    img = RingRasterizer(grid).device_image([Ring("A", 4.0, 4.0, 1.0, 2.0)])
    assert center_of_mass(grid, img) is None
    with pytest.raises(InputError, match="shape"):
        center_of_mass(grid, np.zeros((3, 3), dtype=np.uint8))


def test_frame_image_sums_devices() -> None:
    grid = _grid(0.1)
    ras = RingRasterizer(grid)
    a = ras.device_image([Ring("A", 0.0, 0.0, 1.0, 5.0)])
    b = ras.device_image([Ring("B", 8.0, 8.0, 1.0, 5.0)])
    w = frame_ring_image([a, b], grid.shape)
    assert w.dtype == np.float32 and np.array_equal(w, a.astype(np.float32) + b)


@pytest.mark.parametrize(("lo", "hi"), [(-1.0, 1.0), (2.0, 1.0), (float("nan"), 1.0)])
def test_bad_ring_is_refused(lo: float, hi: float) -> None:
    with pytest.raises(InputError, match="lo"):
        Ring("A", 0.0, 0.0, lo, hi)
