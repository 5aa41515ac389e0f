"""Ring images (paper §3, Fig. 3): the W data of a device drawn on the ground grid.

For a device and a clean antenna j with corrected radius r̂_j and error bounds
B_l(r̂_j) < r < B_h(r̂_j) (Eq. 5), the antenna's *ring* is the binary image of the ground cells
whose centre lies at a distance in [B_l, B_h] from the antenna's (x, y). A device's ring image
is the pixel-wise sum of its rings; a frame's ring image W is the sum over devices (Eq. 7).

The device's W-only position is the weighted centre of mass of its ring intersection: the cells
covered by the largest number of rings (optionally also the next levels below), each weighted
by its number of overlapping rings (the paper's footnote 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rgbw_service.errors import InputError
from rgbw_service.site.grid import GroundGrid


@dataclass(frozen=True)
class Ring:
    """One antenna's ring: centre (x, y) in metres and radial bounds ``lo < hi`` in metres."""

    antenna: str
    x: float
    y: float
    lo: float
    hi: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lo) and np.isfinite(self.hi)) or self.lo < 0 or self.hi <= self.lo:
            raise InputError(
                f"ring {self.antenna}: expected 0 ≤ lo < hi (metres), "
                f"got lo={self.lo}, hi={self.hi}"
            )


class RingRasterizer:
    """Rasterises rings on a ground grid, reusing one distance map per antenna position.

    Parameters
    ----------
    grid : the ground grid (images have shape ``grid.shape`` = (ny, nx))
    min_width : rings narrower than this (metres) are widened symmetrically to it, so that a
        ring never falls between cell centres; defaults to the grid step
    """

    def __init__(self, grid: GroundGrid, *, min_width: float | None = None) -> None:
        self.grid = grid
        self.min_width = grid.step if min_width is None else float(min_width)
        self._dist: dict[tuple[float, float], np.ndarray] = {}

    def distance_map(self, x: float, y: float) -> np.ndarray:
        """Ground distance of every cell centre to (x, y): float32 ndarray of shape (ny, nx)."""
        key = (float(x), float(y))
        d = self._dist.get(key)
        if d is None:
            dx = (self.grid.xs - x).astype(np.float32)
            dy = (self.grid.ys - y).astype(np.float32)
            d = np.sqrt(dy[:, None] ** 2 + dx[None, :] ** 2)
            d.setflags(write=False)
            self._dist[key] = d
        return d

    def bounds(self, ring: Ring) -> tuple[float, float]:
        """The ring's bounds after widening to ``min_width``."""
        lo, hi = ring.lo, ring.hi
        if hi - lo < self.min_width:
            mid = 0.5 * (lo + hi)
            lo, hi = max(mid - self.min_width / 2, 0.0), mid + self.min_width / 2
        return lo, hi

    def ring(self, ring: Ring) -> np.ndarray:
        """Binary image of one ring: bool ndarray of shape (ny, nx)."""
        d = self.distance_map(ring.x, ring.y)
        lo, hi = self.bounds(ring)
        return np.asarray((d >= lo) & (d <= hi))

    def device_image(self, rings: list[Ring] | tuple[Ring, ...]) -> np.ndarray:
        """Pixel-wise sum of a device's rings: uint8 ndarray of shape (ny, nx)."""
        img = np.zeros(self.grid.shape, dtype=np.uint8)
        for r in rings:
            d = self.distance_map(r.x, r.y)
            lo, hi = self.bounds(r)
            img += (d >= lo) & (d <= hi)
        return img


def frame_ring_image(device_images: list[np.ndarray], shape: tuple[int, int]) -> np.ndarray:
    """W of Eq. 7: the pixel-wise sum of the devices' ring images, float32 of shape ``shape``."""
    out = np.zeros(shape, dtype=np.float32)
    for img in device_images:
        out += img
    return out


def center_of_mass(
    grid: GroundGrid, device_image: np.ndarray, *, levels: int = 1
) -> tuple[float, float] | None:
    """Weighted centre of mass of a device's ring intersection (footnote 1 of the paper).

    Let k be the largest number of rings covering any cell. The intersection is the set of
    cells covered by at least ``max(2, k − levels + 1)`` rings, each weighted by its number of
    overlapping rings: ``levels = 1`` (the default) keeps the maximal overlap only, larger values
    let near-intersections pull the estimate with proportionally less weight. With a single
    ring the "intersection" is the whole ring and its centroid is the antenna itself, which
    carries no position: None is returned when fewer than two rings overlap anywhere.

    Parameters
    ----------
    grid : the ground grid
    device_image : ndarray of shape (ny, nx), ring counts (uint8)
    levels : number of overlap levels, from the top, that take part (≥ 1)

    Returns
    -------
    (x, y) in metres, or None.
    """
    found = center_of_mass_spread(grid, device_image, levels=levels)
    return None if found is None else found[0]


def center_of_mass_spread(
    grid: GroundGrid, device_image: np.ndarray, *, levels: int = 1
) -> tuple[tuple[float, float], float] | None:
    """:func:`center_of_mass` and the weighted RMS distance of the intersection cells from it
    (metres; a size of the intersection, used as the W-only position's uncertainty)."""
    img = np.asarray(device_image)
    if img.shape != grid.shape:
        raise InputError(f"device_image: expected shape {grid.shape}, got {img.shape}")
    if levels < 1:
        raise InputError(f"levels: expected ≥ 1, got {levels}")
    k = int(img.max()) if img.size else 0
    if k < 2:
        return None
    floor = max(2, k - levels + 1)
    ys, xs = np.nonzero(img >= floor)
    # footnote 1: weights = number of overlapping rings at each cell
    w = img[ys, xs].astype(float)
    px, py = grid.xs[xs], grid.ys[ys]
    sw = w.sum()
    x = float(np.dot(px, w) / sw)
    y = float(np.dot(py, w) / sw)
    spread = float(np.sqrt(np.dot((px - x) ** 2 + (py - y) ** 2, w) / sw))
    return (x, y), spread
